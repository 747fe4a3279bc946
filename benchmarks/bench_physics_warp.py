"""The physics judge's MuJoCo Warp backend against the CPU judge on the two real Acronym
objects (64 seeded grasps of each), on Warp's default device (a GPU where there is one, else
its CPU device). Skipped without the optional extra `gpu`."""

from __future__ import annotations

import time

from benchmarks.bench_physics import OBJECTS, _load, subset

N = 64


def run() -> list[str]:
    from acbins.sim import warp_backend
    from acbins.sim.judge import PhysicsJudge

    head = ["## Physics judge on MuJoCo Warp vs the CPU judge", ""]
    if not warp_backend.available():
        return [*head, "(skipped: mujoco-warp / warp-lang not installed, extra `gpu`)", ""]
    import warp as wp

    device = str(wp.get_device())
    lines = [*head, f"{N} seeded grasps of each object, Warp device `{device}` (wall time "
             "includes Warp's kernel compilation on first use):", "",
             "| object | same outcome as the CPU judge | Warp success | CPU success | FleX success "
             "| Warp wall s |", "|---|---:|---:|---:|---:|---:|"]
    for name, root in OBJECTS.items():
        found = _load(root)
        if found is None:
            continue
        src, mesh = found
        idx = subset(src.n_grasps, N)
        cpu = PhysicsJudge(mesh, object_info=src.object_info).judge(src.transforms[idx])
        t = time.perf_counter()
        w = PhysicsJudge(mesh, object_info=src.object_info, backend="warp").judge(
            src.transforms[idx])
        lines.append(f"| {name} | {(w.success == cpu.success).mean():.3f} | "
                     f"{w.success.mean():.3f} | {cpu.success.mean():.3f} | "
                     f"{src.success[idx].mean():.3f} | {time.perf_counter() - t:.0f} |")
    return [*lines, ""]


if __name__ == "__main__":
    print("\n".join(run()))
