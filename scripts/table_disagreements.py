"""Pictures for docs/physics/table.md: where on the held-out Acronym table the physics judge
and FleX disagree, with the convex pieces it simulates.

`python scripts/table_disagreements.py RESULTS.npz OUT.png` where RESULTS.npz holds, for a
subset of the table's grasps, ``idx`` (rows of the grasp file), ``success`` (ours), ``flex``
(FleX's) and ``reason``; the pieces are read from the decomposition cache ($ACBINS_CACHE)."""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from acbins.conventions import FINGERTIP_OFFSET
from acbins.sim.decompose import convex_pieces
from acbins.sources.acronym import load_mesh, read_grasp_file

ROOT = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "acronym-table"


def main(results: str, out: str) -> None:
    src = read_grasp_file(sorted((ROOT / "grasps").glob("*.h5"))[0], root=ROOT)
    mesh = load_mesh(src)
    dec = convex_pieces(mesh)
    z = np.load(results)
    T = src.transforms[z["idx"]]
    centre = T[:, :3, 3] + FINGERTIP_OFFSET * T[:, :3, 2]
    ours, flex = z["success"].astype(bool), z["flex"].astype(bool)
    kinds = {"both succeed": ours & flex, "both fail": ~ours & ~flex,
             "FleX only (we drop it)": ~ours & flex, "ours only": ours & ~flex}
    colours = {"both succeed": "tab:green", "both fail": "0.6",
               "FleX only (we drop it)": "tab:red", "ours only": "tab:blue"}
    fig = plt.figure(figsize=(12, 6))
    for k, (title, what) in enumerate((("grasp centres on the mesh", "mesh"),
                                       (f"the {dec.n_pieces} convex pieces simulated "
                                        f"(error {1e3 * dec.error:.1f} mm)", "pieces"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        if what == "mesh":
            ax.add_collection3d(Poly3DCollection(mesh.triangles, alpha=0.15, facecolor="0.7",
                                                 edgecolor="none"))
            for name, sel in kinds.items():
                ax.scatter(*centre[sel].T, s=6, c=colours[name], label=f"{name} ({sel.sum()})")
            ax.legend(loc="upper left", fontsize=7)
        else:
            cmap = plt.get_cmap("tab20")
            for i, (v, f) in enumerate(dec.pieces):
                ax.add_collection3d(Poly3DCollection(v[f], alpha=0.35, facecolor=cmap(i % 20),
                                                     edgecolor="k", linewidths=0.1))
        lo, hi = mesh.bounds
        c, r = (lo + hi) / 2, (hi - lo).max() / 2
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.set_title(title, fontsize=9)
        ax.view_init(elev=20, azim=-60)
    fig.tight_layout()
    fig.savefig(out, dpi=80)


if __name__ == "__main__":
    main(*sys.argv[1:3])
