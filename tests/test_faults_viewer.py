"""Fault injection, exposure through the viewer: `acbins view` answers only requests that name
it (Host) from its own pages (Origin); dataset strings reach the page as plain text; an
evaluation's samples index cannot point outside its report; `show --html` cannot be broken by
an id and never overwrites a file silently."""

from __future__ import annotations

import http.client
import json
import socket

import numpy as np
import pytest
from faults_helpers import one_line, run_main, tree
from store_factory import make_store

import acbins.store as S
from acbins.bins import BinSpec
from acbins.errors import SourceError
from acbins.evaluate.samples import open_samples
from acbins.viz.origin import OriginPolicy

SPEC = BinSpec(8, 4)
LEAK = "![t](http://leak.example/leak.png) <img src=http://leak.example/x.png>"


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def fs(tmp_path_factory):
    p = tmp_path_factory.mktemp("view") / "s.zarr"
    fs = make_store(p, n_objects=3, n_views=2, n_grasps=20, n_points=32, pending=(2,))
    S.write_failure(p, 2, "render", RuntimeError(LEAK))  # a failure message holding markdown
    return fs


def _get(port: int, host: str, origin: str | None = None, upgrade: bool = False) -> int:
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    headers = {"Host": host}
    if origin is not None:
        headers["Origin"] = origin
    if upgrade:
        headers.update({"Upgrade": "websocket", "Connection": "Upgrade",
                        "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
                        "Sec-WebSocket-Version": "13"})
    try:
        c.request("GET", "/", headers=headers)
        return c.getresponse().status
    finally:
        c.close()


def test_the_viewer_answers_only_its_own_host_and_origin(fs):
    from acbins.viz.viewer import DatasetViewer, ViewerOptions

    port = _port()
    v = DatasetViewer(fs.path, ViewerOptions(SPEC), port=port, log=lambda s: None,
                      allow_origins=("mybox",))
    try:
        port = v.server.get_port()
        assert _get(port, f"127.0.0.1:{port}") == 200
        assert _get(port, f"localhost:{port}") == 200
        assert _get(port, f"mybox:{port}") == 200  # named with --allow-origin
        assert _get(port, f"evil.example:{port}") == 403  # DNS rebinding
        assert _get(port, f"127.0.0.1:{port + 1}") == 403
        # the websocket: a page of another origin is refused, the viewer's own page is not
        assert _get(port, f"127.0.0.1:{port}", "http://evil.example", upgrade=True) == 403
        assert _get(port, f"127.0.0.1:{port}", "null", upgrade=True) == 403
        assert _get(port, f"127.0.0.1:{port}", f"http://127.0.0.1:{port}", upgrade=True) == 101
    finally:
        v.close()


def test_the_origin_policy_names_ports_and_schemes():
    p = OriginPolicy(("http://tunnel.local:9000",))
    assert p.refusal({"Host": "localhost:8080"}, 8080) is None
    assert p.refusal({"Host": "[::1]:8080", "Origin": "http://[::1]:8080"}, 8080) is None
    assert p.refusal({"Host": "tunnel.local:9000", "Origin": "http://tunnel.local:9000"},
                     8080) is None
    assert "Host" in p.refusal({"Host": "tunnel.local:8080"}, 8080)
    assert "Origin" in p.refusal({"Host": "localhost:8080", "Origin": "https://a.b"}, 8080)
    assert "Host (none)" in p.refusal({}, 8080)


def test_dataset_strings_reach_the_page_as_plain_text(fs, tmp_path):
    from acbins.viz import scene as Sc
    from acbins.viz.viewer import DatasetViewer, ViewerOptions

    rows = [{"method": f"gonet[y8p4]/{LEAK}", "object": fs.objects[0].id, "index": 0,
             "view": 0, "asked": [5, 99]}]
    (tmp_path / "rep").mkdir()
    (tmp_path / "rep" / "report.json").write_text(json.dumps({"trials": rows}))
    opts = ViewerOptions(SPEC, object_index=2, trials=Sc.load_trials(tmp_path / "rep"))
    logged: list[str] = []
    v = DatasetViewer(fs.path, opts, port=_port(), log=logged.append)
    try:
        shown = [v.g_info, v._status]
        assert "leak.example" in v.g_info.content  # the failure message is shown ...
        v._goto_trial()
        shown += [v.g_trial_info, v._status]
        for h in shown:  # ... in HTML elements, escaped: no markdown, no tag
            assert type(h).__name__ == "GuiHtmlHandle", type(h).__name__
            assert ("<img" not in h.content and "&lt;img" in h.content) or "leak" not in h.content
        # the viewer's markdown elements (fixed help texts) never carry a dataset string
        md = [h for h in vars(v).values() if type(h).__name__ == "GuiMarkdownHandle"]
        assert md and not [h for h in md if "leak" in h.content]
        # an asked bin outside the grid's resolution is said, not silently dropped
        assert "asks bins [99]" in logged[-1]
    finally:
        v.close()


def test_saved_samples_asking_bins_outside_the_grid_are_said(fs, tmp_path):
    from acbins.evaluate import samples
    from acbins.viz import scene as Sc
    from acbins.viz.viewer import DatasetViewer, ViewerOptions

    rows = [{"method": "gonet[y8p4]/pca", "object": fs.objects[0].id, "index": 0, "view": 0,
             "asked": [5]}]
    (tmp_path / "rep").mkdir()
    (tmp_path / "rep" / "report.json").write_text(json.dumps({"trials": rows}))
    t = samples.TrialSamples.of("gonet[y8p4]/pca", 0, 0, np.tile(np.eye(4), (2, 1, 1)),
                                np.ones(2, bool), np.ones(2, np.int8), np.zeros(2), [5, 200],
                                np.array([5, 200]))
    t.trial = 0
    samples.write_samples(tmp_path / "rep", [(fs.objects[0].id, [t])])
    opts = ViewerOptions(SPEC, trials=Sc.load_trials(tmp_path / "rep"),
                         trial_samples=open_samples(tmp_path / "rep"))
    logged: list[str] = []
    v = DatasetViewer(fs.path, opts, port=_port(), log=logged.append)
    try:
        v._goto_trial()
        assert "asks bins [200]" in logged[-1], logged
    finally:
        v.close()


def _samples(tmp_path, file):
    d = tmp_path / "rep" / "samples"
    d.mkdir(parents=True)
    (d / "index.json").write_text(json.dumps({"format": "acbins-evaluation-samples",
                                              "version": 1, "objects": [
                                                  {"object": "a", "index": 0, "file": file,
                                                   "trials": [0]}]}))
    return tmp_path / "rep"


@pytest.mark.parametrize("file", ["../../secret.npz", "/etc/passwd", "sub/../../x.npz"])
def test_a_samples_index_pointing_outside_its_report_is_refused(tmp_path, file):
    from acbins.evaluate import samples

    rep = _samples(tmp_path, file)
    doc = json.loads((rep / "samples" / "index.json").read_text())
    doc["format"] = samples.FORMAT
    (rep / "samples" / "index.json").write_text(json.dumps(doc))
    with pytest.raises(SourceError, match="outside the report's samples folder"):
        open_samples(rep)


def test_saved_samples_with_nan_poses_are_refused_naming_the_file(tmp_path):
    from acbins.evaluate import samples

    t = samples.TrialSamples.of("gonet[y8p4]/pca", 0, 0, np.tile(np.eye(4), (3, 1, 1)),
                                np.ones(3, bool), np.ones(3, np.int8), np.zeros(3),
                                [5], np.full(3, 5))
    t.trial = 0
    t.poses[1, 0, 3] = np.nan
    t.poses[2, :2, 0] = np.inf
    samples.write_samples(tmp_path / "rep", [("a", [t])])
    s = open_samples(tmp_path / "rep")
    with pytest.raises(SourceError, match=r"object_00000\.npz: 3 values .* not finite"):
        s.get(0)


# --- show --html ---------------------------------------------------------------------------------
def test_show_html_escapes_the_embedded_json_and_keeps_an_existing_file(fs, tmp_path, capsys):
    from acbins.viz.html import embed_json

    doc = {"object": {"id": "x<!--<script>alert(1)</script>&amp;"}, "n": 1}
    data = embed_json(doc)
    assert not set("<>&") & set(data)  # nothing in the data can open or close a tag
    assert json.loads(data) == doc  # the same JSON
    out = tmp_path / "page.html"
    out.write_text("my page")
    before = tree(tmp_path)
    code, text = run_main(capsys, "show", fs.path, "--object", "0", "--html", out)
    assert code == 2 and "exists; refusing to overwrite it" in text and one_line(text), text
    assert tree(tmp_path) == before
    code, text = run_main(capsys, "show", fs.path, "--object", "0", "--html", out, "--overwrite")
    assert code == 0, text
    assert "my page" not in out.read_text()
