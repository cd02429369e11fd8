"""The forecast std's arithmetic: the model-std calibration, its fallback, the MC-dropout passes."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from predictors.neural_uncertainty import mc_dropout_std, std_calibration, unexplained_std


def test_neural_uncertainty__calibration_is_nan_where_the_model_std_is_zero() -> None:
    resid = np.array([[2.0, 3.0], [1.0, 4.0]])  # (N, H)
    model_std = np.zeros((5, 2, 2))  # (W, H, N)
    model_std[:, :, 0] = 0.5  # sector 0: a std on every window
    scale = std_calibration(resid, model_std)
    np.testing.assert_allclose(scale[0], resid[0] / 0.5)
    assert np.isnan(scale[1]).all()  # sector 1: no std on any window
    # Calibrated where finite (its variance averages to rmse²), rmse_val elsewhere.
    own = np.full((2, 2), 0.5)  # (H, N)
    std = unexplained_std(resid.T, scale, own)
    np.testing.assert_allclose(std[:, 0], resid[0])
    np.testing.assert_array_equal(std[:, 1], resid.T[:, 1])
    np.testing.assert_array_equal(unexplained_std(resid.T, None, own), resid.T)  # no calibration


class _Noisy(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.drop = nn.Dropout(0.5)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.drop(x[:, :3, :, 0])  # (B, H = 3, N)


def test_neural_uncertainty__mc_passes_are_seeded_and_leave_rng_and_eval_mode_alone() -> None:
    model = _Noisy().eval()
    x = torch.ones(1, 4, 2, 1)
    torch.manual_seed(7)
    before = torch.rand(3)
    torch.manual_seed(7)
    with torch.no_grad():
        first = mc_dropout_std(model, x, 8, np.array([1.0, 2.0], dtype=np.float32))
        second = mc_dropout_std(model, x, 8, np.array([1.0, 2.0], dtype=np.float32))
    np.testing.assert_array_equal(first, second)  # seeded: the same spread every time
    assert first.shape == (3, 2) and (first > 0).any()
    assert torch.equal(torch.rand(3), before)  # the caller's RNG is as it was
    assert not model.drop.training
