"""One row per object of a store, for `acbins ls`: what the object is, where it went, and what
the store holds for it. Reads the object table, the records and `views/n_points` only."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass

import numpy as np

from acbins.store import layout
from acbins.store.reader import Store
from acbins.store.table import read_column

STATUSES = ("done", "failed", "pending")


@dataclass(frozen=True)
class ObjectRow:
    """One object: its store index, id, category, split and status (``done``, ``failed`` with
    the failure's stage and message, or ``pending``); for a done object the views that see it
    (``n_points > 0``) of all views, its grasps and how many succeed, and the label resolutions
    recorded for it."""

    index: int
    id: str
    category: str
    split: str
    status: str
    views_with_points: int | None
    views: int
    grasps: int
    successes: int | None
    labels: tuple[str, ...]
    failure: str | None

    def as_dict(self) -> dict:
        d = asdict(self)
        d["labels"] = list(self.labels)
        return d


def _status(done: np.ndarray, failed: set[int]) -> np.ndarray:
    out = np.full(len(done), "pending", dtype=object)
    out[list(failed)] = "failed"
    out[done] = "done"  # a done record wins: a retried object's old failure is history
    return out


def list_objects(
    store: Store,
    *,
    split: Iterable[str] = (),
    category: Iterable[str] = (),
    status: Iterable[str] = (),
    ids: Iterable[str] = (),
) -> list[ObjectRow]:
    """The objects of ``store`` in store order, keeping those whose split, category, status
    and id are among the ones given (an empty filter keeps all). Raises ValueError for a split or
    status that cannot exist."""
    split, category, status, ids = set(split), set(category), set(status), set(ids)
    if bad := split - set(layout.SPLITS):
        raise ValueError(f"unknown split {sorted(bad)}: splits are {list(layout.SPLITS)}")
    if bad := status - set(STATUSES):
        raise ValueError(f"unknown status {sorted(bad)}: statuses are {list(STATUSES)}")
    t = store.objects
    done = store.done
    failures = store.failures
    st = _status(done, set(failures))
    keep = np.ones(len(t), dtype=bool)
    for values, column in ((split, t.split), (category, t.category), (status, st), (ids, t.id)):
        if values:
            keep &= np.array([str(v) in values for v in column], dtype=bool)
    seen = np.zeros(len(t), dtype=np.int64)
    succeeded = np.zeros(len(t), dtype=np.int64)
    if keep.any() and done.any():
        n_points = read_column(store.path, "views/n_points").reshape(len(t), store.n_views)
        seen = (n_points > 0).sum(axis=1)
        succeeded = read_column(store.path, "grasps/success").reshape(len(t), -1).sum(axis=1)
    specs = {s: store.labels_done(s) for s in store.label_specs()}
    rows = []
    for i in np.flatnonzero(keep):
        fail = failures.get(int(i)) if st[i] == "failed" else None
        rows.append(
            ObjectRow(
                index=int(i),
                id=str(t.id[i]),
                category=str(t.category[i]),
                split=str(t.split[i]),
                status=str(st[i]),
                views_with_points=int(seen[i]) if done[i] else None,
                views=store.n_views,
                grasps=store.n_grasps,
                successes=int(succeeded[i]) if done[i] else None,
                labels=tuple(s for s, m in specs.items() if m[i]),
                failure=f"{fail.stage}: {fail.message}" if fail is not None else None,
            )
        )
    return rows
