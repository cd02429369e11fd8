"""Hybrid-KM's prediction rounds: the forecast asked once a frame and what the round fixes.

Whenever a new frame starts, Hybrid-KM asks its forecaster for the expected tasks per sector over
the next ``horizon_frames`` frames (:func:`round_forecast`), giving it the task-flow history up
to now (:func:`forecast_history`: the pre-episode past, then the episode's complete frames);
``oracle-km`` reads the true future counts instead. The round then fixes, per sector, the
expected counts, the uncertainty cost ``u`` and the spread ``sqrt(sum_h std^2)``
(:func:`round_terms`), kept in a :class:`PredictionRound` until the next frame. It is separate
from :mod:`allocators.hybrid_km` (the policy's matching and assignments) because it is the
forecast side of the policy: how a forecaster is called, checked and read, whatever the
matching does with it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from allocators.hybrid_config import HybridKMConfig
from allocators.hybrid_terms import confidence_term, entropy_score, uncertainty_cost
from allocators.slots import Slots
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.sim.allocation import AllocationView
from warehouse_env.types import Forecast

__all__ = ["Forecaster", "PredictionRound", "forecast_history", "round_forecast", "round_terms"]


class Forecaster(Protocol):
    """Anything that forecasts the task flow: ``predict(history) -> Forecast``."""

    def predict(self, history: TaskFlowDataset) -> Forecast: ...


@dataclass
class PredictionRound:
    """What the current prediction round knows.

    Attributes:
        frame: The frame the round started at (-1 before the first).
        mean: Expected tasks per sector and frame of the horizon. # (λ, H)
        u: Uncertainty cost per sector. # (λ,)
        spread: ``sqrt(sum_h std^2)`` per sector. # (λ,)
        slots: The round's slots when they are fixed for it (v0, ``slot_timing=False``).
        new: Whether no matching has run in this round yet.
    """

    frame: int = -1
    mean: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (λ, H)
    u: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (λ,)
    spread: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (λ,) sqrt(sum_h std^2)
    slots: Slots = field(default_factory=Slots.empty)  # v0: fixed for the round
    new: bool = False


def forecast_history(view: AllocationView, past: TaskFlowDataset | None) -> TaskFlowDataset:
    """The history handed to the forecaster: ``past`` (if any), then the episode's complete
    frames."""
    frames = int(np.floor(view.now_s / view.frame_s))
    episode = view.history(frames)
    if past is not None:
        return past.extended(episode)
    return TaskFlowDataset(name="episode", counts=episode, interval_s=view.frame_s)


def round_forecast(
    view: AllocationView,
    forecaster: Forecaster | None,
    past: TaskFlowDataset | None,
    *,
    oracle: bool,
    horizon_frames: int,
    num_sectors: int,
) -> Forecast:
    """The forecast of a new round: the true future counts (``oracle``) or the forecaster's.

    Raises:
        ValueError: The forecaster's forecast has another number of sectors, or fewer than
            ``horizon_frames`` frames.
    """
    h = horizon_frames
    if oracle:
        future = view.future_counts(h).T.astype(np.float64)
        return Forecast(future, np.zeros_like(future), frame=0, frame_s=view.frame_s)
    assert forecaster is not None
    forecast = forecaster.predict(forecast_history(view, past))
    if forecast.num_sectors != num_sectors or forecast.horizon_frames < h:
        name = getattr(forecaster, "name", type(forecaster).__name__)
        raise ValueError(
            f"forecaster {name} returned shape {forecast.mean.shape}; hybrid-km needs "
            f"({num_sectors}, >= {h})"
        )
    return forecast


def round_terms(
    forecast: Forecast, view: AllocationView, config: HybridKMConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The per-sector terms a round fixes from its forecast.

    Returns:
        ``mean`` # (λ, H), the uncertainty cost ``u`` # (λ,) and the spread ``sqrt(sum_h
        std^2)`` # (λ,), over the first ``horizon_frames`` frames of the forecast.
    """
    cfg = config
    # Own C-ordered copies: the sums below then do not depend on how the forecaster laid
    # out its arrays (a batched forecast and a per-frame one give the same decisions).
    mean = np.ascontiguousarray(forecast.mean[:, : cfg.horizon_frames])
    std = np.ascontiguousarray(forecast.std[:, : cfg.horizon_frames])
    con = confidence_term(mean, std)
    ens = entropy_score(view.history(cfg.entropy_frames))
    return mean, uncertainty_cost(con, ens, cfg.mu), np.sqrt((std**2).sum(axis=1))
