"""The label kernel: ``[c_pitch, c_yaw]`` of camera-frame grasps stored as 7-vectors, fast.

:func:`compute_labels` is exactly :meth:`acbins.bins.BinSpec.label_poses` of
``pose_from_7(grasps7)``, bit for bit: float32 arithmetic where its error budget provably gives
the same bin, the float64 operations of :func:`acbins.se3.matrix_from_quat` and
:meth:`acbins.bins.BinSpec.angles` in their order elsewhere (the ~0.1-0.5% of grasps near a bin
edge). Pure numpy over arrays; used by ``acbins label`` and by :mod:`acbins.data`.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from acbins.bins import BinSpec

_TWO_PI = 2.0 * math.pi
_BELOW_TWO_PI = float(np.nextafter(_TWO_PI, 0.0))
# Grasps per block: numpy's per-call overhead (~40 ufunc calls a block) is amortised above ~16k,
# and the work rows of 32k stay in cache (measured: benchmarks/bench_label.py).
BLOCK = 32768

# Error budget of the float32 path (see _fast_block), with stored float32 quaternions taken as
# exact. The float32 approach a' = |q|^2 a (two products and a sum per component) deviates from
# the true direction by at most ~1e-6 rad; numpy's float32 arctan2 (SIMD or libm) is within a
# few ulp (< 1e-6 rad); float64 BinSpec is within ~1e-8 rad of the truth (arccos near the poles).
# Measured over 2M random quaternions of norms 1e-3..1e3 (benchmarks/bench_label.py checks it
# again): pitch error <= 3.9e-7 rad, yaw error <= 5.4e-7 rad * |q|^2 / rho: the budget below is
# ~30x that. F_ERR covers float32 rounding of f = angle * bins / range (f <= 255: < 3e-5).
_C_DIR = 5e-6  # rad, direction error of a' relative to |q|^2 (yaw error: this * |q|^2 / rho)
_C_FN = 1e-5  # rad, arctan2 and angle rounding
_F_ERR = 1e-4  # bins
_S_RANGE = (1e-30, 1e30)  # |q|^2 outside: float32 squares could under/overflow: float64 path


class _Scratch(threading.local):
    """Per-thread work rows, reused across blocks and calls: a fresh temporary per operation
    (the obvious numpy code) made labelling 4x slower, in allocation and memory traffic."""

    def __init__(self) -> None:
        self.rows = np.empty((9, BLOCK))
        self.mask = np.empty(BLOCK, dtype=bool)
        self.rows32 = np.empty((7, BLOCK), dtype=np.float32)
        self.masks = np.empty((3, BLOCK), dtype=bool)  # two for _fast_block, one for its result


_scratch = _Scratch()


def _exact_block(g: np.ndarray, spec: BinSpec, out: np.ndarray) -> None:
    """Labels of the poses ``g (n, 7)`` (n <= BLOCK) into ``out (n, 2)`` uint8: the operations
    of ``BinSpec.label_poses(pose_from_7(g))`` in their order, in float64, in place (so equal
    to it bit for bit). Raises ``ValueError`` for a zero or non-finite quaternion."""
    n = len(g)
    w, x, y, z, ax, ay, az, t, u = (r[:n] for r in _scratch.rows)
    mask = _scratch.mask[:n]
    np.copyto(w, g[:, 3])
    np.copyto(x, g[:, 4])
    np.copyto(y, g[:, 5])
    np.copyto(z, g[:, 6])
    # matrix_from_quat: q / linalg.norm(q) (its sum is sequential for 4 terms)
    np.multiply(w, w, out=u)
    np.multiply(x, x, out=t)
    u += t
    np.multiply(y, y, out=t)
    u += t
    np.multiply(z, z, out=t)
    u += t
    np.sqrt(u, out=u)
    lo, hi = u.min(), u.max()  # NaN propagates into both
    if not (lo > 0 and hi < math.inf):
        raise ValueError("camera-frame grasps hold zero or non-finite quaternions")
    w /= u
    x /= u
    y /= u
    z /= u
    # the third column of R: 2(xz + wy), 2(yz - wx), 1 - 2(x^2 + y^2)
    np.multiply(x, z, out=ax)
    np.multiply(w, y, out=t)
    ax += t
    ax *= 2
    np.multiply(y, z, out=ay)
    np.multiply(w, x, out=t)
    ay -= t
    ay *= 2
    np.multiply(x, x, out=az)
    np.multiply(y, y, out=t)
    az += t
    az *= 2
    np.subtract(1, az, out=az)
    # BinSpec._unit: b = a / max|a_i|, u_z = b_z / |b| (w, x, y, z are free now)
    np.abs(ax, out=u)
    np.abs(ay, out=t)
    np.maximum(u, t, out=u)
    np.abs(az, out=t)
    np.maximum(u, t, out=u)
    np.divide(ax, u, out=w)
    np.divide(ay, u, out=x)
    np.divide(az, u, out=y)
    np.multiply(w, w, out=z)
    np.multiply(x, x, out=t)
    z += t
    np.multiply(y, y, out=t)
    z += t
    np.sqrt(z, out=z)
    np.divide(y, z, out=z)
    np.clip(z, -1.0, 1.0, out=z)
    np.arccos(z, out=z)  # pitch
    # min(floor(np * pitch / pi), np - 1): the values are >= 0, where the uint8 cast truncates
    # exactly as floor does, and min commutes with floor at the integer np - 1
    z *= spec.np
    z /= math.pi
    np.minimum(z, spec.np - 1, out=z)
    out[:, 0] = z
    ax += 0.0  # signed zeros read as +0, as in BinSpec.angles
    ay += 0.0
    np.arctan2(ay, ax, out=t)
    # mod(t, 2pi) for t in (-pi, pi] is t + 2pi where t < 0: added as t + 2pi * (t < 0), the
    # same sum there and + 0.0 elsewhere (a masked add is 40x slower on mixed masks)
    np.less(t, 0.0, out=mask)
    np.multiply(mask, _TWO_PI, out=u)
    t += u
    np.minimum(t, _BELOW_TWO_PI, out=t)  # == where(yaw >= 2pi, below 2pi, yaw)
    t *= spec.ny
    t /= _TWO_PI
    np.minimum(t, spec.ny - 1, out=t)
    out[:, 1] = t


def _fast_block(g: np.ndarray, spec: BinSpec, out: np.ndarray, unsure: np.ndarray) -> None:
    """float32 labels of the poses ``g (n, 7)`` into ``out (n, 2)``, and in ``unsure (n,)`` the
    rows whose label the float32 error budget cannot vouch for: within it of a bin edge (the
    seam and the poles included), a yaw too ill-conditioned near a pole, or a quaternion whose
    squared norm is out of float32's comfortable range (zero and non-finite ones included).
    Everywhere else the label is the float64 one: the float32 angle is within the budget of the
    float64 angle, and no edge lies within the budget."""
    # |q|^2 out of float32's range over/underflows (and casts NaN); those rows are unsure and
    # relabelled in float64, which warns, or raises, for what is really wrong
    with np.errstate(all="ignore"):
        _fast_block_body(g, spec, out, unsure)


def _fast_block_body(g: np.ndarray, spec: BinSpec, out: np.ndarray, unsure: np.ndarray) -> None:
    n = len(g)
    w, x, y, z, ax, ay, t = (r[:n] for r in _scratch.rows32[:7])
    m = _scratch.masks[0, :n]
    np.copyto(w, g[:, 3])
    np.copyto(x, g[:, 4])
    np.copyto(y, g[:, 5])
    np.copyto(z, g[:, 6])
    # a' = |q|^2 a: [2(xz + wy), 2(yz - wx), (w^2 + z^2) - (x^2 + y^2)]; no normalisation, as
    # the angles do not depend on the length
    np.multiply(x, z, out=ax)
    np.multiply(w, y, out=t)
    ax += t
    ax *= 2
    np.multiply(y, z, out=ay)
    np.multiply(w, x, out=t)
    ay -= t
    ay *= 2
    w *= w
    x *= x
    y *= y
    z *= z
    w += z
    x += y
    np.subtract(w, x, out=z)  # a'_z
    w += x  # |q|^2
    np.multiply(ax, ax, out=t)
    np.multiply(ay, ay, out=y)
    t += y
    np.sqrt(t, out=t)  # rho = |a'_xy|
    # pitch as atan2(rho, a'_z): well conditioned at the poles too, unlike arccos
    np.arctan2(t, z, out=y)
    y *= np.float32(spec.np / math.pi)
    np.minimum(y, np.float32(spec.np - 1), out=x)
    out[:, 0] = x  # >= 0: the uint8 cast truncates as floor does
    np.rint(y, out=x)
    x -= y
    np.abs(x, out=x)
    np.less(x, np.float32(spec.np / math.pi * (_C_DIR + _C_FN) + _F_ERR), out=unsure)
    np.arctan2(ay, ax, out=ax)
    np.less(ax, 0, out=m)
    np.multiply(m, np.float32(_TWO_PI), out=y)  # branch-free: a masked add is 40x slower
    ax += y
    ax *= np.float32(spec.ny / _TWO_PI)
    np.minimum(ax, np.float32(spec.ny - 1), out=x)
    out[:, 1] = x
    # yaw: unsure where (distance to an edge - rounding) * rho < (ny / 2pi) C_DIR |q|^2
    k = spec.ny / _TWO_PI
    np.rint(ax, out=x)
    x -= ax
    np.abs(x, out=x)
    x -= np.float32(_F_ERR + k * _C_FN)
    x *= t
    np.multiply(w, np.float32(k * _C_DIR), out=y)
    np.less(x, y, out=m)
    unsure |= m
    np.greater(w, np.float32(_S_RANGE[0]), out=m)
    m2 = _scratch.masks[1, :n]
    np.less(w, np.float32(_S_RANGE[1]), out=m2)
    m &= m2  # False for NaN too
    np.logical_not(m, out=m)
    unsure |= m


def compute_labels(grasps7: np.ndarray, spec: BinSpec) -> np.ndarray:
    """``[c_pitch, c_yaw]`` uint8 ``(..., 2)`` of camera-frame grasps ``(..., 7)`` (translation,
    quaternion w, x, y, z): exactly ``spec.label_poses(pose_from_7(grasps7))``.

    float32 arithmetic labels every grasp whose approach lies clearly inside a bin; the few
    (~0.1-0.5%) within float32's error budget of an edge are relabelled with the float64
    operations of :func:`acbins.se3.matrix_from_quat` and :meth:`acbins.bins.BinSpec.angles`
    in their order, bit for bit. Raises ``ValueError`` for a zero or non-finite quaternion."""
    g = np.asarray(grasps7)
    if g.ndim < 1 or g.shape[-1] != 7:
        raise ValueError(f"grasps must have shape (..., 7), got {g.shape}")
    flat = g.reshape(-1, 7)
    out = np.empty((len(flat), 2), dtype=np.uint8)
    for s in range(0, len(flat), BLOCK):
        blk, o = flat[s : s + BLOCK], out[s : s + BLOCK]
        u = _scratch.masks[2, : len(blk)]
        _fast_block(blk, spec, o, u)
        redo = np.flatnonzero(u)
        if redo.size:
            fixed = np.empty((redo.size, 2), dtype=np.uint8)
            _exact_block(blk[redo], spec, fixed)
            o[redo] = fixed
    return out.reshape((*g.shape[:-1], 2))


def compute_labels_exact(grasps7: np.ndarray, spec: BinSpec) -> np.ndarray:
    """:func:`compute_labels` with float64 for every grasp (what the float32 path must equal)."""
    g = np.asarray(grasps7)
    if g.ndim < 1 or g.shape[-1] != 7:
        raise ValueError(f"grasps must have shape (..., 7), got {g.shape}")
    flat = g.reshape(-1, 7)
    out = np.empty((len(flat), 2), dtype=np.uint8)
    for s in range(0, len(flat), BLOCK):
        _exact_block(flat[s : s + BLOCK], spec, out[s : s + BLOCK])
    return out.reshape((*g.shape[:-1], 2))
