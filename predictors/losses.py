"""The point losses a learned predictor trains its mean with (``TrainConfig.loss``).

* ``mae``: L1 on the scaled counts, the paper's. It fits the conditional **median**, which is 0
  on a sector with 0.2 tasks per frame: right for Table II's WMAPE, wrong for a decision.
* ``mse``: squared error on the scaled counts. It fits the conditional **mean** (the default
  for pre-scheduling, which acts on expected counts).
* ``poisson``: the Poisson negative log-likelihood of the counts on their own scale,
  ``lambda - y log lambda + log y!`` with ``lambda`` the forecast rate. It fits the mean too,
  and weighs an error by the count's own noise (``Var = lambda``), where MSE on per-sector
  z-scores weighs a sparse sector's error by ``1 / std^2`` of its history.

The model's output is a z-score (``(count - mean) / std`` per sector); the Poisson loss maps it
back with the scaler. Its rate is the count itself above ``RATE_FLOOR`` and a tail below that
tends to 0, so it is positive, continuous with a continuous slope, and never has a dead zone: the
forecast (the count clipped at 0, as for every loss) differs from the rate the loss saw by less
than ``RATE_FLOOR``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from predictors.train_config import POINT_LOSSES

__all__ = [
    "POINT_LOSSES",
    "RATE_FLOOR",
    "PointLoss",
    "make_point_loss",
    "poisson_nll",
    "poisson_rate",
]

RATE_FLOOR = 1e-3  # counts per frame; below it the rate is a tail tending to 0

PointLoss = Callable[..., torch.Tensor]  # (prediction, target, reduction="mean") -> loss


def poisson_rate(
    counts: torch.Tensor, floor: float = RATE_FLOOR
) -> tuple[torch.Tensor, torch.Tensor]:
    """A positive rate from forecast counts, and its log: ``c`` for ``c >= floor``, else
    ``floor^2 / (2 floor - c)`` (value and slope continuous at ``floor``; it tends to 0 as
    ``c`` falls, so the rate is never 0 and its log never underflows)."""
    tail = floor * floor / (2.0 * floor - torch.clamp(counts, max=floor))
    above = counts >= floor
    rate = torch.where(above, counts, tail)
    log_rate = torch.where(
        above,
        torch.log(torch.clamp(counts, min=floor)),
        2.0 * math.log(floor) - torch.log(2.0 * floor - torch.clamp(counts, max=floor)),
    )
    return rate, log_rate


def poisson_nll(
    rate: torch.Tensor, log_rate: torch.Tensor, counts: torch.Tensor, reduction: str = "mean"
) -> torch.Tensor:
    """``rate - counts * log_rate + lgamma(counts + 1)``, elementwise then reduced.

    ``counts`` are the observed counts (non-negative; a count recovered from a z-score may be
    a rounding error below 0, clamped to 0). ``reduction`` is ``"mean"``, ``"sum"`` or
    ``"none"``.
    """
    y = torch.clamp(counts, min=0.0)
    loss = rate - y * log_rate + torch.lgamma(y + 1.0)
    if reduction == "mean":
        return loss.mean()
    if reduction == "sum":
        return loss.sum()
    if reduction == "none":
        return loss
    raise ValueError(f"reduction must be 'mean', 'sum' or 'none', got {reduction!r}")


def make_point_loss(kind: str, count_mean: np.ndarray, count_std: np.ndarray) -> PointLoss:
    """The loss ``kind`` on a model's scaled output and scaled targets ``(batch, H, N)``.

    Args:
        kind: One of :data:`POINT_LOSSES`.
        count_mean: The scaler's count mean per sector (Poisson only). # (N,)
        count_std: The scaler's count std per sector, ``> 0`` (Poisson only). # (N,)

    Raises:
        ValueError: An unknown ``kind``.
    """
    if kind == "mae":
        return nn.functional.l1_loss
    if kind == "mse":
        return nn.functional.mse_loss
    if kind != "poisson":
        raise ValueError(f"loss must be one of {', '.join(POINT_LOSSES)}; got {kind!r}")
    mu = torch.as_tensor(np.asarray(count_mean, dtype=np.float32))
    sigma = torch.as_tensor(np.asarray(count_std, dtype=np.float32))

    def loss(
        prediction: torch.Tensor, target: torch.Tensor, reduction: str = "mean"
    ) -> torch.Tensor:
        m, s = mu.to(prediction.device), sigma.to(prediction.device)
        rate, log_rate = poisson_rate(prediction * s + m)
        return poisson_nll(rate, log_rate, target * s + m, reduction=reduction)

    return loss
