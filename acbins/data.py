"""The training reader: a PyTorch ``Dataset`` of views and a shard-aware sampler.

One item is one view of one done object, in its camera frame (OpenCV, metres), centred: the
mean of the view's valid points is subtracted from the points and from the grasps'
translations (6-DOF GraspNet centres its clouds this way, REFERENCES.md). Each item has fixed
shapes, so ``torch.utils.data.default_collate`` batches it:

=============== ============== =====================================================
key             shape, dtype   meaning
=============== ============== =====================================================
``points``      (N, 3) f32     centred points; past ``n_points`` the valid ones repeat
``point_mask``  (N,) bool      True for the first ``n_points`` (the stored points)
``n_points``    () i64         valid points in the view
``shift``       (3,) f32       the subtracted mean (camera frame); add it back to undo
``camera_pose`` (4, 4) f32     camera pose in the object frame
``pos_pose``    (K, 4, 4) f32  up to K successful grasps (centred); identity padding
``pos_mask``    (K,) bool      which rows of ``pos_pose`` are grasps
``neg_pose``    (Kn, 4, 4) f32 up to Kn failed grasps of the view (the evaluator's
                               negatives), centred; identity padding
``neg_mask``    (Kn,) bool
``pos_bin``     (K, 2) i64     ``[c_pitch, c_yaw]`` of the positives (with a spec)
``pos_flat``    (K,) i64       flat bin ``c_pitch * ny + c_yaw``; -1 on padding
``neg_flat``    (Kn,) i64      flat bins of the negatives; -1 on padding
``bin_counts``  (B,) i64       successful grasps of the view per flat bin (all, not
                               only the K drawn): where a conditioning bin can be drawn
``object``      () i64         store index of the object
``view``        () i64         view index within the object
=============== ============== =====================================================

Point order (``point_order``): ``stored`` keeps the store's order (farthest-point order from
the renderer); ``shuffle`` permutes each view's valid points, seeded by ``(seed, epoch, object,
view)``, before the padding repeats them, which is what evaluation and ``acbins sample`` feed
the networks (:func:`acbins.model.sample.resample`: a random order, repeats past the cloud's end).
PointNet++'s farthest-point sampling starts at point 0 and its ball query takes the first
neighbours in index order, so the order matters; training uses ``shuffle`` (issue 13).

Which K are drawn is seeded by ``(seed, epoch, object, view)``: the same epoch gives the same
items whatever the worker count. Labels come from ``labels/{spec}`` when the store has them
(then only objects whose labels are done are items), else they are computed from
``views/grasps`` with :class:`acbins.bins.BinSpec`.

The dataset caches the arrays of the last few objects it read, so consecutive views of one
object decode that object's shard once; :class:`ShardSampler` orders items so that they are
consecutive (objects shuffled, then views within each object); with DataLoader workers,
:class:`ShardBatchSampler` batches that order so that each worker reads its own objects
(the DataLoader deals batch ``i`` to worker ``i % workers``). The store re-opens its arrays
in every process (DataLoader workers included), and the cache is dropped on pickling.
"""

from __future__ import annotations

import math
import os
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import zarr
from torch.utils.data import Dataset, Sampler
from zarr.storage import LocalStore

from acbins.bins import DEFAULT_BINS, BinSpec
from acbins.label_kernel import compute_labels
from acbins.seeds import Stream, rng_for, seed_for
from acbins.store.reader import Store, open_store

_EYE = np.eye(4, dtype=np.float32)


def _quadratic_form() -> np.ndarray:
    """``(16, 9)``: ``R = (q q^T).ravel() @ Q / |q|^2`` is the rotation of quaternion ``q``
    (w, x, y, z; any length): the entries of :func:`acbins.se3.matrix_from_quat` written as
    quadratic forms, so one matrix product converts many quaternions (per item this was half
    the time of ``matrix_from_quat``'s dozen small numpy calls)."""
    Q = np.zeros((4, 4, 3, 3))
    w, x, y, z = range(4)
    terms = {
        (0, 0): [(1, w, w), (1, x, x), (-1, y, y), (-1, z, z)],
        (0, 1): [(2, x, y), (-2, w, z)],
        (0, 2): [(2, x, z), (2, w, y)],
        (1, 0): [(2, x, y), (2, w, z)],
        (1, 1): [(1, w, w), (-1, x, x), (1, y, y), (-1, z, z)],
        (1, 2): [(2, y, z), (-2, w, x)],
        (2, 0): [(2, x, z), (-2, w, y)],
        (2, 1): [(2, y, z), (2, w, x)],
        (2, 2): [(1, w, w), (-1, x, x), (-1, y, y), (1, z, z)],
    }
    for (i, j), ts in terms.items():
        for c, a, b in ts:
            Q[a, b, i, j] += c
    return Q.reshape(16, 9)


_QUAD = _quadratic_form()


@dataclass(frozen=True)
class _Object:
    """One object's arrays, as the items need them."""

    points: np.ndarray  # (V, N, 3) f32
    shift: np.ndarray  # (V, 3) f32 mean of each view's valid points
    camera_pose: np.ndarray  # (V, 4, 4) f32
    grasps7: np.ndarray  # (V, G, 7) f32
    pos: np.ndarray  # (S,) indices of successful grasps
    neg: np.ndarray  # (G - S,) indices of failed grasps
    flat: np.ndarray | None  # (V, G) i64 flat bins, or None without a spec


def _rotations(q: np.ndarray) -> np.ndarray:
    """Rotations ``(n, 3, 3)`` float64 of quaternions ``(n, 4)`` (w, x, y, z), normalised."""
    q = q.astype(np.float64)
    outer = (q[:, :, None] * q[:, None, :]).reshape(-1, 16)
    R = outer @ _QUAD
    R /= (q * q).sum(axis=1, keepdims=True)
    return R.reshape(-1, 3, 3)


def _poses(
    g7: np.ndarray, shift: np.ndarray, n_pos: int, eye_pos: np.ndarray, eye_neg: np.ndarray
) -> list[np.ndarray]:
    """Poses of the positives ``g7[:n_pos]`` and negatives ``g7[n_pos:]`` (7-vectors) with
    ``shift`` subtracted from their translations: ``(k, 4, 4)`` and ``(k_neg, 4, 4)`` f32,
    identity-padded (``eye_pos`` / ``eye_neg`` are the all-identity templates), with their
    masks. One quaternion conversion for both."""
    T = np.empty((len(g7), 4, 4), dtype=np.float32)
    T[:, :3, :3] = _rotations(g7[:, 3:7])
    T[:, :3, 3] = g7[:, :3] - shift
    T[:, 3] = (0.0, 0.0, 0.0, 1.0)
    out = []
    for rows, eye in ((T[:n_pos], eye_pos), (T[n_pos:], eye_neg)):
        pose = eye.copy()
        pose[: len(rows)] = rows
        mask = np.zeros(len(eye), dtype=bool)
        mask[: len(rows)] = True
        out += [pose, mask]
    return out


def _flat(spec: BinSpec, labels: np.ndarray) -> np.ndarray:
    """:meth:`BinSpec.flat` of uint8 labels ``(..., 2)``, checked with two reductions rather
    than BinSpec's general ones (a quarter of the time on an object's 100k labels)."""
    c_pitch, c_yaw = labels[..., 0], labels[..., 1]
    if (
        labels.dtype != np.uint8
        or (c_pitch.max(initial=0) >= spec.np)
        or (c_yaw.max(initial=0) >= spec.ny)
    ):
        return spec.flat(labels)  # the general path: converts, or says what is wrong
    return c_pitch.astype(np.int64) * spec.ny + c_yaw


def _scalar(x: int) -> torch.Tensor:
    return torch.from_numpy(np.array(x, dtype=np.int64))  # ~3x cheaper than torch.tensor(x)


def _padded(x: np.ndarray, k: int, fill: int) -> np.ndarray:
    out = np.full((k, *x.shape[1:]), fill, dtype=np.int64)
    out[: len(x)] = x
    return out


@dataclass(frozen=True)
class TrainingSets:
    """The objects (store indices, ascending) a run trains and validates on.

    ``validation_from`` says where the validation objects come from: ``"train"`` (held out of
    the train split, so the test split stays unseen by training and by checkpoint selection) or
    ``"test"`` (the store's test split: then best.pt is chosen on the objects an evaluation of
    the test split reports)."""

    train: np.ndarray
    validation: np.ndarray
    validation_from: str

    @property
    def warning(self) -> str | None:
        """A sentence when validation reads the test split (else None): best.pt and the
        validation numbers are then chosen on the objects an evaluation of the test split
        reports, so that evaluation is not held out."""
        if self.validation_from != "test":
            return None
        return (
            f"validating on the {len(self.validation)} object"
            f"{'s' * (len(self.validation) != 1)} of the test split: the train "
            f"split has {len(self.train)} done object{'s' * (len(self.train) != 1)}, too few "
            "to hold validation objects out of it (or --validation is 0), so best.pt is chosen "
            "on the test objects and evaluating it on them is not held out; evaluate last.pt, "
            "or give more objects"
        )


def training_sets(store: Store, validation: float, seed: int) -> TrainingSets:
    """Split a store's done ``train`` objects into training and validation objects.

    ``round(validation * n)`` of the ``n`` done train-split objects (at most ``n - 1``) are held
    out, ranked by :func:`acbins.seeds.seed_for` of stream ``train/validation``, the run's seed
    and the object id: the choice depends on the ids and the seed, not on the store's order.
    ``validation`` 0, or a train split too small to give one object, validates on the test
    split instead (``validation_from == "test"``)."""
    if not 0.0 <= validation < 1.0:
        raise ValueError(f"validation must be a fraction in [0, 1), got {validation}")
    done, split = store.done, store.objects.split
    train = np.flatnonzero(done & (split == "train"))
    k = min(round(validation * len(train)), len(train) - 1)
    if k < 1:
        return TrainingSets(train, np.flatnonzero(done & (split == "test")), "test")
    ids = store.objects.id
    keys = [seed_for(Stream.VALIDATION, seed, str(ids[i])) for i in train.tolist()]
    held = np.sort(train[np.argsort(np.asarray(keys, dtype=np.uint64), kind="stable")[:k]])
    return TrainingSets(np.setdiff1d(train, held), held, "train")


class ViewDataset(Dataset):
    """Views of an acbins store as training items (see the module docstring for the keys).

    ``spec`` (a :class:`BinSpec`, or None for no bins) picks the bin resolution;
    ``point_order`` ``stored`` or ``shuffle`` (see the module docstring);
    ``k`` / ``k_neg`` (default ``k``) cap the positives / negatives per item; ``split``
    ("train", "test" or None for all) and ``objects`` (store indices) choose the objects; views
    with fewer than ``min_points`` points are left out. ``cache_objects`` objects' arrays are
    kept in memory (per process).
    """

    def __init__(
        self,
        store: str | Path | Store,
        *,
        spec: BinSpec | None = DEFAULT_BINS,
        k: int = 64,
        k_neg: int | None = None,
        split: str | None = "train",
        objects: Sequence[int] | None = None,
        min_points: int = 1,
        seed: int = 0,
        cache_objects: int = 2,
        point_order: str = "stored",
    ) -> None:
        self.store = store if isinstance(store, Store) else open_store(store)
        self.spec = spec
        if k < 1 or (k_neg is not None and k_neg < 0):
            raise ValueError(f"k must be >= 1 and k_neg >= 0, got {k}, {k_neg}")
        self.k, self.k_neg = int(k), int(k if k_neg is None else k_neg)
        self.seed = int(seed)
        if point_order not in ("stored", "shuffle"):
            raise ValueError(f"point_order must be 'stored' or 'shuffle', got {point_order!r}")
        self.point_order = point_order
        self.epoch = 0
        self.cache_objects = max(1, int(cache_objects))
        st = self.store
        self.stored_labels = self.spec is not None and self.spec.name in st.label_specs()
        keep = st.done.copy()
        if self.stored_labels:
            keep &= st.labels_done(self.spec.name)
        if split is not None:
            keep &= st.objects.split == split
        if objects is not None:
            chosen = np.zeros_like(keep)
            chosen[np.asarray(objects, dtype=np.int64)] = True
            keep &= chosen
        # Two small whole reads (4 bytes a view, 1 a grasp) instead of one per object; these
        # stay in memory (a few MB for Acronym's 8,872 objects).
        n_points = self._read("views/n_points").reshape(st.n_objects, st.n_views)
        self._n_points = n_points
        self._success = self._read("grasps/success").reshape(st.n_objects, st.n_grasps)
        ok = keep[:, None] & (n_points >= max(int(min_points), 1))
        obj, view = np.nonzero(ok)
        self.items = np.stack([obj, view], axis=1).astype(np.int64)  # (M, 2), object-major
        self._cache: OrderedDict[int, _Object] = OrderedDict()
        self._pid = os.getpid()
        self._eye_pos = np.tile(_EYE, (self.k, 1, 1))
        self._eye_neg = np.tile(_EYE, (self.k_neg, 1, 1))

    def _read(self, name: str) -> np.ndarray:
        z = zarr.open_array(LocalStore(self.store.path, read_only=True), path=name, mode="r")
        return z[:]

    # -- process safety -------------------------------------------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_cache"] = OrderedDict()  # a worker reads its own objects
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._pid = os.getpid()

    def set_epoch(self, epoch: int) -> None:
        """Draw other positives/negatives per item in each epoch (call before iterating)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.items)

    @property
    def item_objects(self) -> np.ndarray:
        """(M,) store index of each item's object (what :class:`ShardSampler` groups by)."""
        return self.items[:, 0]

    # -- reading --------------------------------------------------------------------------------
    def _object(self, i: int) -> _Object:
        if self._pid != os.getpid():  # forked with a parent's cache: it is valid, but not ours
            self._cache, self._pid = OrderedDict(), os.getpid()
        o = self._cache.get(i)
        if o is not None:
            self._cache.move_to_end(i)
            return o
        st = self.store
        v = st.views(i)
        success = self._success[i]
        flat = None
        if self.spec is not None:
            if self.stored_labels:
                lab = st.labels(self.spec.name, i)
            else:
                # BinSpec.label_poses, exactly, ~10x faster
                lab = compute_labels(v.grasps7, self.spec)
            flat = _flat(self.spec, lab)
        n = self._n_points[i]
        valid = (np.arange(v.points.shape[1])[None, :] < n[:, None]).astype(np.float64)
        # (V, 1, N) @ (V, N, 3): the valid points' sums in one batched product (5x einsum)
        sums = np.matmul(valid[:, None, :], v.points.astype(np.float64))[:, 0]
        shift = (sums / np.maximum(n, 1)[:, None]).astype(np.float32)
        o = _Object(
            points=v.points,
            shift=shift,
            camera_pose=v.camera_pose,
            grasps7=v.grasps7,
            pos=np.flatnonzero(success),
            neg=np.flatnonzero(~success),
            flat=flat,
        )
        self._cache[i] = o
        while len(self._cache) > self.cache_objects:
            self._cache.popitem(last=False)
        return o

    def __getitem__(self, item: int) -> dict[str, torch.Tensor]:
        i, v = (int(x) for x in self.items[item])
        o = self._object(i)
        n = int(self._n_points[i, v])
        N = o.points.shape[1]
        shift = o.shift[v]
        valid = o.points[v, :n]
        if self.point_order == "shuffle":
            valid = valid[rng_for(Stream.TRAIN_POINTS, self.seed, self.epoch, i, v).permutation(n)]
        # the valid points repeat into the padding, so every row is a point of the cloud
        points = (valid if n == N else valid[np.arange(N) % n]) - shift
        rng = rng_for(Stream.TRAIN_GRASPS, self.seed, self.epoch, i, v)
        pos = o.pos if len(o.pos) <= self.k else rng.choice(o.pos, self.k, replace=False)
        neg = o.neg if len(o.neg) <= self.k_neg else rng.choice(o.neg, self.k_neg, replace=False)
        g7 = o.grasps7[v]
        pos_pose, pos_mask, neg_pose, neg_mask = _poses(
            g7[np.concatenate([pos, neg])], shift, len(pos), self._eye_pos, self._eye_neg
        )
        point_mask = np.zeros(N, dtype=bool)
        point_mask[:n] = True
        out = {
            "points": torch.from_numpy(points),
            "point_mask": torch.from_numpy(point_mask),
            "n_points": _scalar(n),
            "shift": torch.from_numpy(shift.copy()),
            "camera_pose": torch.from_numpy(o.camera_pose[v].copy()),
            "pos_pose": torch.from_numpy(pos_pose),
            "pos_mask": torch.from_numpy(pos_mask),
            "neg_pose": torch.from_numpy(neg_pose),
            "neg_mask": torch.from_numpy(neg_mask),
            "object": _scalar(i),
            "view": _scalar(v),
        }
        if o.flat is not None:
            flat = o.flat[v]
            pf = flat[pos]
            ny = self.spec.ny
            out["pos_bin"] = torch.from_numpy(_padded(np.stack([pf // ny, pf % ny], -1), self.k, 0))
            out["pos_flat"] = torch.from_numpy(_padded(pf, self.k, -1))
            out["neg_flat"] = torch.from_numpy(_padded(flat[neg], self.k_neg, -1))
            out["bin_counts"] = torch.from_numpy(
                np.bincount(flat[o.pos], minlength=self.spec.n_bins)
            )
        return out


class ShardSampler(Sampler[int]):
    """Item order that keeps each object's views together, so a batch touches few shards.

    Each epoch shuffles the objects, then the views within each object (``shuffle=False``:
    store order). Seeded by ``(seed, epoch)`` like ``DistributedSampler``: call
    :meth:`set_epoch` each epoch. With ``num_replicas`` > 1 each ``rank`` gets a contiguous
    block of the order (so objects stay on one rank), all blocks the same length: padded by
    repeating the order's start, or cut with ``drop_last``.
    """

    def __init__(
        self,
        dataset: ViewDataset | np.ndarray,
        *,
        shuffle: bool = True,
        seed: int = 0,
        num_replicas: int = 1,
        rank: int = 0,
        drop_last: bool = False,
    ) -> None:
        objs = dataset.item_objects if isinstance(dataset, ViewDataset) else dataset
        self.objects = np.asarray(objs, dtype=np.int64)
        if num_replicas < 1 or not 0 <= rank < num_replicas:
            raise ValueError(
                f"need num_replicas >= 1 and 0 <= rank < num_replicas, got {num_replicas}, {rank}"
            )
        self.shuffle, self.seed, self.epoch = bool(shuffle), int(seed), 0
        self.num_replicas, self.rank, self.drop_last = int(num_replicas), int(rank), drop_last
        m = len(self.objects)
        per = m // num_replicas if drop_last else math.ceil(m / num_replicas)
        self.per_rank = per

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def order(self) -> np.ndarray:
        """The whole epoch's item order (all ranks), before padding."""
        m = len(self.objects)
        if not self.shuffle:
            return np.arange(m)
        rng = rng_for(Stream.TRAIN_ORDER, self.seed, self.epoch)
        uniq, inv = np.unique(self.objects, return_inverse=True)
        object_rank = rng.permutation(len(uniq))[inv]
        # lexsort: last key is primary; random ties-breakers shuffle views within an object
        return np.lexsort((rng.random(m), object_rank))

    def __iter__(self) -> Iterator[int]:
        order = self.order()
        total = self.per_rank * self.num_replicas
        if total > len(order) and len(order):
            order = np.concatenate([order, np.resize(order, total - len(order))])
        block = order[self.rank * self.per_rank : (self.rank + 1) * self.per_rank]
        return iter(block.tolist())

    def __len__(self) -> int:
        return self.per_rank


class ShardBatchSampler(Sampler[list[int]]):
    """Batches of a :class:`ShardSampler`'s epoch such that DataLoader worker ``w`` gets only
    its own objects, so each object's shard is decoded by one worker.

    The DataLoader hands batch ``i`` to worker ``i % num_workers``. So the epoch's order (the
    sampler's items, its rank's block) is split into ``num_workers`` streams at object
    boundaries: objects in order of first appearance, each dealt whole to the stream with the
    fewest items so far (the lowest such stream on ties). Each stream is cut into batches of
    ``batch_size`` and the streams' batches are interleaved ``s0, s1, ..., s0, s1, ...``; once a
    stream runs out the others continue (those tail batches no longer match their worker). Every
    item of the sampler's epoch is in one batch; each stream's last batch may be short, or with
    ``drop_last`` is left out. With ``num_workers <= 1`` it is the plain batching of the
    sampler's order. The batches depend only on the sampler's order (its seed and epoch), the
    batch size and the worker count. ``seed`` and ``shuffle`` make the :class:`ShardSampler` when
    a dataset is given.
    """

    def __init__(
        self,
        sampler: ShardSampler | ViewDataset,
        batch_size: int,
        num_workers: int,
        drop_last: bool = False,
        *,
        seed: int = 0,
        shuffle: bool = True,
    ) -> None:
        if batch_size < 1 or num_workers < 0:
            raise ValueError(
                f"need batch_size >= 1 and num_workers >= 0, got {batch_size}, {num_workers}"
            )
        if isinstance(sampler, ViewDataset):
            sampler = ShardSampler(sampler, seed=seed, shuffle=shuffle)
        self.sampler = sampler
        self.batch_size, self.num_workers = int(batch_size), int(num_workers)
        self.drop_last = bool(drop_last)

    def set_epoch(self, epoch: int) -> None:
        """Set the sampler's epoch (the order, hence the batches)."""
        self.sampler.set_epoch(epoch)

    def streams(self) -> list[np.ndarray]:
        """This epoch's item indices per stream (one per worker; one when ``num_workers <= 1``)."""
        order = np.asarray(list(self.sampler), dtype=np.int64)
        w = max(1, self.num_workers)
        if w == 1 or len(order) == 0:
            return [order] + [order[:0]] * (w - 1)
        _, first, inv = np.unique(
            self.sampler.objects[order], return_index=True, return_inverse=True
        )
        appear = np.empty(len(first), dtype=np.int64)
        appear[np.argsort(first)] = np.arange(len(first))
        group = appear[inv]  # per item: its object's rank by first appearance
        load, owner = [0] * w, np.empty(len(first), dtype=np.int64)
        for j, n in enumerate(np.bincount(group).tolist()):
            s = load.index(min(load))
            owner[j], load[s] = s, load[s] + n
        # stable: an object's items keep the sampler's order (and a padded rank block's repeats)
        by_group = np.argsort(group, kind="stable")
        item_owner = owner[group[by_group]]
        return [order[by_group[item_owner == s]] for s in range(w)]

    def batches(self) -> list[list[int]]:
        """This epoch's batches, in the order the DataLoader hands them out."""
        bs = self.batch_size
        per_stream = []
        for s in self.streams():
            cut = len(s) - len(s) % bs if self.drop_last else len(s)
            per_stream.append([s[k : k + bs].tolist() for k in range(0, cut, bs)])
        longest = max((len(b) for b in per_stream), default=0)
        return [b[r] for r in range(longest) for b in per_stream if r < len(b)]

    def __iter__(self) -> Iterator[list[int]]:
        return iter(self.batches())

    def __len__(self) -> int:
        bs = self.batch_size
        sizes = [len(s) for s in self.streams()]
        return sum(n // bs if self.drop_last else -(-n // bs) for n in sizes)
