"""Convex decomposition (acbins.sim.decompose) per mesh: CPU time, CoACD passes, pieces and the
geometric criterion (pieces within min(2 mm, 1 % of the diagonal) of the mesh), on one built-in
object of each category (`acbins synth` seed 0) and on both real Acronym fixtures, each cut
afresh (an empty cache)."""

from __future__ import annotations

import statistics
import sys
import tempfile
import time

from benchmarks.bench_physics import OBJECTS, _load


def meshes():
    from acbins.synth.shapes import CATEGORIES, builtin_objects

    for obj in builtin_objects(len(CATEGORIES), seed=0):
        yield f"built-in {obj.category}", obj.mesh
    for name, root in OBJECTS.items():
        found = _load(root)
        if found is not None:
            yield f"Acronym {name}", found[1]


def run() -> list[str]:
    from acbins.sim.decompose import convex_pieces

    lines = ["## Convex decomposition (CoACD, with the thin-part criterion)", "",
             "Each mesh cut afresh (`python benchmarks/bench_coacd.py`); CPU seconds of this "
             "process (the machine is shared: wall time is longer):", "",
             "| mesh | faces | CPU s | passes | threshold kept | pieces | error (mm) | "
             "tolerance (mm) | met | piece volume / mesh volume |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---|---:|"]
    cpu, cut = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for name, mesh in meshes():
            t = time.process_time()
            d = convex_pieces(mesh, cache_dir=tmp)
            s = time.process_time() - t
            cpu.append(s)
            if d.passes:
                cut.append(s)
            lines.append(f"| {name} | {len(mesh.faces)} | {s:.1f} | {d.passes} | "
                         f"{d.threshold:.4g} | {d.n_pieces} | {1e3 * d.error:.2f} | "
                         f"{1e3 * d.tolerance:.2f} | {'yes' if d.criterion_met else 'no'} | "
                         f"{d.volume_ratio:.3f} |")
            print(lines[-1], file=sys.stderr, flush=True)
    lines += ["", f"Median {statistics.median(cpu):.1f} s CPU per mesh over {len(cpu)} meshes; "
              f"{statistics.median(cut):.1f} s over the {len(cut)} not convex (sent to CoACD; "
              f"aim: 20 s).", ""]
    return lines


if __name__ == "__main__":
    print("\n".join(run()))
