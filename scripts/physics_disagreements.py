"""Pictures of grasps where the oracle and the physics judge disagree, on built-in objects.

Usage: python scripts/physics_disagreements.py [--out docs/physics/disagreements.png]

Builds the built-in objects of `acbins synth --objects 14 --seed 0 --grasps 200` (as
benchmarks/bench_physics_builtin.py does), labels their grasps with both judges and draws, for a
few categories, one grasp the oracle accepts and the shake test drops: the mesh, the open hand
(acbins.gripper's boxes) at the grasp, and where the object ended up after the shake.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

CATEGORIES = ("Rock", "Banana", "Cone", "Mug")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("docs/physics/disagreements.png"))
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from acbins.grasps.oracle import GraspOracle
    from acbins.gripper import gripper_mesh
    from acbins.sim.judge import judge_grasps
    from acbins.sources.acronym import load_mesh, read_grasp_file
    from acbins.sources.folder import list_grasp_files
    from acbins.synth.build import synth_folder

    fig = plt.figure(figsize=(4 * len(CATEGORIES), 5.0))
    with tempfile.TemporaryDirectory() as tmp:
        synth_folder(tmp, objects=14, seed=0, grasps=200)
        files = {read_grasp_file(p).category: p for p in list_grasp_files(tmp)}
        for k, cat in enumerate(CATEGORIES):
            src = read_grasp_file(files[cat])
            mesh = load_mesh(src)
            oracle = GraspOracle(mesh).evaluate(src.transforms)
            phys = judge_grasps(mesh, src.transforms, object_info=src.object_info)
            pick = np.flatnonzero(oracle.success & ~phys.success)
            ax = fig.add_subplot(1, len(CATEGORIES), k + 1, projection="3d")
            v, f = mesh.vertices, mesh.faces
            ax.plot_trisurf(v[:, 0], v[:, 1], v[:, 2], triangles=f, color="0.8", alpha=0.5,
                            linewidth=0)
            title = f"{cat}: oracle {oracle.success.mean():.2f}, physics {phys.success.mean():.2f}"
            if pick.size:
                g = int(pick[0])
                hand = gripper_mesh(pose=src.transforms[g])
                hv = hand.vertices
                ax.plot_trisurf(hv[:, 0], hv[:, 1], hv[:, 2], triangles=hand.faces,
                                color="tab:red", alpha=0.35, linewidth=0)
                q = phys.qualities
                title += (f"\ngrasp {g}: oracle yes, physics no (width "
                          f"{1000 * oracle.width[g]:.0f} mm,\nmoved "
                          f"{1000 * q['object_motion_during_closing_linear'][g]:.0f} mm closing, "
                          f"{1000 * q['object_motion_during_shaking_linear'][g]:.0f} mm shaking)")
            ax.set_title(title, fontsize=8)
            lo, hi = mesh.bounds
            c, r = (lo + hi) / 2, (hi - lo).max() * 0.9
            ax.set_xlim(c[0] - r, c[0] + r)
            ax.set_ylim(c[1] - r, c[1] + r)
            ax.set_zlim(c[2] - r, c[2] + r)
            ax.set_axis_off()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.82, wspace=0.0)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
