"""What the viewer and the HTML file draw, built from a store, pure numpy (no drawing here).

Everything is in one view's camera frame (OpenCV: x right, y down, z forward; metres): the
view's valid points, its grasps as 4x4 poses, their success labels and their pitch/yaw bins
(the store's labels where it has them, else computed by :class:`acbins.bins.BinSpec`). The
grippers are drawn as 6-DOF GraspNet's control-point wireframe (:func:`acbins.gripper.
control_points`): base -> between the finger bases, across the finger bases, each finger to
its tip. Colours: a bin's colour is :func:`acbins.viz.show.bin_colors`' (hue = yaw bin, shade =
pitch bin), the same as ``acbins show``'s PNG; by success, green succeeds and red fails. Samples
drawn over the dataset's grasps (an ``acbins sample`` overlay, an evaluation trial's samples)
are achromatic (black / grey / light grey, drawn thicker), since every hue is some bin's hue.

Also here: reading an ``acbins sample`` output (.npz) and the trials of an ``acbins evaluate``
report (``report.json``; it holds per-trial metrics and asked bins; the samples themselves are
in ``samples/`` when the run had ``--save-samples``, see :mod:`acbins.evaluate.samples`), and
what a trial's saved samples draw: :func:`trial_drawing`.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import trimesh

from acbins import se3
from acbins.bins import BinSpec
from acbins.errors import AcbinsError, SourceError
from acbins.gripper import control_points
from acbins.sources.npz import read_npz
from acbins.store.errors import StoreError
from acbins.store.reader import Store
from acbins.viz.show import bin_colors, view_labels

SuccessFilter = Literal["all", "success", "failed"]
ColourBy = Literal["bin", "success"]

GOOD_RGB = np.array([0.10, 0.70, 0.25])  # a successful grasp / a sample kept in its bin
BAD_RGB = np.array([0.85, 0.15, 0.15])  # a failed grasp / a sample outside its asked bin
# Overlay samples: no hue, so that they never read as a bin's colour (bin hues cover the circle)
OVERLAY_OK_RGB = np.array([0.05, 0.05, 0.05])  # kept (in its bin) and succeeded: black
OVERLAY_FAILED_RGB = np.array([0.50, 0.50, 0.50])  # kept and failed: grey
REJECTED_RGB = np.array([0.78, 0.78, 0.78])  # outside its asked bin(s): light grey
# wireframe: pairs of indices into [6 control points, finger-base midpoint (index 6)]
WIRE_SEGMENTS = ((0, 6), (2, 3), (2, 4), (3, 5))


class SceneError(AcbinsError):
    """A view cannot be drawn (object failed, not written yet, out of range); the message says
    why and is meant for the page and the terminal alike."""


# --- objects ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ObjectInfo:
    """One object's table row and state: ``done``, ``failed`` (with its stage and error) or
    ``pending`` (no done-record yet)."""

    index: int
    id: str
    category: str
    split: str
    state: Literal["done", "failed", "pending"]
    failure: str | None = None

    @property
    def label(self) -> str:
        """``"3: Mug_1a2b... (test)"``, with the state when the object has no data; a long id is
        cut in the middle (:func:`short_id`; the index keeps labels unique)."""
        tail = "" if self.state == "done" else f" [{self.state}]"
        return f"{self.index}: {short_id(self.id)} ({self.split}){tail}"


def _info(store: Store, i: int, done: bool, failure) -> ObjectInfo:
    ob = store.objects
    state = "done" if done else ("failed" if failure is not None else "pending")
    reason = (
        None if failure is None else f"{failure.stage}: {failure.error_type}: {failure.message}"
    )
    return ObjectInfo(i, str(ob.id[i]), str(ob.category[i]), str(ob.split[i]), state, reason)


def object_infos(store: Store) -> list[ObjectInfo]:
    """Every object of ``store`` in store order, with its state and failure reason."""
    done, fails = store.done, store.failures
    return [_info(store, i, bool(done[i]), fails.get(i)) for i in range(store.n_objects)]


def object_infos_one(store: Store, index: int) -> ObjectInfo:
    """:func:`object_infos` of one object."""
    return _info(store, index, bool(store.done[index]), store.failures.get(index))


# --- one view -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ViewScene:
    """One view, camera frame: ``points (N, 3)`` (valid points only), ``poses (G, 4, 4)``,
    ``success (G,)``, ``labels (G, 2)`` ``[c_pitch, c_yaw]`` of ``spec`` (``label_source`` says
    stored or computed), ``camera_pose (4, 4)`` (the camera in the object frame)."""

    info: ObjectInfo
    view: int
    n_views: int
    spec: BinSpec
    points: np.ndarray
    poses: np.ndarray
    success: np.ndarray
    labels: np.ndarray
    label_source: str
    camera_pose: np.ndarray

    @property
    def flat(self) -> np.ndarray:
        """Flat bin index ``c_pitch * ny + c_yaw`` of each grasp, ``(G,)``."""
        return self.spec.flat(self.labels)

    def counts(self, which: SuccessFilter = "success") -> np.ndarray:
        """Grasps per flat bin ``(n_bins,)`` among the successful / failed / all ones."""
        return np.bincount(self.flat[_mask(self.success, which)], minlength=self.spec.n_bins)


def _mask(success: np.ndarray, which: SuccessFilter) -> np.ndarray:
    """A new bool mask (callers combine it in place; never the caller's array itself)."""
    if which == "success":
        return np.array(success, dtype=bool)
    if which == "failed":
        return ~np.asarray(success, dtype=bool)
    if which == "all":
        return np.ones(len(success), dtype=bool)
    raise ValueError(f"success filter must be all, success or failed, got {which!r}")


def _object_with_data(store: Store, index: int) -> ObjectInfo:
    if not 0 <= int(index) < store.n_objects:
        raise SceneError(f"{store.path}: object {index} out of range [0, {store.n_objects})")
    info = object_infos_one(store, int(index))
    if info.state == "failed":
        raise SceneError(f"{store.path}: object {info.id} failed ({info.failure}); no data")
    if info.state == "pending":
        raise SceneError(f"{store.path}: object {info.id} has no data yet (no done-record)")
    return info


def view_scene(store: Store, index: int, view: int, spec: BinSpec) -> ViewScene:
    """View ``view`` of object ``index`` as a :class:`ViewScene`; :class:`SceneError` naming
    the store when the object failed, has no data yet or the indices are out of range."""
    info = _object_with_data(store, index)
    if not 0 <= int(view) < store.n_views:
        raise SceneError(f"{store.path}: view {view} out of range [0, {store.n_views})")
    try:
        v = store.view(info.index, int(view))
        success = np.asarray(store.grasps(info.index).success, dtype=bool)
        labels, source = view_labels(store, info.index, int(view), spec, v.grasps7)
    except StoreError as e:
        raise SceneError(str(e)) from None
    n = int(v.n_points)
    return ViewScene(
        info=info,
        view=int(view),
        n_views=store.n_views,
        spec=spec,
        points=np.asarray(v.points[:n], dtype=np.float32),
        poses=se3.pose_from_7(np.asarray(v.grasps7, dtype=np.float64)),
        success=success,
        labels=np.asarray(labels, dtype=np.int64),
        label_source=source,
        camera_pose=np.asarray(v.camera_pose, dtype=np.float64),
    )


@dataclass(frozen=True)
class ObjectViews:
    """Every view of one object in its object frame (metres): ``camera_poses (V, 4, 4)`` (each
    camera in the object frame, OpenCV axes) and ``points`` (V arrays ``(n_v, 3)``: each view's
    valid points moved into the object frame)."""

    camera_poses: np.ndarray
    points: list[np.ndarray]

    @property
    def centre(self) -> np.ndarray:
        """The middle of the bounding box of every view's points (the origin without any)."""
        p = [q for q in self.points if len(q)]
        if not p:
            return np.zeros(3)
        a = np.concatenate(p)
        return 0.5 * (a.min(axis=0) + a.max(axis=0))


def object_views(store: Store, index: int) -> ObjectViews:
    """:class:`ObjectViews` of object ``index`` (one read of its view arrays);
    :class:`SceneError` as :func:`view_scene` when it has no data."""
    _object_with_data(store, index)
    try:
        b = store.views(int(index))
    except StoreError as e:
        raise SceneError(str(e)) from None
    poses = np.asarray(b.camera_pose, dtype=np.float64)
    pts = [se3.transform_points(poses[v], np.asarray(b.points[v][: int(b.n_points[v])],
                                                      dtype=np.float64))
           for v in range(len(poses))]  # fmt: skip
    return ObjectViews(poses, pts)


# --- choosing and drawing grasps ----------------------------------------------------------------
def select_grasps(
    flat: np.ndarray,
    success: np.ndarray,
    *,
    bin: int | None = None,
    which: SuccessFilter = "success",
    max_count: int | None = None,
    seed: int = 0,
) -> np.ndarray:
    """Sorted indices of the grasps to draw: those in flat bin ``bin`` (all bins when None)
    with the asked success, at most ``max_count`` of them (a seeded random subset)."""
    m = _mask(success, which)
    if bin is not None:
        m &= np.asarray(flat) == int(bin)
    idx = np.flatnonzero(m)
    if max_count is not None and len(idx) > max_count:
        rng = np.random.default_rng(seed)
        idx = np.sort(rng.choice(idx, size=max(int(max_count), 0), replace=False))
    return idx


def gripper_wireframes(poses: np.ndarray) -> np.ndarray:
    """Line segments ``(k, 4, 2, 3)`` of the control-point gripper of each pose ``(k, 4, 4)``,
    in the poses' frame, metres (see :data:`WIRE_SEGMENTS`)."""
    cp = control_points(np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4))  # (k, 6, 3)
    pts = np.concatenate([cp, 0.5 * (cp[:, 2:3] + cp[:, 3:4])], axis=1)  # (k, 7, 3)
    return pts[:, np.array(WIRE_SEGMENTS)]


def grasp_colours(
    flat: np.ndarray, success: np.ndarray, spec: BinSpec, by: ColourBy = "bin"
) -> np.ndarray:
    """RGB ``(k, 3)`` in [0, 1] of grasps with flat bins ``flat (k,)`` and ``success (k,)``:
    the bin's colour, or green / red by success."""
    if by == "bin":
        return bin_colors(spec)[np.asarray(flat, dtype=np.int64)]
    if by == "success":
        return np.where(np.asarray(success, dtype=bool)[:, None], GOOD_RGB, BAD_RGB)
    raise ValueError(f"colour by must be bin or success, got {by!r}")


def mesh_in_camera(vertices: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
    """Object-frame mesh vertices ``(V, 3)`` in the camera frame of ``camera_pose`` (the camera
    in the object frame): ``inv(camera_pose) @ p``, metres."""
    return se3.transform_points(se3.inverse(np.asarray(camera_pose, dtype=np.float64)),
                                np.asarray(vertices, dtype=np.float64))  # fmt: skip


def depth_colours(points: np.ndarray) -> np.ndarray:
    """Grey RGB ``(N, 3)`` in [0, 1] by camera depth z: near dark, far light (never white)."""
    z = np.asarray(points, dtype=np.float64)[:, 2] if len(points) else np.zeros(0)
    if len(z) == 0:
        return np.zeros((0, 3))
    t = (z - z.min()) / max(float(np.ptp(z)), 1e-9)
    return np.repeat((0.15 + 0.55 * t)[:, None], 3, axis=1)


def bin_grid(spec: BinSpec, counts: np.ndarray) -> np.ndarray:
    """``counts (n_bins,)`` as the pitch x yaw grid ``(np, ny)`` (row = pitch bin)."""
    return np.asarray(counts).reshape(spec.np, spec.ny)


def bin_name(spec: BinSpec, flat: int) -> str:
    """``"pitch 1 [45-90°), yaw 3 [135-180°)"`` of a flat bin index."""
    iv = np.degrees(spec.intervals(int(flat)))
    cp, cy = divmod(int(flat), spec.ny)
    return f"pitch {cp} [{iv[0, 0]:.0f}-{iv[0, 1]:.0f}°), yaw {cy} [{iv[1, 0]:.0f}-{iv[1, 1]:.0f}°)"


def degree_range(lo: float, hi: float) -> str:
    """``"0-45°"`` of an interval in radians (whole degrees where whole, else one decimal)."""
    a, b = np.degrees([lo, hi])
    return f"{round(float(a), 1):g}-{round(float(b), 1):g}°"


def bin_headers(spec: BinSpec) -> tuple[list[str], list[str]]:
    """The grid's column (yaw bins) and row (pitch bins) headers in degrees, as ``acbins
    show``'s grid reads: ``(["0-45°", ...], ["0-45°", ...])``."""
    iv = np.stack([spec.intervals(f) for f in range(spec.n_bins)])  # (n_bins, 2, 2) radians
    yaw = [degree_range(*iv[y, 1]) for y in range(spec.ny)]
    pitch = [degree_range(*iv[p * spec.ny, 0]) for p in range(spec.np)]
    return yaw, pitch


def short_id(text: str, limit: int = 30) -> str:
    """``text`` cut to about ``limit`` characters with an ellipsis in the middle (its start and
    its end kept: long Acronym ids differ in their hash tail)."""
    text = str(text)
    if len(text) <= limit:
        return text
    tail = max(limit // 3, 4)
    return f"{text[: limit - tail - 1]}…{text[-tail:]}"


def legend_entries(by: ColourBy, spec: BinSpec) -> list[tuple[str, np.ndarray]]:
    """``(text, rgb in [0, 1])`` of each colour a grasp drawing coloured ``by`` uses: by bin, one
    entry per yaw bin (its hue at the lowest pitch bin; lower rows are paler and darker), by
    success green and red."""
    if by == "success":
        return [("succeeded", GOOD_RGB), ("failed", BAD_RGB)]
    yaw, _ = bin_headers(spec)
    cols = bin_colors(spec)
    return [(f"yaw {yaw[y]}", cols[y]) for y in range(spec.ny)]


def fit_camera(
    points: np.ndarray,
    *,
    yfov: float,
    aspect: float,
    toward: np.ndarray | None = None,
    hidden_right: float = 0.0,
    margin: float = 1.15,
    up: tuple[float, float, float] = (0.0, -1.0, 0.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A camera that sees all of ``points (N, 3)``: ``(eye, look_at, right)``, same frame and
    units as the points. It looks at their bounding box's centre from the direction of
    ``toward`` (a point, e.g. the store's camera; default the origin) at the distance where the
    box's bounding sphere fits the vertical field ``yfov`` (radians) and the visible width: the
    screen is ``aspect`` (width / height) wide, its right ``hidden_right`` fraction hidden
    behind a panel, so the look-at point is moved right by half the hidden part and the object
    sits in the middle of what is visible. ``up`` is the page's up (camera frame: -y)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        raise ValueError("no points to fit the camera to")
    lo, hi = p.min(axis=0), p.max(axis=0)
    c = 0.5 * (lo + hi)
    r = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
    to = np.zeros(3) if toward is None else np.asarray(toward, dtype=np.float64)
    d_dir = to - c
    n = float(np.linalg.norm(d_dir))
    d_dir = np.array([0.0, 0.0, -1.0]) if n < 1e-9 else d_dir / n
    t = math.tan(0.5 * yfov)
    vis = max(1.0 - float(hidden_right), 0.1)
    half = min(0.5 * yfov, math.atan(t * aspect * vis))
    dist = margin * r / math.sin(half)
    fwd = -d_dir
    right = np.cross(fwd, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(right) < 1e-9:
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    # half the hidden width, in tangent units at the centre's depth
    shift = dist * t * aspect * float(hidden_right)
    look = c + right * shift
    return look + d_dir * dist, look, right


# --- an `acbins sample` output ------------------------------------------------------------------
@dataclass(frozen=True)
class SampleSet:
    """An ``acbins sample`` .npz: camera-frame ``poses (M, 4, 4)``, ``asked (M,)`` flat bins,
    ``reached (M, 2)`` ``[c_pitch, c_yaw]``, ``in_bin (M,)``, ``scores (M,)`` (NaN without an
    evaluator), all of ``spec``."""

    path: Path
    spec: BinSpec
    poses: np.ndarray
    asked: np.ndarray
    reached: np.ndarray
    in_bin: np.ndarray
    scores: np.ndarray


SAMPLE_KEYS = ("spec", "poses", "asked", "bin", "in_bin", "scores")


def load_sample(path: str | Path) -> SampleSet:
    """Read an ``acbins sample`` output; :class:`SourceError` naming the file when it is not
    one (unreadable, keys missing, shapes that disagree)."""
    path = Path(path)
    d = read_npz(path, SAMPLE_KEYS, "an acbins sample output")
    try:
        spec = BinSpec.parse(str(d["spec"]))
    except ValueError as e:
        raise SourceError(path, f"bad spec {d['spec']!r}: {e}") from None
    poses = np.asarray(d["poses"], dtype=np.float64)
    m = len(poses)
    if poses.shape != (m, 4, 4) or any(len(d[k]) != m for k in SAMPLE_KEYS[2:]):
        raise SourceError(path, f"arrays disagree: poses {poses.shape}, asked {d['asked'].shape}")
    return SampleSet(
        path,
        spec,
        poses,
        np.asarray(d["asked"], dtype=np.int64),
        np.asarray(d["bin"], dtype=np.int64),
        np.asarray(d["in_bin"], dtype=bool),
        np.asarray(d["scores"], dtype=np.float64),
    )


# --- an `acbins evaluate` report ----------------------------------------------------------------
@dataclass(frozen=True)
class Trial:
    """One trial of an evaluation: a method on one view of one object, with its asked bins and
    its metrics (the report does not keep the samples themselves)."""

    method: str
    object_id: str
    index: int
    view: int
    asked: tuple[int, ...]
    metrics: dict[str, Any]
    row: int = -1  # its row in report.json["trials"] (the key of its saved samples)

    @property
    def spec_name(self) -> str | None:
        """The resolution its bins are asked in (``"y8p4"`` of ``gonet[y8p4#2]/pca``), or None
        (plain ``graspnet`` asks no bin)."""
        m = re.search(r"\[(y\d+p\d+)(?:#\d+)?\]", self.method)
        return None if m is None else m.group(1)

    def summary(self) -> str:
        m = self.metrics

        def pct(k: str) -> str:
            x = m.get(k)
            return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.0%}"

        return (
            f"{self.method}: kept {m.get('kept', '?')} of {m.get('samples', '?')} "
            f"({pct('ratio_kept')}), success {pct('success')}, coverage {pct('coverage')}"
        )


def load_trials(report: str | Path) -> list[Trial]:
    """The trials of an ``acbins evaluate`` output (its folder or its ``report.json``);
    :class:`SourceError` naming the file when it holds none."""
    path = Path(report)
    if path.is_dir():
        path = path / "report.json"
    try:
        doc = json.loads(path.read_text())
        rows = doc["trials"]
        trials = [
            Trial(
                str(r["method"]),
                str(r["object"]),
                int(r["index"]),
                int(r["view"]),
                tuple(int(b) for b in (r.get("asked") or [])),
                {k: v for k, v in r.items() if k not in ("method", "object", "index", "view")},
                row,
            )
            for row, r in enumerate(rows)
        ]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SourceError(path, f"not an acbins evaluate report: {e!r}") from None
    if not trials:
        raise SourceError(path, "the report holds no trials")
    return trials


# --- an evaluation trial's saved samples --------------------------------------------------------
SAMPLE_CLASSES = ("kept, succeeded", "kept, failed", "rejected")  # index = class of a sample
SAMPLE_CLASS_RGB = np.stack([OVERLAY_OK_RGB, OVERLAY_FAILED_RGB, REJECTED_RGB])
SAMPLE_CLASS_NAMES = ("black", "grey", "light grey")  # the colour of each class, for text


@dataclass(frozen=True)
class TrialDrawing:
    """What one evaluation trial's samples draw, in its view's camera frame (metres):
    ``poses (k, 4, 4)``, their ``classes (k,)`` (indices into :data:`SAMPLE_CLASSES`) and RGB
    ``colours (k, 3)`` in [0, 1]; ``counts (3,)`` counts every sample of the trial per class,
    drawn or not."""

    poses: np.ndarray
    classes: np.ndarray
    colours: np.ndarray
    counts: np.ndarray

    def summary(self) -> str:
        """``"12 kept, succeeded (black), 3 kept, failed (grey), 45 rejected (light grey)"``."""
        names = SAMPLE_CLASS_NAMES
        return ", ".join(f"{int(n)} {c} ({k})" for n, c, k in
                         zip(self.counts, SAMPLE_CLASSES, names, strict=True))  # fmt: skip


def sample_classes(kept: np.ndarray, success: np.ndarray) -> np.ndarray:
    """Class ``(M,)`` of each sample: 0 kept and succeeded (``success == 1`` by the judge),
    1 kept and failed, 2 rejected (not kept: outside its asked bin, never judged)."""
    kept = np.asarray(kept, dtype=bool)
    ok = np.asarray(success).astype(np.int64) == 1
    return np.where(kept, np.where(ok, 0, 1), 2).astype(np.int64)


def trial_drawing(
    poses: np.ndarray,
    kept: np.ndarray,
    success: np.ndarray,
    *,
    rejected: bool = True,
    max_count: int | None = None,
    seed: int = 0,
) -> TrialDrawing:
    """The samples of one saved trial (camera-frame ``poses (M, 4, 4)``, ``kept (M,)``,
    ``success (M,)`` 1/0/-1 or bool) to draw: the rejected ones only if ``rejected``, at most
    ``max_count`` (a seeded random subset, sorted), coloured by class."""
    cls = sample_classes(kept, success)
    idx = np.flatnonzero(cls != 2) if not rejected else np.arange(len(cls))
    if max_count is not None and len(idx) > max_count:
        rng = np.random.default_rng(seed)
        idx = np.sort(rng.choice(idx, size=max(int(max_count), 0), replace=False))
    return TrialDrawing(
        poses=np.asarray(poses, dtype=np.float64)[idx],
        classes=cls[idx],
        colours=SAMPLE_CLASS_RGB[cls[idx]],
        counts=np.bincount(cls, minlength=3),
    )


# --- an `acbins pick` report's scenes -----------------------------------------------------------
@dataclass(frozen=True)
class PickView:
    """One orientation of an ``acbins pick`` trial, in its camera's frame (OpenCV, metres): the
    segmented ``cloud (N, 3)`` the methods saw, the support boxes as one mesh
    (``box_vertices``, ``box_faces``) and the object frame's pose ``object_pose (4, 4)``."""

    cloud: np.ndarray
    box_vertices: np.ndarray
    box_faces: np.ndarray
    object_pose: np.ndarray
    kind: str


class PickScenes:
    """The ``scenes/`` folder of an ``acbins pick`` report (one ``object_NNNNN.npz`` per object:
    ``scenes``, a JSON list of each orientation's scene in the world frame, and ``cloud{k}``,
    its camera-frame cloud), read one file at a time."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self._cache: tuple[int, list[dict], dict[int, np.ndarray]] | None = None

    def get(self, index: int, orientation: int) -> PickView | None:
        path = self.folder / f"object_{int(index):05d}.npz"
        if self._cache is None or self._cache[0] != index:
            if not path.is_file():
                return None
            try:
                with np.load(path, allow_pickle=False) as z:
                    scenes = json.loads(str(z["scenes"]))
                    clouds = {k: np.asarray(z[f"cloud{k}"]) for k in range(len(scenes))}
            except (OSError, ValueError, KeyError) as e:
                raise SourceError(path, f"not an acbins pick scenes file: {e!r}") from None
            self._cache = (int(index), scenes, clouds)
        _, scenes, clouds = self._cache
        if not 0 <= orientation < len(scenes):
            return None
        sc = scenes[orientation]
        inv = np.linalg.inv(np.asarray(sc["camera_pose"], dtype=np.float64))
        verts, faces = [], []
        for b in sc["boxes"]:
            T = np.eye(4)
            T[:3, 3] = b["centre"]
            m = trimesh.creation.box(b["extents"], T)
            faces.append(np.asarray(m.faces) + sum(len(v) for v in verts))
            verts.append(np.asarray(m.vertices) @ inv[:3, :3].T + inv[:3, 3])
        return PickView(
            clouds[orientation].astype(np.float32),
            np.concatenate(verts).astype(np.float32) if verts else np.zeros((0, 3), np.float32),
            np.concatenate(faces) if faces else np.zeros((0, 3), np.int64),
            inv @ np.asarray(sc["object_pose"], dtype=np.float64), str(sc["kind"]),
        )


def open_pick_scenes(report: str | Path) -> PickScenes | None:
    """The scenes of an ``acbins pick`` output (its folder or ``report.json``), None for a
    report without them (an ``acbins evaluate`` one)."""
    folder = Path(report)
    if folder.suffix == ".json":
        folder = folder.parent
    return PickScenes(folder / "scenes") if (folder / "scenes").is_dir() else None
