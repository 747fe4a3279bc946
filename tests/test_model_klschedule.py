"""`acbins.model.klschedule`: the KL weight per step and free bits per latent dimension."""

from __future__ import annotations

import math

import pytest
import torch

from acbins.model.klschedule import KLSchedule, kl_objective, kl_per_dim
from acbins.model.losses import cvae_loss, kl_divergence


def test_constant_is_the_papers_weight_at_every_step():
    s = KLSchedule()
    assert [s.weight_at(k) for k in (0, 1, 10_000)] == [0.01, 0.01, 0.01]


def test_warmup_ramps_linearly_then_holds():
    s = KLSchedule("warmup", weight=0.002, warmup=100)
    assert s.weight_at(0) == 0.0
    assert s.weight_at(25) == pytest.approx(0.0005)
    assert s.weight_at(100) == s.weight_at(5000) == pytest.approx(0.002)
    # --kl-warmup with the constant kind ramps the same way (older runs resume alike)
    assert KLSchedule("constant", 0.002, warmup=100).weight_at(25) == pytest.approx(0.0005)


def test_cyclical_restarts_every_cycle():
    s = KLSchedule("cyclical", weight=0.01, cycle=100, ramp=0.5)
    got = [s.weight_at(k) for k in (0, 25, 50, 99, 100, 125, 225)]
    assert got == pytest.approx([0.0, 0.005, 0.01, 0.01, 0.0, 0.005, 0.005])


@pytest.mark.parametrize(
    "kw", [{"kind": "sometimes"}, {"kind": "warmup"}, {"kind": "cyclical"}, {"free_bits": -1.0}]
)
def test_bad_schedules_are_refused(kw):
    with pytest.raises(ValueError):
        KLSchedule(**kw)


def test_free_bits_lift_small_dimensions_and_stop_their_gradient():
    mu = torch.tensor([[0.0, 0.1, 2.0], [0.0, -0.1, 2.0]], requires_grad=True)
    logvar = torch.zeros(2, 3)
    per = kl_per_dim(mu, logvar).mean(0).detach()  # 0, 0.005, 2.0 nats
    assert per.tolist() == pytest.approx([0.0, 0.005, 2.0])
    obj, kl = kl_objective(mu, logvar, None, free_bits=0.5)
    assert float(kl.detach()) == pytest.approx(2.005)
    assert float(obj.detach()) == pytest.approx(0.5 + 0.5 + 2.0)
    obj.backward()
    # the dimensions under the floor get no push towards the prior; the one above does
    assert mu.grad[:, :2].abs().max() == 0 and mu.grad[:, 2].abs().min() > 0


def test_mask_and_no_free_bits_match_the_plain_kl():
    g = torch.Generator().manual_seed(0)
    mu, logvar = torch.randn(2, 5, 4, generator=g), torch.randn(2, 5, 4, generator=g)
    mask = torch.rand(2, 5, generator=g) > 0.4
    obj, kl = kl_objective(mu, logvar, mask, 0.0)
    want = kl_divergence(mu, logvar)[mask].mean()
    assert float(obj) == float(kl) == pytest.approx(float(want), rel=1e-6)
    pred = torch.randn(2, 5, 7, generator=g)
    loss0, p0 = cvae_loss(pred, pred, mu, logvar, mask, 0.01)
    loss1, p1 = cvae_loss(pred, pred, mu, logvar, mask, 0.01, free_bits=10.0)
    assert float(p0["kl"]) == float(p1["kl"])  # the reported KL stays the true one
    assert float(loss1) == pytest.approx(0.01 * 40.0 + float(p1["recon"]))
    assert math.isfinite(float(loss0))


def test_gonet_defaults_to_warmup_and_free_bits_graspnet_to_the_papers_constant():
    from acbins.model.presets import GONET_KL, preset_config

    g = preset_config("cpu-small", store="x", model="gonet")
    assert (g.kl_schedule, g.kl_warmup, g.free_bits) == ("warmup", 1000, 0.5) == tuple(
        GONET_KL.values()
    )
    n = preset_config("cpu-small", store="x", model="graspnet")
    assert (n.kl_schedule, n.kl_warmup, n.free_bits) == ("constant", 0, 0.0)
    papers = preset_config("paper", store="x", model="gonet", kl_schedule="constant",
                           kl_warmup=0, free_bits=0.0)  # fmt: skip
    assert (papers.kl_schedule, papers.kl_warmup, papers.free_bits) == ("constant", 0, 0.0)
    assert papers.kl.weight_at(5000) == papers.kl_weight
