"""The physics judge's MuJoCo Warp backend (acbins.sim.warp_backend) against the CPU judge, on
Warp's CPU device (skipped where mujoco-warp is not installed: `pip install 'acbins[gpu]'`)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from acbins.conventions import FINGERTIP_OFFSET
from acbins.sim import warp_backend
from acbins.sim.judge import PhysicsJudge
from acbins.sim.protocol import ShakeParams, SimReason, shake_test

pytestmark = pytest.mark.skipif(not warp_backend.available(),
                                reason="mujoco-warp / warp-lang not installed (extra 'gpu')")


def top_down(centre) -> np.ndarray:
    """A grasp approaching along -z with its fingertip centre at ``centre``, closing along x."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = np.asarray(centre, float) + np.array([0.0, 0.0, FINGERTIP_OFFSET])
    return T


@pytest.mark.slow  # Warp compiles its kernels for the CPU on first use (minutes)
def test_warp_backend_agrees_with_the_cpu_judge_on_a_box(tmp_path):
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    judge = PhysicsJudge(box, cache_dir=tmp_path)
    poses = np.stack([top_down((0, 0, 0)), top_down((0, 0, 0.2)), top_down((0.01, 0, 0.005)),
                      top_down((0.035, 0, 0))])
    params = ShakeParams()
    cpu = shake_test(judge.scene, poses, params)
    gpu = warp_backend.shake_test_warp(judge.scene, poses, params, device="cpu")
    assert gpu.reason.tolist() == cpu.reason.tolist() == [
        SimReason.OK, SimReason.OK, SimReason.OK, SimReason.PENETRATION]
    assert gpu.success.tolist() == cpu.success.tolist() == [True, False, True, False]
    # the closing motion of the off-centre grasp (the box pushed ~1 cm) within 2 mm
    assert abs(gpu.closing_linear[2] - cpu.closing_linear[2]) < 2e-3
