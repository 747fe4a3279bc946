"""Training throughput of GoNet (grasps per second) at the paper's size and at the CPU preset.

One optimiser step (forward, control-point + KL loss, backward, Adam) on synthetic centred
clouds of 1024 points and random grasps with their bins, so that it measures the model, not
the store reader. Grasps per step differ per row (the paper size is too slow on a CPU for
8 views x 64 grasps); throughput is close to linear in grasps per step. Run as
``python benchmarks/bench_train.py [--device cuda]`` for a GPU row; on CUDA each row is timed
in float32 and with bfloat16 autocast (``acbins train --amp``: the forward pass autocast, the
losses in float32, as :class:`acbins.model.train.Trainer` does).
"""

from __future__ import annotations

import sys

import numpy as np

N_POINTS = 1024
NO_GPU = (
    "No GPU row: no GPU was available to the session that prepared the CUDA path (issue 13, "
    "2026-12-16). `python benchmarks/bench_train.py --device cuda` times the paper preset (8 "
    "views x 64 grasps) and cpu-small in fp32 and with bfloat16 autocast (`acbins train --amp`)."
)
# (preset, views per step, grasps per view, timed steps, amp)
CPU_ROWS = (("paper", 2, 8, 2, False), ("cpu-small", 8, 16, 5, False))
GPU_ROWS = (("paper", 8, 64, 10, False), ("paper", 8, 64, 10, True),
            ("cpu-small", 8, 16, 10, False), ("cpu-small", 8, 16, 10, True))  # fmt: skip


def _batch(views: int, grasps: int, device: str, seed: int = 0):
    import torch

    from acbins import se3
    from acbins.bins import BinSpec

    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (views * grasps, 1, 1))
    T[:, :3, :3] = se3.random_rotations(rng, len(T))
    T[:, :3, 3] = rng.normal(scale=0.05, size=(len(T), 3))
    spec = BinSpec(8, 4)
    g7 = torch.from_numpy(se3.pose_to_7(T).astype(np.float32)).reshape(views, grasps, 7)
    labels = torch.from_numpy(spec.label_poses(T).astype(np.int64)).reshape(views, grasps, 2)
    xyz = torch.from_numpy(rng.normal(scale=0.03, size=(views, N_POINTS, 3)).astype(np.float32))
    return xyz.to(device), g7.to(device), labels.to(device)


def measure(
    preset: str, views: int, grasps: int, steps: int, device: str = "cpu", amp: bool = False
) -> float:
    """Median seconds of one GoNet training step at ``preset`` (after one warm-up step);
    ``amp``: bfloat16 autocast of the forward pass (CUDA only; disabled elsewhere)."""
    import torch

    from acbins.bins import BinSpec
    from acbins.model.cvae import build_model
    from acbins.model.losses import cvae_loss
    from acbins.model.presets import PRESETS
    from benchmarks.common import repeat

    torch.manual_seed(0)
    config = PRESETS[preset].model_config("gonet", BinSpec(8, 4), None)
    net = build_model(config).to(device).train()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    xyz, g7, labels = _batch(views, grasps, device)

    on = amp and device.startswith("cuda")

    def step() -> None:
        with torch.autocast(torch.device(device).type, dtype=torch.bfloat16, enabled=on):
            pred, mu, logvar = net(xyz, g7, labels)
        loss, _ = cvae_loss(pred.float(), g7, mu.float(), logvar.float())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if device.startswith("cuda"):
            torch.cuda.synchronize()

    return repeat(step, repeats=steps, warmup=1).median


def run(device: str = "cpu") -> list[str]:
    import torch

    torch.set_num_threads(1)
    rows = CPU_ROWS if device == "cpu" else GPU_ROWS
    where = "one CPU thread (torch.set_num_threads(1))" if device == "cpu" else device
    out = [
        "## Training throughput",
        "",
        f"One GoNet training step (y8p4, latent 4, {N_POINTS} points; synthetic inputs, no "
        f"data loading) on {where}; median after a warm-up step. Grasps/s = views x grasps "
        "per step / median step time. `acbins train --preset paper|cpu-small`.",
        "",
        "| preset | precision | views x grasps | timed steps | s/step | grasps/s |",
        "|---|---|---:|---:|---:|---:|",
    ]
    if device.startswith("cuda"):
        out[2:2] = [f"GPU: {torch.cuda.get_device_name(0)}.", ""]
    else:
        out[2:2] = [NO_GPU, ""]
    for preset, views, grasps, steps, amp in rows:
        s = measure(preset, views, grasps, steps, device, amp)
        prec = "bf16 autocast" if amp else "fp32"
        out.append(f"| {preset} | {prec} | {views} x {grasps} | {steps} | {s:.3f} | "
                   f"{views * grasps / s:,.1f} |")  # fmt: skip
    return [*out, ""]


if __name__ == "__main__":
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    dev = sys.argv[sys.argv.index("--device") + 1] if "--device" in sys.argv else "cpu"
    print("\n".join(run(dev)))
