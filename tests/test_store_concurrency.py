"""Many processes writing different objects of one store at once lose nothing."""

from __future__ import annotations

import multiprocessing as mp

import numpy as np

import acbins.store as S
from acbins.bins import BinSpec

O, V, G, N = 6, 4, 5, 16  # noqa: E741 - the design's names


def _data(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "pose": rng.normal(size=(G, 4, 4)),
        "success": rng.random(G) > 0.5,
        "camera_pose": rng.normal(size=(V, 4, 4)),
        "points": rng.normal(size=(V, N, 3)),
        "n_points": rng.integers(1, N + 1, V),
        "grasps7": rng.normal(size=(V, G, 7)),
    }


def test_concurrent_writers_of_different_objects_lose_nothing(tmp_path):
    p = tmp_path / "s.zarr"
    objs = [(f"obj{i}", "c", "0" * 64, "train", 1.0) for i in range(O + 1)]
    S.create_store(p, settings={"views": V, "grasps": G, "points": N}, objects=objs)
    S.create_labels(p, BinSpec(4, 2))
    ctx = mp.get_context("spawn")
    # Neighbouring objects (i, i+1) share no shard; they are written at the same time by
    # different processes. The library functions are the targets: nothing from this test
    # module has to be importable in the children.
    with ctx.Pool(3) as pool:
        data = [
            pool.apply_async(S.write_object, (str(p), i, S.ObjectData(**_data(i))))
            for i in range(O)
        ]
        labs = [
            pool.apply_async(S.write_labels, (str(p), BinSpec(4, 2), i, np.full((V, G, 2), i % 2)))
            for i in range(O)
        ]
        fail = pool.apply_async(S.write_failure, (str(p), O, "render", "only a record"))
        recs = [r.get(timeout=120) for r in data]
        for r in labs:
            r.get(timeout=120)
        fail.get(timeout=120)
    assert len({r.pid for r in recs}) > 1, "the writes did not run in several processes"
    st = S.open(p)
    assert st.done.tolist() == [True] * O + [False]
    assert st.labels_done("y4p2").tolist() == [True] * O + [False]
    assert list(st.failures) == [O]
    for i in range(O):
        d = _data(i)
        v, g = st.views(i), st.grasps(i)
        np.testing.assert_array_equal(v.points, d["points"].astype(np.float32))
        np.testing.assert_array_equal(v.grasps7, d["grasps7"].astype(np.float32))
        np.testing.assert_array_equal(v.n_points, d["n_points"])
        np.testing.assert_array_equal(g.pose, d["pose"].astype(np.float32))
        np.testing.assert_array_equal(g.success, d["success"])
        np.testing.assert_array_equal(st.labels("y4p2", i), np.full((V, G, 2), i % 2))
