"""pyrender backends (EGL, OSMesa) against analytic depth and the raycast backend.

A process can bind OpenGL to one platform only, and a GL context must not exist before a
fork, so every platform renders in its own fresh subprocess (one per platform, shared by the
tests through a module fixture); the assertions run here.
"""

import subprocess
import sys

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from acbins.conventions import Intrinsics
from acbins.render.backproject import pixel_rays
from acbins.render.cameras import camera_poses_for_mesh
from acbins.render.raycast import RaycastRenderer
from acbins.se3 import look_at

pytestmark = pytest.mark.gl

K = Intrinsics.from_fov()
SKIP = 77

WORKER = r"""
import sys
import numpy as np
import trimesh
from acbins.conventions import Intrinsics
from acbins.render.gl import GLUnavailableError, PyrenderRenderer

platform, src, dst = sys.argv[1:4]
data = np.load(src)
k = Intrinsics(**{f: data[f].item() for f in ("width", "height", "fx", "fy", "cx", "cy")})
out = {}
try:
    single = PyrenderRenderer(platform)
    multi = PyrenderRenderer(platform, multisample=True)
except GLUnavailableError as err:
    print(err)
    sys.exit(77)
for i in range(int(data["n_meshes"])):
    mesh = trimesh.Trimesh(data[f"v{i}"], data[f"f{i}"], process=False)
    out[f"single{i}"] = np.stack([single.depth(mesh, p, k) for p in data[f"poses{i}"]])
    out[f"multi{i}"] = np.stack([multi.depth(mesh, p, k) for p in data[f"poses{i}"]])
samples = (single.depth_samples(), multi.depth_samples())
out["samples"] = np.array([-1 if s is None else s for s in samples])
single.close()
# closing one renderer must leave the others working
out["after_close"] = multi.depth(mesh, data[f"poses{i}"][0], k)
multi.close()
np.savez(dst, **out)
"""


def box_depth(lo, hi, pose, k):
    """Analytic depth of an axis-aligned box (slab test), 0 where the pixel ray misses."""
    d = pixel_rays(k) @ pose[:3, :3].T
    o = pose[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (np.asarray(lo) - o) / d
        t2 = (np.asarray(hi) - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (tmax >= tmin) & (tmax > 0)
    return np.where(hit, np.where(tmin > 0, tmin, tmax), 0.0).reshape(k.height, k.width)


def _open_square(size=0.3):
    h = size / 2
    v = [[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]]
    return trimesh.Trimesh(vertices=v, faces=[[0, 1, 2], [0, 2, 3]], process=False)


def _cases():
    box_size = np.array([0.12, 0.08, 0.2])
    box = trimesh.creation.box(box_size)
    sphere = trimesh.creation.icosphere(3, 0.07)
    sphere.apply_translation([0.01, -0.02, 0.03])
    ring = trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.1)
    square = _open_square()
    up = np.array([0.0, 1.0, 0.0])
    both_sides = np.stack(
        [
            look_at(np.array([0.05, 0.02, 0.8]), np.zeros(3), up),
            look_at(np.array([-0.03, 0.04, -0.8]), np.zeros(3), up),
        ]
    )
    rng = np.random.default_rng(5)
    return {
        "box": (box, camera_poses_for_mesh(box, 4, rng)),
        "sphere": (sphere, camera_poses_for_mesh(sphere, 4, rng)),
        "ring": (ring, camera_poses_for_mesh(ring, 4, rng)),
        "square": (square, both_sides),
    }, box_size


@pytest.fixture(scope="module", params=["egl", "osmesa"])
def gl_run(request, tmp_path_factory):
    platform = request.param
    cases, box_size = _cases()
    tmp = tmp_path_factory.mktemp(f"gl_{platform}")
    data = {"n_meshes": len(cases), **{f: getattr(K, f) for f in K.as_dict()}}
    for i, (mesh, poses) in enumerate(cases.values()):
        data.update({f"v{i}": mesh.vertices, f"f{i}": mesh.faces, f"poses{i}": poses})
    np.savez(tmp / "in.npz", **data)
    proc = subprocess.run(
        [sys.executable, "-c", WORKER, platform, str(tmp / "in.npz"), str(tmp / "out.npz")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if proc.returncode == SKIP:
        pytest.skip(f"no {platform} GL context: {proc.stdout.strip()}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = np.load(tmp / "out.npz")
    names = list(cases)
    out = {
        name: (cases[name][0], cases[name][1], res[f"single{i}"], res[f"multi{i}"])
        for i, name in enumerate(names)
    }
    last = out[names[-1]]
    np.testing.assert_array_equal(res["after_close"], last[3][0])
    return platform, out, box_size, res["samples"]


def _edge(mask, width=1):
    """Pixels within ``width`` of the silhouette boundary (either side)."""
    return ndimage.binary_dilation(mask, iterations=width) & ~ndimage.binary_erosion(
        mask, iterations=width
    )


def test_single_sampled_depth_buffer(gl_run):
    platform, _, _, samples = gl_run
    if platform == "egl":
        assert samples[0] == 0  # our renderer: one sample per pixel
        assert samples[1] > 1  # stock pyrender multisamples (what we undo)
    else:
        assert (samples == -1).all()  # OSMesa draws into its single-sampled default buffer


def test_box_depth_matches_analytic(gl_run):
    _, out, size, _ = gl_run
    _, poses, single, _ = out["box"]
    for pose, got in zip(poses, single, strict=True):
        want = box_depth(-size / 2, size / 2, pose, K)
        hit_got, hit_want = got > 0, want > 0
        wrong = hit_got != hit_want
        # GL snaps vertices to a sub-pixel grid: only pixel centres that lie almost exactly on
        # a silhouette edge may flip, a handful per view and all on the boundary
        assert wrong.sum() <= 5 and not (wrong & ~_edge(hit_want)).any()
        both = hit_got & hit_want
        assert np.abs(got[both] - want[both]).max() < 1e-5  # 0.01 mm


def test_matches_raycast(gl_run):
    _, out, _, _ = gl_run
    rc = RaycastRenderer()
    for name, (mesh, poses, single, _) in out.items():
        for pose, got in zip(poses, single, strict=True):
            want = rc.depth(mesh, pose, K)
            hit_got, hit_want = got > 0, want > 0
            assert hit_want.sum() > 500, name
            edge = _edge(hit_want)
            wrong = hit_got != hit_want
            assert wrong.sum() <= max(5, 0.002 * edge.sum()), name
            assert not (wrong & ~edge).any(), name
            both = hit_got & hit_want
            err = np.abs(got[both] - want[both])
            # away from the silhouette, 0.05 mm everywhere; on it, a grazing triangle's depth
            # moves a lot with GL's vertex snapping, so allow a few such pixels
            assert err[~edge[both]].max() < 5e-5, name
            assert (err > 5e-5).sum() <= max(3, 0.002 * edge.sum()), name


def test_open_surface_seen_from_both_sides(gl_run):
    _, out, _, _ = gl_run
    _, poses, single, _ = out["square"]
    for pose, got in zip(poses, single, strict=True):
        assert (got > 0).mean() > 0.4
        # depth of the plane z = 0 at every pixel: t_z + (R ray)_z * depth = 0
        want = (-pose[2, 3] / (pixel_rays(K) @ pose[2, :3])).reshape(K.height, K.width)
        hit = got > 0
        assert np.abs(got[hit] - want[hit]).max() < 1e-5


def test_multisampling_would_shift_depth(gl_run):
    platform, out, size, _ = gl_run
    if platform != "egl":
        pytest.skip("only pyrender's EGL path multisamples")
    errs_single, errs_multi = [], []
    _, poses, single, multi = out["box"]
    for pose, s, m in zip(poses, single, multi, strict=True):
        want = box_depth(-size / 2, size / 2, pose, K)
        inner = ndimage.binary_erosion(want > 0, iterations=3)
        errs_single.append(np.abs(s - want)[inner])
        errs_multi.append(np.abs(m - want)[inner])
    # the reason for the single-sampled framebuffer: stock depth is off the pixel centre
    assert np.median(np.concatenate(errs_multi)) > 10 * np.median(np.concatenate(errs_single))
