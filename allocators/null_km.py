"""``null-km``: Hybrid-KM with a forecast of no task anywhere (DESIGN 6, the foresight control).

It re-matches every step as Hybrid-KM does, with the same costs and rules, but never
pre-positions: every gain of a forecaster over it is foresight, not matching.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from allocators.hybrid_km import HybridKMAllocator
from allocators.registry import register
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.types import Forecast


class ZeroForecaster:
    """Forecasts no task anywhere: Hybrid-KM with it is ``null-km`` (re-matching, no foresight)."""

    name = "zero"

    def __init__(self, horizon: int = 64) -> None:
        self.horizon = horizon

    def predict(self, history: TaskFlowDataset) -> Forecast:
        zeros = np.zeros((history.num_sectors, self.horizon))
        return Forecast(zeros, zeros, frame=history.num_frames, frame_s=history.interval_s)


def _make_null(**kwargs: Any) -> HybridKMAllocator:
    kwargs.pop("forecaster", None)
    kwargs.pop("past", None)
    policy = HybridKMAllocator(forecaster=ZeroForecaster(), **kwargs)
    policy.name = "null-km"
    return policy


register("null-km", _make_null)
