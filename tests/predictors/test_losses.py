"""The point losses (predictors.losses) against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from benchmarks.cli_args import TRAIN_LOSSES
from predictors.losses import RATE_FLOOR, make_point_loss, poisson_nll, poisson_rate
from predictors.train_config import POINT_LOSSES, TrainConfig


def test_poisson_rate__is_the_count_above_the_floor_and_a_tail_below() -> None:
    f = RATE_FLOOR
    c = torch.tensor([2.0, 0.5, f, f / 2, -f, -1e6])
    rate, log_rate = poisson_rate(c)
    # tail f^2 / (2f - c): f / 1.5 at f / 2, f / 3 at -f
    assert rate.tolist() == pytest.approx([2.0, 0.5, f, f / 1.5, f / 3, f * f / (2 * f + 1e6)])
    assert log_rate.tolist() == pytest.approx(np.log(rate.double().numpy()).tolist(), rel=1e-5)
    assert bool((rate > 0).all()) and bool(torch.isfinite(log_rate).all())


def test_poisson_rate__slope_is_continuous_at_the_floor() -> None:
    below = torch.tensor(RATE_FLOOR * (1 - 1e-4), dtype=torch.float64, requires_grad=True)
    above = torch.tensor(RATE_FLOOR * (1 + 1e-4), dtype=torch.float64, requires_grad=True)
    poisson_rate(below)[0].backward()
    poisson_rate(above)[0].backward()
    assert below.grad is not None and above.grad is not None
    assert float(below.grad) == pytest.approx(1.0, rel=1e-3)
    assert float(above.grad) == 1.0


def test_poisson_nll__matches_hand_computed_values() -> None:
    rate = torch.tensor([2.0, 0.5, 1.0])
    y = torch.tensor([3.0, 0.0, 1.0])
    # 2 - 3 ln 2 + ln 3! ; 0.5 - 0 + ln 0! ; 1 - 0 + ln 1!
    expected = [2 - 3 * math.log(2) + math.log(6), 0.5, 1.0]
    nll = poisson_nll(rate, torch.log(rate), y, reduction="none")
    assert nll.tolist() == pytest.approx(expected, rel=1e-6)
    total = float(poisson_nll(rate, torch.log(rate), y, reduction="sum"))
    assert total == pytest.approx(sum(expected), rel=1e-6)
    assert float(poisson_nll(rate, torch.log(rate), y)) == pytest.approx(
        sum(expected) / 3, rel=1e-6
    )
    with pytest.raises(ValueError, match="reduction"):
        poisson_nll(rate, torch.log(rate), y, reduction="max")


def test_poisson_loss__stays_finite_for_a_forecast_far_below_zero() -> None:
    loss = make_point_loss("poisson", np.array([0.0]), np.array([1.0]))
    pred = torch.tensor([[-50.0], [-1e4]], requires_grad=True)
    value = loss(pred, torch.tensor([[2.0], [1.0]]))
    value.backward()
    assert math.isfinite(float(value.detach()))
    assert pred.grad is not None and bool(torch.isfinite(pred.grad).all())
    assert bool((pred.grad < 0).all())  # the loss pulls a forecast below a count back up


def test_poisson_loss__minimised_by_the_mean_count() -> None:
    # d/dλ Σ (λ - y ln λ) = 0 at λ = mean(y): a constant fitted with it is the sample mean.
    y = torch.tensor([0.0, 0.0, 1.0, 0.0, 3.0, 0.0, 0.0, 1.0])  # mean 0.625, median 0
    loss = make_point_loss("poisson", np.array([0.0]), np.array([1.0]))
    c = torch.tensor([0.2], requires_grad=True)
    opt = torch.optim.SGD([c], lr=0.05)
    for _ in range(2000):
        opt.zero_grad()
        loss(c.expand(8)[:, None], y[:, None]).backward()
        opt.step()
    assert float(c.detach()) == pytest.approx(0.625, abs=1e-3)


def test_poisson_loss__reads_scaled_outputs_through_the_scaler() -> None:
    mu, sigma = np.array([1.0, 0.2]), np.array([2.0, 0.5])
    loss = make_point_loss("poisson", mu, sigma)
    pred = torch.tensor([[[0.5, 1.6]]])  # counts 1 + 2 * 0.5 = 2 ; 0.2 + 0.5 * 1.6 = 1
    target = torch.tensor([[[1.0, -0.4]]])  # counts 3 ; 0
    expected = (2 - 3 * math.log(2) + math.log(6)) + 1.0
    assert float(loss(pred, target, reduction="sum")) == pytest.approx(expected, rel=1e-5)


def test_make_point_loss__mae_and_mse_are_torch_losses_and_others_are_refused() -> None:
    a, b = torch.tensor([1.0, 3.0]), torch.tensor([2.0, 1.0])
    zeros, ones = np.zeros(1), np.ones(1)
    assert float(make_point_loss("mae", zeros, ones)(a, b)) == pytest.approx(1.5)
    assert float(make_point_loss("mse", zeros, ones)(a, b)) == pytest.approx(2.5)
    with pytest.raises(ValueError, match="loss must be one of mae, mse, poisson"):
        make_point_loss("huber", zeros, ones)


def test_train_config__accepts_the_point_losses_and_names_them_when_refusing() -> None:
    assert {TrainConfig(loss=kind).loss for kind in POINT_LOSSES} == set(POINT_LOSSES)
    with pytest.raises(ValueError, match="mae, mse, poisson"):
        TrainConfig(loss="huber")


def test_command_losses__are_the_trainers() -> None:
    assert TRAIN_LOSSES == POINT_LOSSES
