"""Forecasts of a whole episode in one batched pass, served frame by frame.

Hybrid-KM asks its forecaster once per 30 s frame, with the task flow published so far. The
published flow of an episode does not depend on the allocation (publish times are fixed by the
task set), so every history the allocator will pass is a prefix of one data set: the past plus the
episode's per-frame counts. :class:`PrecomputedForecaster` computes the forecasts at all those
frames in one :meth:`~predictors.base.Predictor.forecasts_at` call (batched forward passes
instead of one per frame) on first use and answers ``predict(history)`` by lookup.

Each forecast still sees only its own past: the forecast at frame ``f`` is computed from frames
before ``f`` and equals ``predict(history)`` on that prefix (tested). A ``history`` that is not a
prefix of the data set (its last frames differ, or it is longer) is forecast directly.
"""

from __future__ import annotations

import numpy as np

from predictors.base import Predictor
from warehouse_env.datasets import TaskFlowDataset
from warehouse_env.types import Forecast

CHECKED_FRAMES = 64  # trailing frames compared before a lookup


class PrecomputedForecaster:
    """``predict(history)`` by lookup in forecasts made in one pass (module docstring).

    Args:
        predictor: A fitted predictor.
        dataset: The data set every expected history is a prefix of.
        first_frame: The first history length that will be asked for (earlier ones are
            forecast directly if asked).
    """

    def __init__(self, predictor: Predictor, dataset: TaskFlowDataset, first_frame: int) -> None:
        if not 0 <= first_frame <= dataset.num_frames:
            raise ValueError(
                f"first_frame {first_frame} lies outside the data set's 0..{dataset.num_frames}"
            )
        self.predictor = predictor
        self.dataset = dataset
        self.first_frame = int(first_frame)
        self.name = getattr(predictor, "name", type(predictor).__name__)
        self.horizon = predictor.horizon
        self._mean: np.ndarray | None = None  # (F, N, H)
        self._std: np.ndarray | None = None
        self.lookups = 0
        self.direct = 0

    def _compute(self) -> None:
        frames = np.arange(self.first_frame, self.dataset.num_frames + 1)
        self._mean, self._std = self.predictor.forecasts_at(self.dataset, frames)

    def _is_prefix(self, history: TaskFlowDataset) -> bool:
        n = history.num_frames
        if n < self.first_frame or n > self.dataset.num_frames:
            return False
        if history.num_sectors != self.dataset.num_sectors:
            return False
        k = min(n, CHECKED_FRAMES)
        return bool(np.array_equal(history.counts[n - k : n], self.dataset.counts[n - k : n]))

    def predict(self, history: TaskFlowDataset) -> Forecast:
        """The forecast after ``history`` (by lookup when it is a prefix of the data set)."""
        if not self._is_prefix(history):
            self.direct += 1
            return self.predictor.predict(history)
        if self._mean is None:
            self._compute()
        assert self._mean is not None and self._std is not None
        i = history.num_frames - self.first_frame
        self.lookups += 1
        return Forecast(
            self._mean[i], self._std[i], frame=history.num_frames, frame_s=history.interval_s
        )
