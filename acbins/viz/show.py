"""The picture of one view (``acbins show``), after the GoNet paper's figures.

Three panels, all in the view's camera frame (OpenCV: x right, y down, z forward; metres):

1. the point cloud as the camera sees it (projected with the store's intrinsics), with the
   view's grasps drawn as 6-DOF GraspNet-style gripper markers coloured by their bin;
2. the sphere of approach directions cut into the pitch/yaw bins (pitch from the optical axis
   +z, yaw about it from +x), with each grasp's approach direction on it;
3. the bins as a yaw x pitch grid with the number of grasps of this view in each.

A bin's colour is the same in all three: its hue is the yaw bin, its shade the pitch bin.
Matplotlib's object API with the Agg canvas: no pyplot, no display, no global backend.
"""

from __future__ import annotations

from pathlib import Path

import mpl_toolkits.mplot3d  # noqa: F401 - registers the "3d" projection
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import hsv_to_rgb
from matplotlib.figure import Figure

from acbins import se3
from acbins.bins import DEFAULT_BINS, BinSpec
from acbins.conventions import APPROACH_AXIS, CONTROL_POINTS
from acbins.seeds import Stream, rng_for
from acbins.store.errors import StoreError
from acbins.store.reader import Store
from acbins.viz.plots import bin_degree_axes

# The gripper marker: base -> between the finger bases -> across the fingers -> fingertips
# (6-DOF GraspNet's control points, grasp frame).
_MID = np.array([0.0, 0.0, CONTROL_POINTS[2, 2]])
MARKER_POINTS = np.stack([CONTROL_POINTS[0], _MID, *CONTROL_POINTS[2:6]])  # (6, 3)
MARKER_SEGMENTS = ((0, 1), (2, 3), (2, 4), (3, 5))  # index pairs into MARKER_POINTS


def bin_colors(spec: BinSpec) -> np.ndarray:
    """RGB colours ``(n_bins, 3)`` by flat bin index: hue = yaw bin, shade = pitch bin."""
    c_pitch, c_yaw = np.divmod(np.arange(spec.n_bins), spec.ny)
    t = c_pitch / max(spec.np - 1, 1)
    hsv = np.stack([(c_yaw + 0.5) / spec.ny, 0.95 - 0.55 * t, 0.95 - 0.4 * t], axis=-1)
    return hsv_to_rgb(hsv)


def resolve_object(store: Store, key: str | int) -> int:
    """Store index of an object given by its id (``objects/id``) or by its index."""
    ids = store.objects.id
    if isinstance(key, str) and key in set(ids.tolist()):
        return store.objects.index(key)
    try:
        i = int(key)
    except ValueError:
        raise StoreError(store.path, f"no object with id {key!r}") from None
    if not 0 <= i < store.n_objects:
        raise StoreError(store.path, f"object index {i} out of range [0, {store.n_objects})")
    return i


def view_labels(
    store: Store, index: int, view: int, spec: BinSpec, grasps7: np.ndarray
) -> tuple[np.ndarray, str]:
    """``([c_pitch, c_yaw] (G, 2), source)``: the stored labels of ``spec`` where the store has
    them for this object, else computed from ``grasps7 (G, 7)`` by :class:`BinSpec`."""
    if spec.name in store.label_specs() and store.labels_done(spec.name)[index]:
        return store.labels(spec.name, index)[view].astype(np.int64), "stored"
    R = se3.matrix_from_quat(np.asarray(grasps7[:, 3:7], dtype=np.float64))
    return spec.label(R[..., APPROACH_AXIS]).astype(np.int64), "computed"


def _project(p: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame points ``(..., 3)`` -> continuous image coordinates ``(..., 2)``."""
    z = p[..., 2:3]
    return (p[..., :2] / z) * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])


def _camera_panel(ax: Axes, pts, poses, flat, colours, K, size, failed_poses) -> None:
    w, h = size
    spans = []
    if len(pts):
        uv = _project(pts, K)
        z0, z1 = float(pts[:, 2].min()), float(pts[:, 2].max())
        # black (near) to mid grey (far): every point stays visible on white and under colour
        sc = ax.scatter(
            uv[:, 0],
            uv[:, 1],
            c=pts[:, 2],
            cmap="gray",
            vmin=z0,
            vmax=z1 + (z1 - z0 + 1e-6),
            s=5,
            linewidths=0,
            zorder=2,
        )
        ax.figure.colorbar(sc, ax=ax, fraction=0.046, pad=0.02, label="depth z (m)")
        spans.append(uv)
    for T, col, lw, zorder in [(failed_poses, None, 0.7, 1), (poses, colours, 1.6, 3)]:
        if len(T) == 0:
            continue
        m = se3.transform_points(T, MARKER_POINTS)  # (k, 6, 3)
        front = (m[..., 2] > 1e-3).all(axis=1)
        uv = _project(m[front], K)
        cs = (np.full((len(T), 3), 0.55) if col is None else col[flat])[front]
        seg = np.stack([uv[:, list(a)] for a in MARKER_SEGMENTS], axis=1)  # (k, 4, 2, 2)
        ax.add_collection(
            LineCollection(
                seg.reshape(-1, 2, 2),
                colors=np.repeat(cs, len(MARKER_SEGMENTS), 0),
                linewidths=lw,
                alpha=0.9,
                zorder=zorder,
            )
        )
        spans.append(uv.reshape(-1, 2))
    ax.add_patch(_image_border(w, h))
    if spans:
        allp = np.concatenate(spans)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        pad = 0.08 * max(hi - lo) + 5
        lo, hi = np.maximum(lo - pad, [0, 0]), np.minimum(hi + pad, [w, h])
        if (hi > lo).all():
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(hi[1], lo[1])
    else:
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u (pixels)")
    ax.set_ylabel("v (pixels)")


def _image_border(w: int, h: int):
    from matplotlib.patches import Rectangle

    return Rectangle((0, 0), w, h, fill=False, ec="0.5", lw=0.8, ls="--")


def _to_plot(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera (x right, y down, z forward) -> plot axes (x, z into the page, -y up)."""
    return v[..., 0], v[..., 2], -v[..., 1]


def _sphere_panel(ax, spec: BinSpec, approach, flat, colours, counts) -> None:
    for f in range(spec.n_bins):
        iv = spec.intervals(f)
        p = np.linspace(iv[0, 0], iv[0, 1], 7)
        y = np.linspace(iv[1, 0], iv[1, 1], max(3, 48 // spec.ny + 1))
        P, Y = np.meshgrid(p, y)
        d = np.stack([np.sin(P) * np.cos(Y), np.sin(P) * np.sin(Y), np.cos(P)], axis=-1)
        X, Z, U = _to_plot(d)
        alpha = 0.55 if counts[f] else 0.08
        ax.plot_surface(
            X, Z, U, color=colours[f], alpha=alpha, linewidth=0.2, edgecolor="0.3", shade=False
        )
    if len(approach):
        X, Z, U = _to_plot(1.04 * approach)
        ax.scatter(
            X, Z, U, c=colours[flat], s=14, edgecolors="black", linewidths=0.4, depthshade=False
        )
    ax.quiver(0, 0, 0, 0, 1.5, 0, color="black", arrow_length_ratio=0.12, lw=1.2)
    ax.text(0, 1.6, 0, "+z (optical axis, pitch 0)", fontsize=7)
    ax.quiver(0, 0, 0, 1.4, 0, 0, color="tab:red", arrow_length_ratio=0.12, lw=1.0)
    ax.text(1.45, 0, 0, "+x (yaw 0)", fontsize=7, color="tab:red")
    ax.set_xlabel("x (right)")
    ax.set_ylabel("z (forward)")
    ax.set_zlabel("-y (up)")
    ax.set_box_aspect((1, 1, 1))
    lim = (-1.2, 1.2)
    ax.set_xlim(*lim)
    ax.set_ylim(*lim)
    ax.set_zlim(*lim)
    ax.view_init(elev=22, azim=-60)


def _grid_panel(ax: Axes, spec: BinSpec, colours, counts) -> None:
    rgb = colours.reshape(spec.np, spec.ny, 3)
    occupied = (counts > 0).reshape(spec.np, spec.ny)
    img = np.where(occupied[..., None], rgb, 0.35 * rgb + 0.65)  # empty bins washed out
    ax.imshow(img, extent=(0, 360, 180, 0), aspect="auto", interpolation="nearest")
    dy, dp = 360 / spec.ny, 180 / spec.np
    for cp, cy in np.ndindex(spec.np, spec.ny):
        n = int(counts[cp * spec.ny + cy])
        ax.text(
            (cy + 0.5) * dy,
            (cp + 0.5) * dp,
            str(n) if n else "·",
            ha="center",
            va="center",
            fontsize=8 if spec.n_bins <= 64 else 6,
        )
    bin_degree_axes(ax, spec.ny, spec.np)


def show_view(
    store: Store,
    index: int,
    view: int,
    spec: BinSpec = DEFAULT_BINS,
    out: str | Path | None = None,
    *,
    max_grasps: int = 40,
    failed: bool = False,
    seed: int = 0,
    dpi: int = 110,
) -> Figure:
    """The figure of view ``view`` of object ``index`` (see the module docstring); written as
    a PNG to ``out`` when given. Draws up to ``max_grasps`` successful grasps (a seeded random
    subset) and, with ``failed``, as many failed ones in grey; the sphere and grid count all
    successful grasps of the view."""
    v = store.view(index, view)
    success = store.grasps(index).success
    labels, source = view_labels(store, index, view, spec, v.grasps7)
    flat = spec.flat(labels)
    colours = bin_colors(spec)
    counts = np.bincount(flat[success], minlength=spec.n_bins)
    rng = rng_for(Stream.PICTURE, seed, index, view)

    def pick(mask: np.ndarray) -> np.ndarray:
        idx = np.flatnonzero(mask)
        if len(idx) > max_grasps:
            idx = np.sort(rng.choice(idx, size=max_grasps, replace=False))
        return idx

    good, bad = pick(success), (pick(~success) if failed else np.zeros(0, dtype=np.int64))
    poses = se3.pose_from_7(v.grasps7)
    n = int(v.n_points)
    pts = np.asarray(v.points[:n], dtype=np.float64)
    pts = pts[pts[:, 2] > 0]
    intr = store.attrs.intrinsics
    K = np.array([[intr.fx, 0, intr.cx], [0, intr.fy, intr.cy], [0, 0, 1.0]])
    R = poses[success, :3, APPROACH_AXIS]

    fig = Figure(figsize=(17, 5.6), layout="constrained")
    FigureCanvasAgg(fig)
    a1 = fig.add_subplot(1, 3, 1)
    _camera_panel(
        a1, pts, poses[good], flat[good], colours, K, (intr.width, intr.height), poses[bad]
    )
    a1.set_title(
        f"camera view: {n} points, {len(good)} of {int(success.sum())} good grasps"
        + (f", {len(bad)} failed (grey)" if failed else "")
    )
    a2 = fig.add_subplot(1, 3, 2, projection="3d")
    _sphere_panel(a2, spec, R, flat[success], colours, counts)
    a2.set_title(f"approach directions on the {spec.name} bins (camera frame)")
    a3 = fig.add_subplot(1, 3, 3)
    _grid_panel(a3, spec, colours, counts)
    a3.set_title(
        f"good grasps per bin ({source} labels): "
        f"{int((counts > 0).sum())} of {spec.n_bins} bins occupied"
    )
    oid = store.objects.id[index]
    fig.suptitle(f"{oid}  (object {index}, view {view} of {store.n_views})")
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=dpi)
    return fig
