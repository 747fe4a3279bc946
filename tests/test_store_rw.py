"""Writer and reader: round trips, records, resume/mismatch, versions, laziness."""

from __future__ import annotations

import json
import multiprocessing as mp
import pickle

import numpy as np
import pytest
import zarr

import acbins.store as S
from acbins.bins import BinSpec
from acbins.store import layout
from acbins.store.schema import parse_version

O, V, G, N = 3, 4, 5, 16  # noqa: E741 - the design's names
SETTINGS = {"views": V, "grasps": G, "points": N, "seed": 7}
OBJECTS = [
    ("Mug_10f6e09036350e92b3f21f1137c3c347_0.000268", "Mug", "a" * 64, "train", 0.000268),
    ("Cup_ünïcode_1.5", "Cup", "b" * 64, "test", 1.5),
    ("Bowl_x_2", "Bowl", "c" * 64, "train", 2.0),
]


def make(tmp_path, **kw):
    p = tmp_path / "s.zarr"
    S.create_store(
        p, settings=kw.pop("settings", SETTINGS), objects=kw.pop("objects", OBJECTS), **kw
    )
    return p


def object_data(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "pose": rng.normal(size=(G, 4, 4)),
        "success": rng.random(G) > 0.5,
        "camera_pose": rng.normal(size=(V, 4, 4)),
        "points": rng.normal(size=(V, N, 3)),
        "n_points": rng.integers(0, N + 1, V),
        "grasps7": rng.normal(size=(V, G, 7)),
    }


def assert_object(st: S.Store, i: int, d: dict) -> None:
    v = st.views(i)
    g = st.grasps(i)
    np.testing.assert_array_equal(v.camera_pose, d["camera_pose"].astype(np.float32))
    np.testing.assert_array_equal(v.points, d["points"].astype(np.float32))
    np.testing.assert_array_equal(v.n_points, d["n_points"])
    np.testing.assert_array_equal(v.grasps7, d["grasps7"].astype(np.float32))
    np.testing.assert_array_equal(g.pose, d["pose"].astype(np.float32))
    np.testing.assert_array_equal(g.success, d["success"])
    assert v.points.dtype == np.float32 and v.n_points.dtype == np.int32
    assert g.success.dtype == np.bool_


def test_round_trip_equals_float32(tmp_path):
    p = make(tmp_path)
    data = {i: object_data(i) for i in range(O)}
    for i, d in data.items():
        rec = S.write_object(p, i, S.ObjectData(**d))
        assert rec.index == i and rec.id == OBJECTS[i][0] and rec.stage == "write"
    st = S.open(p)
    assert (st.n_objects, st.n_views, st.n_grasps, st.n_points) == (O, V, G, N)
    for i, d in data.items():
        assert_object(st, i, d)
    one = st.view(1, 2)
    np.testing.assert_array_equal(one.points, data[1]["points"][2].astype(np.float32))
    assert int(one.n_points) == data[1]["n_points"][2]


def test_strings_and_scale_round_trip(tmp_path):
    st = S.open(make(tmp_path))
    t = st.objects
    assert t.id.tolist() == [o[0] for o in OBJECTS]
    assert t.category.tolist() == ["Mug", "Cup", "Bowl"]
    assert t.mesh_sha256.tolist() == [o[2] for o in OBJECTS]
    assert t.split.tolist() == ["train", "test", "train"]
    np.testing.assert_array_equal(t.scale, [o[4] for o in OBJECTS])
    assert t.scale.dtype == np.float64
    assert t.index("Cup_ünïcode_1.5") == 1
    assert len(t) == O


def test_root_attrs_describe_the_dataset(tmp_path):
    src = {"path": "/data/acronym", "n_files": 3, "content_sha256": "d" * 64}
    st = S.open(make(tmp_path, source=src))
    a = st.attrs
    assert a.format_version == S.FORMAT_VERSION
    assert a.settings.seed == 7 and a.settings.views == V
    assert a.source is not None and a.source.n_files == 3
    assert (a.counts.objects, a.counts.views, a.counts.grasps, a.counts.points) == (O, V, G, N)
    assert a.intrinsics.width == 400
    assert a.conventions["yaw_convention"] == "atan2_mod_2pi"


def test_done_and_failure_records(tmp_path):
    p = make(tmp_path)
    assert S.done_indices(p) == []
    S.write_failure(p, 0, "render", RuntimeError("GL context lost"))
    try:
        raise ValueError("bad mesh")
    except ValueError as e:
        S.write_failure(p, 2, "transform", e)
    f = S.failures(p)
    assert sorted(f) == [0, 2]
    assert (f[0].stage, f[0].error_type, f[0].message) == (
        "render",
        "RuntimeError",
        "GL context lost",
    )
    assert f[2].traceback is not None and "bad mesh" in f[2].traceback
    assert f[2].id == OBJECTS[2][0]
    S.write_object(p, 0, S.ObjectData(**object_data(0)))
    st = S.open(p)
    assert S.done_indices(p) == [0]
    np.testing.assert_array_equal(st.done, [True, False, False])
    assert sorted(st.failures) == [2], "a success clears the object's old failure record"
    with pytest.raises(S.StoreError, match="no done-record"):
        st.views(2)
    assert st.views(2, require_done=False).points.shape == (V, N, 3)


def test_records_keep_the_store_a_pure_zarr_hierarchy(tmp_path):
    p = make(tmp_path)
    S.write_object(p, 1, S.ObjectData(**object_data(1)))
    S.write_failure(p, 2, "render", "boom")
    S.create_labels(p, BinSpec(4, 2))
    # Listing every member must not warn (pytest turns warnings into errors).
    names = [k for k, _ in zarr.open_group(p, mode="r").members(max_depth=None)]
    assert "done/000001" in names and "failures/000002" in names
    rec = zarr.open_group(p, path="done/000001", mode="r").attrs
    assert rec["id"] == OBJECTS[1][0]


def test_labels_round_trip_and_resume(tmp_path):
    p = make(tmp_path)
    S.create_labels(p, BinSpec(8, 4), {"note": "paper"})
    S.create_labels(p, BinSpec(8, 4), {"note": "paper"})  # resume: no-op
    S.create_labels(p, BinSpec(16, 8))
    with pytest.raises(S.StoreMismatch, match=r"labels\.y8p4\.attrs\.note"):
        S.create_labels(p, BinSpec(8, 4), {"note": "other"})
    rng = np.random.default_rng(3)
    lab = np.stack([rng.integers(0, 4, (V, G)), rng.integers(0, 8, (V, G))], axis=-1)
    S.write_labels(p, BinSpec(8, 4), 2, lab)
    st = S.open(p)
    assert st.label_specs() == ["y16p8", "y8p4"]
    np.testing.assert_array_equal(st.labels("y8p4", 2), lab)
    assert st.labels("y8p4", 2).dtype == np.uint8
    np.testing.assert_array_equal(st.labels_done("y8p4"), [False, False, True])
    assert S.done_indices(p, "y8p4") == [2] and S.done_indices(p) == []
    assert st.label_spec("y8p4").attrs == {"note": "paper"}
    with pytest.raises(S.StoreError, match="no done-record for its labels y8p4"):
        st.labels("y8p4", 0)
    with pytest.raises(S.StoreError, match="no labels 'y2p2'"):
        st.labels("y2p2", 0)
    with pytest.raises(S.StoreError, match="c_yaw in"):
        S.write_labels(p, BinSpec(8, 4), 1, np.full((V, G, 2), 3) + np.array([0, 5]))
    with pytest.raises(S.StoreError, match="not created"):
        S.write_labels(p, BinSpec(2, 2), 1, np.zeros((V, G, 2), int))
    S.write_failure(p, 1, "label", "nan approach", bins=BinSpec(8, 4))
    assert sorted(st.label_failures("y8p4")) == [1] and st.failures == {}


def test_same_settings_resume_keeps_data(tmp_path):
    p = make(tmp_path)
    S.write_object(p, 1, S.ObjectData(**object_data(1)))
    st = S.create_store(p, settings=SETTINGS, objects=OBJECTS)
    assert st.done.tolist() == [False, True, False]
    assert_object(st, 1, object_data(1))


@pytest.mark.parametrize(
    ("change", "setting"),
    [
        ({"settings": {**SETTINGS, "views": V + 1}}, "settings.views"),
        ({"settings": {**SETTINGS, "seed": 8}}, "settings.seed"),
        ({"settings": {**SETTINGS, "backend": "osmesa"}}, "settings.backend"),
        (
            {"objects": [*OBJECTS[:2], ("Bowl_y_2", "Bowl", "c" * 64, "train", 2.0)]},
            "objects.id[2]",
        ),
        (
            {"objects": [*OBJECTS[:2], ("Bowl_x_2", "Bowl", "c" * 64, "test", 2.0)]},
            "objects.split[2]",
        ),
        ({"objects": OBJECTS[:2]}, "counts.objects"),
        ({"source": {"path": "/x", "n_files": 1, "content_sha256": "e" * 64}}, "source"),
    ],
)
def test_mismatch_names_the_setting(tmp_path, change, setting):
    p = make(tmp_path)
    kw = {"settings": SETTINGS, "objects": OBJECTS, **change}
    with pytest.raises(S.StoreMismatch) as e:
        S.create_store(p, **kw)
    assert e.value.setting == setting
    assert str(p) in str(e.value) and setting in str(e.value)


def test_overwrite_replaces_a_store(tmp_path):
    p = make(tmp_path)
    S.write_object(p, 0, S.ObjectData(**object_data(0)))
    st = S.create_store(p, settings={**SETTINGS, "views": 2}, objects=OBJECTS, overwrite=True)
    assert st.n_views == 2 and not st.done.any()


def test_refuses_a_directory_that_is_not_a_store(tmp_path):
    d = tmp_path / "notes"
    d.mkdir()
    (d / "thesis.tex").write_text("precious")
    with pytest.raises(S.StoreError, match="not a zarr store"):
        S.create_store(d, settings=SETTINGS, objects=OBJECTS, overwrite=True)
    assert (d / "thesis.tex").exists()


@pytest.mark.parametrize(
    ("objects", "match"),
    [
        ([("a", "c", "0" * 64, "val", 1.0)], "split must be one of"),
        ([("a", "c", "0" * 64, "train", 1.0)] * 2, "more than once"),
        ([("a", "c", "0" * 64, "train", -1.0)], "scale must be positive"),
        ([("a", "c", "0" * 64)], "expected \\(id, category"),
    ],
)
def test_bad_object_tables_are_refused(tmp_path, objects, match):
    with pytest.raises(S.StoreError, match=match):
        S.create_store(tmp_path / "s.zarr", settings=SETTINGS, objects=objects)


def test_write_object_validates_inputs(tmp_path):
    p = make(tmp_path)
    d = object_data(0)
    with pytest.raises(S.StoreError, match=r"views/points: expected shape \(4, 16, 3\)"):
        S.write_object(p, 0, S.ObjectData(**{**d, "points": d["points"][:, :8]}))
    with pytest.raises(S.StoreError, match="out of range"):
        S.write_object(p, 3, S.ObjectData(**d))
    with pytest.raises(S.StoreError, match="n_points: values must be in"):
        S.write_object(p, 0, S.ObjectData(**{**d, "n_points": np.full(V, N + 1)}))
    with pytest.raises(S.StoreError, match="NaN or inf"):
        S.write_object(p, 0, S.ObjectData(**{**d, "grasps7": np.full((V, G, 7), np.nan)}))
    with pytest.raises(S.StoreError, match="boolean"):
        S.write_object(p, 0, S.ObjectData(**{**d, "success": d["success"].astype(int)}))
    assert S.done_indices(p) == []


def _set_root_version(p, version: str, extra: dict | None = None) -> None:
    f = p / "zarr.json"
    doc = json.loads(f.read_text())
    doc["attributes"]["format_version"] = version
    doc["attributes"].update(extra or {})
    f.write_text(json.dumps(doc))


def test_newer_major_version_is_refused(tmp_path):
    p = make(tmp_path)
    _set_root_version(p, "2.0.0")
    with pytest.raises(S.StoreVersionError, match=r"format 2\.0\.0 is newer.*upgrade acbins"):
        S.open(p)


def test_newer_minor_version_with_new_fields_is_read(tmp_path):
    p = make(tmp_path)
    major, minor, _ = parse_version(S.FORMAT_VERSION)  # one minor version newer than this code
    _set_root_version(p, f"{major}.{minor + 1}.0", {"added_later": {"x": 1}})
    assert S.open(p).n_views == V


def test_not_a_store_is_refused(tmp_path):
    with pytest.raises(S.StoreError, match=r"zarr\.json missing"):
        S.open(tmp_path)
    zarr.create_group(str(tmp_path / "plain.zarr"))
    with pytest.raises(S.StoreError, match="not an acbins store"):
        S.open(tmp_path / "plain.zarr")


def test_opening_is_lazy_and_pickles_without_arrays(tmp_path):
    p = make(tmp_path)
    S.write_object(p, 0, S.ObjectData(**object_data(0)))
    st = S.open(p)
    assert st._arrays == {} and st._shards == {}, "open must not open arrays"
    st.views(0)
    assert st._arrays or st._shards
    st2 = pickle.loads(pickle.dumps(st))
    assert st2._arrays == {} and st2._shards == {}
    assert_object(st2, 0, object_data(0))


def _read_in_child(st: S.Store, q) -> None:  # runs in a forked child
    q.put((st.views(0).points.sum().item(), len(st._arrays) + len(st._shards)))


def test_store_reopens_arrays_after_fork(tmp_path):
    p = make(tmp_path)
    S.write_object(p, 0, S.ObjectData(**object_data(0)))
    st = S.open(p)
    want = st.views(0).points.sum().item()  # parent opened arrays before the fork
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=_read_in_child, args=(st, q))
    proc.start()
    got, n_open = q.get(timeout=60)
    proc.join(60)
    assert proc.exitcode == 0
    assert got == want and n_open == 4


def test_arrays_are_byte_identical_across_runs(tmp_path):
    def build(name):
        p = tmp_path / name
        S.create_store(p, settings=SETTINGS, objects=OBJECTS)
        for i in (2, 0, 1):
            S.write_object(p, i, S.ObjectData(**object_data(i)))
        return p

    a, b = build("a.zarr"), build("b.zarr")
    names = [s.name for s in layout.data_arrays(O, V, G, N)] + [
        n for n in [*layout.OBJECT_ARRAYS, "objects/scale"]
    ]
    for name in names:
        fa = sorted(q.relative_to(a) for q in (a / name).rglob("*") if q.is_file())
        fb = sorted(q.relative_to(b) for q in (b / name).rglob("*") if q.is_file())
        assert fa == fb
        for f in fa:
            assert (a / f).read_bytes() == (b / f).read_bytes(), f


def test_creates_in_new_or_empty_directories_and_leaves_no_temporaries(tmp_path):
    nested = tmp_path / "a" / "b" / "s.zarr"
    assert S.create_store(nested, settings=SETTINGS, objects=OBJECTS).n_objects == O
    empty = tmp_path / "empty.zarr"
    empty.mkdir()
    assert S.create_store(empty, settings=SETTINGS, objects=OBJECTS).n_objects == O
    leftovers = [q.name for q in tmp_path.rglob("*.creating")]
    assert leftovers == []


def test_empty_object_list_makes_an_empty_store(tmp_path):
    st = S.create_store(tmp_path / "s.zarr", settings=SETTINGS, objects=[])
    assert st.n_objects == 0 and st.done.shape == (0,) and len(st.objects) == 0
