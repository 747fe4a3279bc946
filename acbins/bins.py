"""GoNet's pitch/yaw bins of a grasp's approach direction (DESIGN.md, "Conventions").

All angles are radians, all vectors are in the camera frame (OpenCV: x right, y down, z forward);
every method is vectorised over any leading shape.

* Pitch ``beta = arccos(clip(a_z / |a|, -1, 1))`` in [0, pi]; yaw
  ``gamma = atan2(a_y, a_x) mod 2 pi`` in [0, 2 pi) (the GoNet paper's equation; CAPGrasp's
  ``atan2 + pi`` is a half-turn shift and is *not* what this module computes).
* ``c_pitch = min(floor(np * beta / pi), np - 1)``, ``c_yaw = min(floor(ny * gamma / (2 pi)),
  ny - 1)``, flat index ``c_pitch * ny + c_yaw``; labels are stored as ``[c_pitch, c_yaw]`` uint8.
* Bin ``(c_pitch, c_yaw)`` covers pitch ``[c_pitch pi / np, (c_pitch + 1) pi / np)`` (the last
  pitch bin also holds ``pi``) and yaw ``[c_yaw 2 pi / ny, (c_yaw + 1) 2 pi / ny)``.

Edge cases, decided once here:

* Poles: ``a = +z`` has pitch 0 and ``c_pitch = 0``; ``a = -z`` has pitch pi and
  ``c_pitch = np - 1``. Yaw is undefined there; ``a_x = a_y = 0`` gives yaw 0 (yaw bin 0).
* Signed zeros are read as +0: ``a_y = -0.0`` with ``a_x > 0`` gives yaw 0, not 2 pi, and
  ``a_y = -0.0`` with ``a_x < 0`` gives yaw pi (``atan2`` alone would say -pi).
* The 0 / 2 pi seam: a tiny negative ``a_y`` with ``a_x > 0`` is just below 2 pi and belongs to
  the last yaw bin ``ny - 1``. Where ``mod`` rounds it up to exactly 2 pi (e.g. ``a_y = -1e-20``),
  :meth:`BinSpec.angles` returns the largest double below 2 pi instead, so yaw never equals 2 pi
  and the label is ``ny - 1``; no label is ever ``ny``.
* A zero-length or non-finite approach vector raises ``ValueError``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

# The dataclass field ``np`` (pitch bins) would read like numpy's usual alias: numpy keeps its
# full name in this module.
import numpy

from acbins.conventions import (
    BIN_INDEX,
    DEFAULT_RESOLUTION,
    GROUND_TRUTH_RESOLUTION,
    PAPER_RESOLUTIONS,
    PITCH_DEFINITION,
    YAW_CONVENTION,
    YAW_DEFINITION,
)
from acbins.se3 import approach

TWO_PI = 2.0 * math.pi
# Largest double below 2 pi: where float rounding of ``mod`` lands on 2 pi itself.
_BELOW_TWO_PI = float(numpy.nextafter(TWO_PI, 0.0))
MAX_BINS_PER_AXIS = 255  # labels are uint8
# the one spelling of a resolution: y{ny}p{np}, no sign, no leading zeros (labels/y8p4)
SPEC_NAME = re.compile(r"^y([1-9]\d*)p([1-9]\d*)$")

C_PITCH_FORMULA = "min(floor(np * beta / pi), np - 1)"
C_YAW_FORMULA = "min(floor(ny * gamma / (2pi)), ny - 1)"


def _as_vectors(a: Any, what: str = "approach vector") -> numpy.ndarray:
    a = numpy.asarray(a, dtype=numpy.float64)
    if a.ndim == 0 or a.shape[-1] != 3:
        raise ValueError(f"{what}s must have shape (..., 3), got {a.shape}")
    if not numpy.isfinite(a).all():
        raise ValueError(f"{what}s must be finite")
    return a


def _unit(a: numpy.ndarray, what: str = "approach vector") -> numpy.ndarray:
    """Unit vectors of finite ``a (..., 3)``; scaled by the largest component first so that
    tiny (e.g. 1e-200) vectors do not underflow to zero length."""
    m = numpy.abs(a).max(axis=-1, keepdims=True)
    if (m == 0).any():
        raise ValueError(f"a {what} has zero length: its direction, and so its bin, is undefined")
    b = a / m
    return b / numpy.linalg.norm(b, axis=-1, keepdims=True)


def second_principal_axis(points: Any) -> numpy.ndarray:
    """Unit second principal axis ``(3,)`` of a point cloud ``(N, 3)`` (any frame, metres).

    The eigenvector of the covariance's second-largest eigenvalue. Its sign is fixed: the
    component of largest magnitude is positive (the first such component on a tie).
    """
    p = numpy.asarray(points, dtype=numpy.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if p.shape[0] < 3:
        raise ValueError(f"need at least 3 points for principal axes, got {p.shape[0]}")
    if not numpy.isfinite(p).all():
        raise ValueError("points must be finite")
    q = p - p.mean(axis=0)
    cov = q.T @ q / p.shape[0]
    _, vecs = numpy.linalg.eigh(cov)  # eigenvalues ascending: column 1 is the middle one
    v2 = vecs[:, 1]
    k = int(numpy.argmax(numpy.abs(v2)))
    return v2 if v2[k] > 0 else -v2


@dataclass(frozen=True)
class BinSpec:
    """A bin resolution: ``ny`` yaw bins over [0, 2 pi) and ``np`` pitch bins over [0, pi].

    ``BinSpec(8, 4)`` is the paper's real-world 8/4 resolution, stored as ``labels/y8p4``.
    """

    ny: int
    np: int

    def __post_init__(self) -> None:
        for field, axis in (("ny", "yaw"), ("np", "pitch")):
            v = getattr(self, field)
            if isinstance(v, bool) or not isinstance(v, int | numpy.integer):
                raise ValueError(f"{axis} bins (--{field}) must be an integer, got {v!r}")
            if not 1 <= int(v) <= MAX_BINS_PER_AXIS:
                raise ValueError(
                    f"{axis} bins (--{field}) must be in [1, {MAX_BINS_PER_AXIS}] "
                    f"(labels are uint8), got {v}"
                )
            object.__setattr__(self, field, int(v))

    # --- names --------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        """The store's label array name, ``y{ny}p{np}``."""
        return f"y{self.ny}p{self.np}"

    @classmethod
    def parse(cls, name: str) -> BinSpec:
        """``BinSpec.parse("y8p4") == BinSpec(8, 4)``: the inverse of :attr:`name`, exactly
        (``y08p4`` or `` y8p4`` are refused: one resolution has one name)."""
        m = SPEC_NAME.match(name) if isinstance(name, str) else None
        if m is None:
            raise ValueError(
                f"bin resolution must look like 'y8p4' (yaw bins, pitch bins), got {name!r}"
            )
        return cls(int(m.group(1)), int(m.group(2)))

    @property
    def n_bins(self) -> int:
        """Number of bins, ``ny * np``."""
        return self.ny * self.np

    def __str__(self) -> str:
        return self.name

    # --- labelling ------------------------------------------------------------------------------
    @staticmethod
    def angles(a: Any) -> tuple[numpy.ndarray, numpy.ndarray]:
        """Pitch in [0, pi] and yaw in [0, 2 pi) (radians, each ``(...)``) of approach vectors
        ``a (..., 3)`` in the camera frame; ``a`` need not be unit. See the module docstring for
        the poles, signed zeros and the seam; zero-length or non-finite ``a`` raises ValueError.
        """
        a = _as_vectors(a)
        u = _unit(a)
        pitch = numpy.arccos(numpy.clip(u[..., 2], -1.0, 1.0))
        # ``+ 0.0`` turns -0.0 into +0.0, so that atan2 never sees a signed zero.
        yaw = numpy.mod(numpy.arctan2(a[..., 1] + 0.0, a[..., 0] + 0.0), TWO_PI)
        yaw = numpy.where(yaw >= TWO_PI, _BELOW_TWO_PI, yaw)
        return pitch[()], yaw[()]  # [()]: a numpy scalar for one vector, else the array

    def label_angles(self, pitch: Any, yaw: Any) -> numpy.ndarray:
        """``[c_pitch, c_yaw]`` uint8 ``(..., 2)`` of pitch in [0, pi] and yaw in [0, 2 pi)."""
        pitch = numpy.asarray(pitch, dtype=numpy.float64)
        yaw = numpy.asarray(yaw, dtype=numpy.float64)
        if not (numpy.isfinite(pitch).all() and numpy.isfinite(yaw).all()):
            raise ValueError("angles must be finite")
        if (pitch < 0).any() or (pitch > math.pi).any():
            raise ValueError("pitch must be in [0, pi]")
        if (yaw < 0).any() or (yaw >= TWO_PI).any():
            raise ValueError("yaw must be in [0, 2pi)")
        c_pitch = numpy.minimum(numpy.floor(self.np * pitch / math.pi), self.np - 1)
        c_yaw = numpy.minimum(numpy.floor(self.ny * yaw / TWO_PI), self.ny - 1)
        return numpy.stack(numpy.broadcast_arrays(c_pitch, c_yaw), axis=-1).astype(numpy.uint8)

    def label(self, a: Any) -> numpy.ndarray:
        """``[c_pitch, c_yaw]`` uint8 ``(..., 2)`` of approach vectors ``a (..., 3)`` (camera
        frame, need not be unit)."""
        return self.label_angles(*self.angles(a))

    def label_poses(self, T: Any) -> numpy.ndarray:
        """``[c_pitch, c_yaw]`` uint8 ``(..., 2)`` of camera-frame grasp poses ``(..., 4, 4)``
        (approach = third rotation column)."""
        T = numpy.asarray(T)
        if T.ndim < 2 or T.shape[-2:] != (4, 4):
            raise ValueError(f"poses must have shape (..., 4, 4), got {T.shape}")
        return self.label(approach(T))

    def flat_of(self, a: Any) -> numpy.ndarray:
        """Flat bin index (int64, ``(...)``) of approach vectors ``a (..., 3)``."""
        return self.flat(self.label(a))

    def in_bin(self, a: Any, flat: Any) -> numpy.ndarray:
        """Boolean ``(...)``: approach vectors ``a (..., 3)`` fall in flat bin(s) ``flat``."""
        return self.flat_of(a) == self._check_flat(flat)

    # --- indices --------------------------------------------------------------------------------
    def flat(self, labels: Any) -> numpy.ndarray:
        """Flat index ``c_pitch * ny + c_yaw`` (int64, ``(...)``) of labels ``(..., 2)``."""
        lab = numpy.asarray(labels)
        if lab.ndim == 0 or lab.shape[-1] != 2:
            raise ValueError(f"labels must have shape (..., 2), got {lab.shape}")
        if not numpy.issubdtype(lab.dtype, numpy.integer):
            raise ValueError(f"labels must be integers, got dtype {lab.dtype}")
        lab = lab.astype(numpy.int64)
        c_pitch, c_yaw = lab[..., 0], lab[..., 1]
        if ((c_pitch < 0) | (c_pitch >= self.np) | (c_yaw < 0) | (c_yaw >= self.ny)).any():
            raise ValueError(
                f"labels out of range for {self.name}: c_pitch < {self.np}, c_yaw < {self.ny}"
            )
        return c_pitch * self.ny + c_yaw

    def _check_flat(self, flat: Any) -> numpy.ndarray:
        f = numpy.asarray(flat)
        if not numpy.issubdtype(f.dtype, numpy.integer):
            raise ValueError(f"flat bin indices must be integers, got dtype {f.dtype}")
        f = f.astype(numpy.int64)
        if ((f < 0) | (f >= self.n_bins)).any():
            raise ValueError(f"flat bin index out of range for {self.name}: [0, {self.n_bins})")
        return f

    def unflat(self, flat: Any) -> numpy.ndarray:
        """Labels ``[c_pitch, c_yaw]`` uint8 ``(..., 2)`` of flat indices ``(...)``."""
        f = self._check_flat(flat)
        return numpy.stack([f // self.ny, f % self.ny], axis=-1).astype(numpy.uint8)

    # --- geometry of a bin ---------------------------------------------------------------------
    def pitch_interval(self, c_pitch: Any) -> numpy.ndarray:
        """``[low, high]`` pitch bounds (radians, ``(..., 2)``) of pitch bin(s) ``c_pitch``.
        Half-open ``[low, high)``, except the last bin, which also holds ``high = pi``."""
        c = numpy.asarray(c_pitch)
        if not numpy.issubdtype(c.dtype, numpy.integer) or ((c < 0) | (c >= self.np)).any():
            raise ValueError(f"pitch bin must be an integer in [0, {self.np})")
        c = c.astype(numpy.float64)
        return numpy.stack([c * math.pi / self.np, (c + 1) * math.pi / self.np], axis=-1)

    def yaw_interval(self, c_yaw: Any) -> numpy.ndarray:
        """``[low, high)`` yaw bounds (radians, ``(..., 2)``) of yaw bin(s) ``c_yaw``."""
        c = numpy.asarray(c_yaw)
        if not numpy.issubdtype(c.dtype, numpy.integer) or ((c < 0) | (c >= self.ny)).any():
            raise ValueError(f"yaw bin must be an integer in [0, {self.ny})")
        c = c.astype(numpy.float64)
        return numpy.stack([c * TWO_PI / self.ny, (c + 1) * TWO_PI / self.ny], axis=-1)

    def intervals(self, flat: Any) -> numpy.ndarray:
        """Bounds ``(..., 2, 2)`` of flat bin(s): ``[..., 0, :]`` is the pitch interval,
        ``[..., 1, :]`` the yaw interval (radians, same order as the labels)."""
        lab = self.unflat(flat).astype(numpy.int64)
        return numpy.stack(
            [self.pitch_interval(lab[..., 0]), self.yaw_interval(lab[..., 1])], axis=-2
        )

    def centre_angles(self, flat: Any) -> tuple[numpy.ndarray, numpy.ndarray]:
        """(pitch, yaw) of the centre of flat bin(s), radians, each ``(...)``."""
        iv = self.intervals(flat)
        centre = iv.mean(axis=-1)
        return centre[..., 0], centre[..., 1]

    def centre_direction(self, flat: Any) -> numpy.ndarray:
        """Unit approach vector ``(..., 3)`` (camera frame) at the centre of flat bin(s)."""
        pitch, yaw = self.centre_angles(flat)
        s = numpy.sin(pitch)
        return numpy.stack([s * numpy.cos(yaw), s * numpy.sin(yaw), numpy.cos(pitch)], axis=-1)

    # --- relations between resolutions ---------------------------------------------------------
    def overlap_matrix(self, finer: BinSpec) -> numpy.ndarray:
        """Boolean ``(n_bins, finer.n_bins)``: which bins of ``finer`` overlap each bin of this
        spec with positive area in (pitch, yaw). Exact (integer arithmetic); ``finer`` may be
        any resolution."""
        if not isinstance(finer, BinSpec):
            raise TypeError(f"finer must be a BinSpec, got {type(finer).__name__}")

        def axis(n: int, m: int) -> numpy.ndarray:
            # Intervals [i/n, (i+1)/n) and [j/m, (j+1)/m) overlap with positive length iff
            # i*m < (j+1)*n and j*n < (i+1)*m: cross-multiplied, so no float rounding.
            i = numpy.arange(n)[:, None]
            j = numpy.arange(m)[None, :]
            return (i * m < (j + 1) * n) & (j * n < (i + 1) * m)

        p = axis(self.np, finer.np)  # (np, finer.np)
        y = axis(self.ny, finer.ny)  # (ny, finer.ny)
        # flat = c_pitch * ny + c_yaw on both sides, so the product's axes flatten in that order
        return (p[:, None, :, None] & y[None, :, None, :]).reshape(self.n_bins, finer.n_bins)

    def overlapping(self, flat: int, finer: BinSpec) -> numpy.ndarray:
        """Sorted flat indices (int64) of the bins of ``finer`` that overlap flat bin ``flat`` of
        this spec with positive area (e.g. GoNet's 16 x 8 ground-truth bins for coverage)."""
        f = self._check_flat(flat)
        if f.ndim != 0:
            raise ValueError("overlapping takes one flat bin; use overlap_matrix for many")
        return numpy.flatnonzero(self.overlap_matrix(finer)[int(f)]).astype(numpy.int64)

    # --- bin selection (GoNet's strategies) ----------------------------------------------------
    def topdown_bin(self, gravity: Any) -> numpy.ndarray:
        """Flat bin (int64, ``(...)``) of the gravity direction ``(..., 3)`` in the camera frame:
        a top-down grasp approaches along gravity."""
        return self.flat_of(_as_vectors(gravity, "gravity vector"))

    def pca_bins(self, points: Any) -> tuple[numpy.ndarray, numpy.ndarray]:
        """GoNet's PCA bin selection for a camera-frame cloud ``(N, 3)``.

        Returns ``(bins, v2)``: ``bins`` int64 ``(2,)`` holds the flat bins of ``+v2`` then
        ``-v2``, ``v2`` the unit second principal axis ``(3,)`` with its largest-magnitude
        component positive (see :func:`second_principal_axis`). The two bins coincide only at
        coarse resolutions: ``ny == 1`` (with ``np == 1`` or both pitches in one bin), or
        ``np == 1`` with ``v2`` along the optical axis (both yaws 0 at the poles).
        """
        v2 = second_principal_axis(points)
        return self.flat_of(numpy.stack([v2, -v2])), v2

    # --- record ---------------------------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable description stored next to the labels."""
        return {
            "name": self.name,
            "ny": self.ny,
            "np": self.np,
            "n_bins": self.n_bins,
            "pitch": PITCH_DEFINITION,
            "yaw": YAW_DEFINITION,
            "yaw_convention": YAW_CONVENTION,
            "c_pitch": C_PITCH_FORMULA,
            "c_yaw": C_YAW_FORMULA,
            "bin_index": BIN_INDEX,
            "label": "[c_pitch, c_yaw] uint8",
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BinSpec:
        """Inverse of :meth:`as_dict`; refuses a record made under another yaw convention or
        bin index formula (e.g. CAPGrasp's ``atan2 + pi``)."""
        for key, ours in (("yaw_convention", YAW_CONVENTION), ("bin_index", BIN_INDEX)):
            if key in d and d[key] != ours:
                raise ValueError(f"bins recorded with {key}={d[key]!r}; this code uses {ours!r}")
        return cls(int(d["ny"]), int(d["np"]))


PAPER_SPECS: tuple[BinSpec, ...] = tuple(BinSpec(ny, np_) for ny, np_ in PAPER_RESOLUTIONS)
GROUND_TRUTH: BinSpec = BinSpec(*GROUND_TRUTH_RESOLUTION)
DEFAULT_BINS: BinSpec = BinSpec(*DEFAULT_RESOLUTION)  # the default of every --ny/--np
