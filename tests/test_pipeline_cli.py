"""`acbins render` and `acbins label` from the command line (one local cluster start here, and
three in the slow kill-and-resume test)."""

import json
import os
import signal
import subprocess
import sys
import time
from datetime import UTC, datetime

import pytest
from pipeline_helpers import make_source
from reliability_helpers import assert_same_store, cli_env, done_records, group_alive
from typer.testing import CliRunner

import acbins.store as S
from acbins.cli.app import app
from acbins.store.validate import validate

SMALL = ["--views", "4", "--grasps", "20", "--points", "64", "--width", "64", "--height", "64"]
runner = CliRunner()


def test_render_then_label_from_the_command_line(tmp_path):
    src = make_source(tmp_path / "src", ("Box", "Tiny", "Can"), n_grasps=25)
    out = tmp_path / "s.zarr"
    args = ["render", str(src), "--out", str(out), *SMALL, "--workers", "1", "--seed", "2"]
    r = runner.invoke(app, [*args, "--json"])
    assert r.exit_code == 3, r.output  # the Tiny object: no view sees it
    summary = json.loads(r.stdout)
    assert summary["done"] == 2 and summary["exit_code"] == 3
    (failed,) = summary["failed"]
    assert failed["stage"] == "render" and failed["id"].startswith("Tiny_")
    # 0.1 of 3 objects holds none out: said, not silent
    assert summary["splits"] == {"train": 3, "test": 0}
    (warning,) = summary["warnings"]
    assert "--split-test 0.1 of 3 objects puts no object in the test split" in warning

    r = runner.invoke(app, args, env={"COLUMNS": "200"})  # resumed: as a person reads it
    assert r.exit_code == 3, r.output
    out_text = " ".join(r.output.split())
    for col in ("start-up s", "compute s", "views/s (compute)", "total s"):
        assert col in out_text  # the rate says which seconds it divides by
    assert "warning: --split-test 0.1 of 3 objects puts no object in the test split" in out_text
    assert f"3 train, 0 test objects (which: acbins ls {out} --split test)" in out_text
    assert f"next: acbins label {out}" in out_text

    r = runner.invoke(app, [*args[:-4], "--views", "5", "--workers", "1", "--seed", "2"])
    assert r.exit_code == 2 and "settings.views" in r.output
    r = runner.invoke(app, [*args, "--scheduler", "tcp://127.0.0.1:1"])
    assert r.exit_code == 2 and "not both" in r.output

    r = runner.invoke(app, ["label", str(out), "--ny", "4", "--np", "2", "--json"])
    assert r.exit_code == 0, r.output
    lab = json.loads(r.stdout)
    assert (lab["labelled"], lab["not_rendered"], lab["labels"]) == (2, 1, 2 * 4 * 20)
    r = runner.invoke(app, ["label", str(out), "--ny", "4", "--np", "2"])
    assert r.exit_code == 0 and "already labelled" in r.output
    assert f"next: acbins stats {out} --ny 4 --np 2" in " ".join(r.output.split())
    r = runner.invoke(app, ["label", str(out), "--ny", "0", "--np", "2"])
    assert r.exit_code == 2 and "yaw" in r.output
    r = runner.invoke(app, ["label", str(src), "--ny", "4", "--np", "2"])
    assert r.exit_code == 2 and "zarr.json" in r.output
    st = S.open(out)
    assert st.label_specs() == ["y4p2"] and st.labels_done("y4p2").sum() == 2


@pytest.mark.slow
@pytest.mark.cluster
def test_a_killed_run_resumes_to_the_same_arrays(tmp_path):
    """SIGKILL of the whole run (driver, nannies, workers: its process group) mid-run; the same
    command again recomputes exactly the objects without a done-record, and the store equals an
    undisturbed run's in every array, bit for bit."""
    src = make_source(tmp_path / "src", ("Box", "Ball", "Can") * 4, n_grasps=200)
    args = ["--views", "40", "--grasps", "200", "--points", "256", "--workers", "1"]
    cmd = [sys.executable, "-m", "acbins.cli", "render", str(src), *args]
    killed = tmp_path / "killed.zarr"
    proc = subprocess.Popen(
        [*cmd, "--out", str(killed), "--no-progress"], start_new_session=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=cli_env(),
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if (killed / "zarr.json").exists() and len(S.done_indices(killed)) >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed"
        group = group_alive(proc.pid)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver, its nanny and worker processes
        proc.wait(30)
    assert len(group) >= 3  # the driver, a nanny and its worker were all in the group
    deadline = time.monotonic() + 30
    while group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert group_alive(proc.pid) == []
    before = done_records(killed)
    assert 2 <= len(before) < 12
    t_resume = datetime.now(UTC)
    resumed = subprocess.run(
        [*cmd, "--out", str(killed), "--json"], capture_output=True, text=True, env=cli_env()
    )
    assert resumed.returncode == 0, resumed.stderr
    s = json.loads(resumed.stdout)
    assert (s["skipped"], s["done"], s["failed"]) == (len(before), 12 - len(before), [])
    after = done_records(killed)
    assert sorted(after) == list(range(12))
    # what had a done-record was left alone; everything else was computed by the second run
    assert {i: after[i] for i in before} == before
    again = {i: r for i, r in after.items() if i not in before}
    assert all(r.finished > t_resume for r in again.values())
    assert not {r.pid for r in again.values()} & {r.pid for r in before.values()}
    assert validate(killed) == []
    whole = tmp_path / "whole.zarr"
    done = subprocess.run(
        [*cmd, "--out", str(whole), "--json"], capture_output=True, text=True, env=cli_env()
    )
    assert done.returncode == 0, done.stderr
    names = assert_same_store(killed, whole)
    assert {"objects/id", "grasps/success", "views/points", "views/grasps"} <= set(names)
