"""`acbins stats`: numbers against hand-computed values on the factory store, JSON, plot."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.image import imread
from store_factory import make_store
from typer.testing import CliRunner

from acbins.bins import BinSpec
from acbins.cli.app import app
from acbins.store.stats import compute_stats


@pytest.fixture
def fs(tmp_path):
    # objects 0 and 2 done (2 is the test split), 1 failed, 3 pending
    return make_store(tmp_path / "s.zarr", n_objects=4, failed=(1,), pending=(3,))


def test_object_view_and_grasp_numbers(fs):
    s = compute_stats(fs.open(), BinSpec(8, 4))
    o = s["objects"]
    assert (o["total"], o["done"], o["failed"], o["pending"]) == (4, 2, 1, 1)
    assert o["splits"] == {"train": {"total": 3, "done": 1}, "test": {"total": 1, "done": 1}}
    assert [(f["index"], f["stage"], f["error_type"]) for f in o["failures"]] == [
        (1, "render", "RuntimeError")
    ]
    assert o["failures"][0]["message"] == "synthetic failure of object 1"
    # n_points: object 0 [64, 57, 50, 0] (view 3 empty), object 2 [64, 57, 50, 43]
    v = s["views"]
    assert (v["total"], v["empty"], v["empty_fraction"]) == (8, 1, 0.125)
    assert v["points"]["min"] == 0 and v["points"]["max"] == 64
    assert v["points"]["median"] == 53.5
    assert v["points_nonempty"]["min"] == 43
    assert sum(v["points_histogram"]["counts"]) == 8
    # (g + i) % 3 != 0 for g < 20: 13 successes for i = 0 and for i = 2
    g = s["grasps"]
    assert (g["total"], g["successful"]) == (40, 26)
    assert g["success_fraction"] == pytest.approx(0.65)
    assert s["label_specs"] == ["y8p4"]


def test_bin_table_matches_a_plain_loop(fs):
    s = compute_stats(fs.open(), BinSpec(8, 4))["bins"]
    assert s["labelled"] and s["objects"] == 2 and (s["ny"], s["np"]) == (8, 4)
    table = np.zeros((4, 8), dtype=int)
    per_view = []
    for i, lab in fs.labels["y8p4"].items():
        succ = fs.data[i]["success"]
        for v in range(4):
            seen = set()
            for gi in range(20):
                if succ[gi]:
                    cp, cy = lab[v, gi]
                    table[cp, cy] += 1
                    seen.add((cp, cy))
            if fs.data[i]["n_points"][v] > 0:
                per_view.append(len(seen))
    assert s["successful_per_bin"] == table.tolist()
    assert table.sum() == 26 * 4  # every successful grasp once per view
    assert s["empty_bins"] == [list(map(int, b)) for b in np.argwhere(table == 0)]
    assert s["n_empty_bins"] == int((table == 0).sum()) > 0
    bpv = s["bins_per_view"]
    assert bpv["views"] == 7 == len(per_view)
    assert bpv["min"] == min(per_view) and bpv["max"] == max(per_view)
    assert bpv["median"] == float(np.median(per_view))
    assert bpv["histogram"] == np.bincount(per_view, minlength=33).tolist()


def test_unlabelled_resolution_and_no_spec(fs):
    st = fs.open()
    b = compute_stats(st, BinSpec(16, 8))["bins"]
    assert b == {"spec": "y16p8", "ny": 16, "np": 8, "labelled": False, "available": ["y8p4"]}
    assert "bins" not in compute_stats(st)


def test_quick_reads_neither_points_nor_poses_the_default_checks_their_crc32c(fs, tmp_path):
    import shutil

    from store_factory import FactoryStore

    fs = FactoryStore(shutil.copytree(fs.path, tmp_path / "c.zarr"), fs.objects)
    want = compute_stats(fs.open(), BinSpec(8, 4), deep=False)
    # garbage of the same size (deleting them would now be reported as broken objects): any
    # read of these shards would fail its checksum
    for name in ("views/points", "views/grasps", "views/camera_pose", "grasps/pose"):
        for f in (fs.path / name / "c").rglob("*"):
            if f.is_file():
                f.write_bytes(bytes(255 - b for b in f.read_bytes()))
    got = compute_stats(fs.open(), BinSpec(8, 4), deep=False)
    assert got == want  # sizes only: nothing of these shards read
    deep = compute_stats(fs.open(), BinSpec(8, 4))  # the default: each listed file's crc32c
    assert {b["index"] for b in deep["broken"]} == set(np.flatnonzero(fs.open().done).tolist())
    assert all("crc32c" in b["problem"] for b in deep["broken"])


def test_empty_store_has_no_medians(tmp_path):
    fs = make_store(tmp_path / "e.zarr", n_objects=2, pending=(0, 1))
    s = compute_stats(fs.open(), BinSpec(8, 4))
    assert s["objects"]["done"] == 0 and s["views"]["total"] == 0
    assert s["views"]["points"]["median"] is None and s["grasps"]["success_fraction"] is None
    assert s["bins"]["objects"] == 0 and s["bins"]["n_empty_bins"] == 32
    json.dumps(s)  # still serialisable


def test_cli_json_equals_library(fs):
    r = CliRunner().invoke(app, ["stats", str(fs.path), "--ny", "8", "--np", "4", "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output) == compute_stats(fs.open(), BinSpec(8, 4))


def test_cli_table_and_plot(fs, tmp_path):
    png = tmp_path / "plots" / "stats.png"
    r = CliRunner().invoke(app, ["stats", str(fs.path), "--plot", str(png)], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    assert "synthetic failure of object 1" in r.output
    assert "successful grasps per bin" in r.output and "empty bins:" in r.output
    img = imread(png)
    assert png.stat().st_size > 0 and img.shape[0] > 200 and img.shape[1] > 800
    assert img[..., :3].std() > 0.05  # not a blank canvas


def test_cli_plot_without_labels_and_bad_inputs(fs, tmp_path):
    png = tmp_path / "s.png"
    args = ["stats", str(fs.path), "--ny", "16", "--np", "8", "--plot", str(png)]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    assert "labels y16p8 are not in the store" in r.output and imread(png).size > 0
    r = CliRunner().invoke(app, ["stats", str(fs.path), "--ny", "0"])
    assert r.exit_code == 2 and "yaw bins (--ny)" in r.output
    r = CliRunner().invoke(app, ["stats", str(tmp_path / "nothing.zarr")])
    assert r.exit_code == 2 and "no zarr store here" in r.output


def test_full_views_are_counted_and_ticks_sit_on_bin_edges(fs, tmp_path):
    s = compute_stats(fs.open(), BinSpec(8, 4))
    n = np.concatenate([fs.open().views(i).n_points for i in fs.data])
    assert s["views"]["full"] == int((n == 64).sum()) and s["views"]["points_max"] == 64

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from acbins.viz.plots import bin_degree_axes

    for ny, n_p in ((16, 8), (8, 4), (12, 3)):
        fig = Figure()
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        ax.imshow(np.zeros((n_p, ny)), extent=(0, 360, 180, 0), aspect="auto")
        bin_degree_axes(ax, ny, n_p)
        edges = set(np.round(np.linspace(0, 360, ny + 1), 9))
        assert set(np.round(ax.get_xticks(), 9)) <= edges  # every label on an edge
        marked = set(np.round(ax.get_xticks(minor=True), 9)) | set(np.round(ax.get_xticks(), 9))
        assert marked == edges  # every edge marked (matplotlib drops minors under majors)
        assert len(ax.get_xticks()) <= 9
        fig.canvas.draw()
        labels = [t.get_text() for t in ax.get_xticklabels()]
        assert all("." not in t for t in labels if t), labels  # 0, 45, 90: whole degrees
