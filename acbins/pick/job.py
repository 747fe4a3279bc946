"""What the staged ``acbins pick`` job (:mod:`acbins.pipeline.pick`) asks of the library: the
objects of a store to pick and the loaded runs (so that the pipeline imports neither the
model layer nor ``evaluate`` itself)."""

from __future__ import annotations

from collections.abc import Sequence

from acbins.pick.trial import Models


def objects_of(store: str, which: str) -> tuple[list[int], list[str]]:
    """Store indices and ids of the done objects ``which`` names (a split, ``all``, or a
    comma list of ids / indices; :func:`acbins.evaluate.run.select_objects`). Raises
    ValueError naming the store when there are none."""
    from acbins.evaluate.run import select_objects
    from acbins.store.reader import open_store

    st = open_store(store)
    indices = select_objects(st, which)
    return indices, [str(st.objects.id[i]) for i in indices]


def load_models(store: str, gonet: Sequence[str], graspnet: Sequence[str], evaluator: str,
                baselines: bool = True, seed: int = 0) -> Models:
    """The runs of a job (checked: GoNet runs are constrained, GraspNet runs are not, the
    evaluator is one) and, with ``baselines``, the per-bin mean grasps fitted on the store's
    train split at the first GoNet run's resolution."""
    from acbins.evaluate.baselines import fit_bin_means
    from acbins.model.cvae import GraspCVAE
    from acbins.model.evaluator import GraspEvaluator
    from acbins.model.sample import load_run
    from acbins.store.reader import open_store

    gonets = [load_run(p) for p in gonet]
    graspnets = [load_run(p) for p in graspnet]
    ev = load_run(evaluator)
    for r in gonets:
        if not (isinstance(r.model, GraspCVAE) and r.model.spec is not None):
            raise ValueError(f"{r.checkpoint} is not a GoNet run")
    for r in graspnets:
        if not (isinstance(r.model, GraspCVAE) and r.model.spec is None):
            raise ValueError(f"{r.checkpoint} is not a GraspNet (unconstrained) run")
    if not isinstance(ev.model, GraspEvaluator):
        raise ValueError(f"{ev.checkpoint} is not an evaluator run")
    if len({r.spec for r in gonets}) > 1:
        raise ValueError("the --gonet runs must share one bin resolution (seeds of one model)")
    means = fit_bin_means(open_store(store), gonets[0].spec, seed=seed) if baselines else None
    return Models(gonets, graspnets, ev, means)


def object_mesh(store: str, index: int):
    """Object ``index``'s mesh (object frame), found through the store's source folder and
    checked against its hash (:meth:`acbins.store.reader.Store.mesh`); None if unreachable."""
    from acbins.store.reader import open_store

    return open_store(store).mesh(index)


def write_trials(path, object_id: str, samples) -> None:
    """One object's trials' samples in ``acbins evaluate``'s samples format."""
    from acbins.evaluate.samples import write_object

    write_object(path, object_id, samples)


__all__ = ["load_models", "object_mesh", "objects_of", "write_trials"]
