"""Forecasts of a whole episode in one batched pass, served frame by frame.

Hybrid-KM asks its forecaster once per 30 s frame, with the task flow published so far. The
published flow of an episode does not depend on the allocation (publish times are fixed by the
task set), so every history the allocator will pass is a prefix of one data set: the past plus the
episode's per-frame counts. :class:`PrecomputedForecaster` computes the forecasts at those
frames with :meth:`~predictors.base.Predictor.forecasts_at` (batched forward passes instead of
one per frame), ``chunk_frames`` frames at a time as the episode reaches them (so an episode that
ends early does not pay for the frames after it), and answers ``predict(history)`` by lookup.

Each forecast still sees only its own past: the forecast at frame ``f`` is computed from frames
before ``f`` and equals ``predict(history)`` on that prefix (tested). A ``history`` that is not a
prefix of the data set (its last frames differ, or it is longer) is forecast directly.
"""

from __future__ import annotations

import numpy as np

from predictors.base import Predictor
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.types import Forecast

CHECKED_FRAMES = 64  # trailing frames compared before a lookup


class PrecomputedForecaster:
    """``predict(history)`` by lookup in forecasts made in batched passes (module docstring).

    Args:
        predictor: A fitted predictor.
        dataset: The data set every expected history is a prefix of.
        first_frame: The first history length that will be asked for (earlier ones are
            forecast directly if asked).
        chunk_frames: Frames forecast per batched pass.
    """

    def __init__(
        self,
        predictor: Predictor,
        dataset: TaskFlowDataset,
        first_frame: int,
        chunk_frames: int = 256,
    ) -> None:
        if not 0 <= first_frame <= dataset.num_frames:
            raise ValueError(
                f"first_frame {first_frame} lies outside the data set's 0..{dataset.num_frames}"
            )
        if chunk_frames < 1:
            raise ValueError(f"chunk_frames must be >= 1; got {chunk_frames}")
        self.chunk_frames = int(chunk_frames)
        self.predictor = predictor
        self.dataset = dataset
        self.first_frame = int(first_frame)
        self.name = getattr(predictor, "name", type(predictor).__name__)
        self.horizon = predictor.horizon
        total = self.dataset.num_frames + 1 - self.first_frame
        shape = (total, self.dataset.num_sectors, self.horizon)
        self._mean = np.zeros(shape)  # (F, N, H)
        self._std = np.zeros(shape)
        self._done = np.zeros(total, dtype=bool)  # (F,)
        self.lookups = 0
        self.direct = 0
        self.passes = 0

    def _compute(self, i: int) -> None:
        """Forecasts the chunk of frames starting at index ``i``."""
        stop = min(i + self.chunk_frames, self._done.size)
        frames = self.first_frame + np.arange(i, stop)
        mean, std = self.predictor.forecasts_at(self.dataset, frames)
        self._mean[i:stop], self._std[i:stop] = mean, std
        self._done[i:stop] = True
        self.passes += 1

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
        i = history.num_frames - self.first_frame
        if not self._done[i]:
            self._compute(i)
        self.lookups += 1
        return Forecast(
            self._mean[i], self._std[i], frame=history.num_frames, frame_s=history.interval_s
        )
