"""How much ground truth the asked bins hold: per held-out object, the mean number of the
view's grasps (successful or not) in the top-down bin and in the two PCA bins, and the oracle's
success fraction among them (the built-in labels).

    python scripts/bin_ground_truth.py STORE [--ny 8 --np 4] [--split test]

Written to check whether GoNet's weak top-down results come from the data (few or failing
ground-truth grasps in that bin) or from the model (docs/evaluation/README.md).
"""

from __future__ import annotations

import argparse

import numpy as np

import acbins.store as S
from acbins import se3
from acbins.bins import BinSpec
from acbins.evaluate.methods import gravity_in_camera
from acbins.evaluate.run import MIN_POINTS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("store")
    ap.add_argument("--ny", type=int, default=8)
    ap.add_argument("--np", dest="np_", type=int, default=4)
    ap.add_argument("--split", default="test")
    a = ap.parse_args()
    st, spec = S.open(a.store), BinSpec(a.ny, a.np_)
    t = st.objects
    print("| object | grasps/view in top-down bin | their success | grasps/view in PCA bins "
          "| their success | success, all grasps |")
    print("|---|---:|---:|---:|---:|---:|")
    for i in np.flatnonzero(np.asarray(t.split) == a.split):
        v, ok = st.views(i), np.asarray(st.grasps(i).success, dtype=bool)
        if spec.name in st.label_specs():
            flat = spec.flat(st.labels(spec.name, i))
        else:
            flat = spec.flat(spec.label_poses(se3.pose_from_7(v.grasps7)))
        td_n, td_s, pca_n, pca_s = [], [], [], []
        for k in range(len(v.camera_pose)):
            pts = v.points[k][: int(v.n_points[k])]
            if len(pts) < MIN_POINTS:
                continue
            inb = flat[k] == spec.topdown_bin(gravity_in_camera(v.camera_pose[k]))
            inp = np.isin(flat[k], spec.pca_bins(pts)[0])
            td_n.append(inb.sum())
            pca_n.append(inp.sum())
            td_s.append(ok[inb].mean() if inb.any() else np.nan)
            pca_s.append(ok[inp].mean() if inp.any() else np.nan)
        print(f"| `{t.id[i]}` | {np.mean(td_n):.1f} | {np.nanmean(td_s):.1%} | "
              f"{np.mean(pca_n):.1f} | {np.nanmean(pca_s):.1%} | {ok.mean():.1%} |")


if __name__ == "__main__":
    main()
