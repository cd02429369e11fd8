"""``flow-oracle``: the privileged reference of what a task flow lets anyone predict.

It reads the generator behind a synthetic data set (its ``source``: the wave-flow realisation,
:class:`warehouse_env.flow.waves.FlowSource`) and forecasts what
:meth:`warehouse_env.flow.waves.WaveFlowModel.oracle_forecast` says: the exact remaining releases
of the waves and bursts that started before the forecast time, and only the expectation of the
waves, bursts and noise still to come. A wave starting at or after the forecast time changes
nothing in its forecast (tested). Like ``oracle-km`` among the allocators it is a reference row,
not a predictor a warehouse could run: a data set read from a file, or a Poisson-flow one, has no
source, and fitting on it is refused with that reason (``warehouse-bench predict`` then skips
it). Its uncertainty is the validation RMSE, as for the statistical baselines.
"""

from __future__ import annotations

import numpy as np

from predictors.baselines import StatisticalPredictor
from warehouse_env.flow.formats import TaskFlowDataset

__all__ = ["FlowOracle"]


class FlowOracle(StatisticalPredictor):
    """Knows the waves in progress, not those to come (see the module docstring)."""

    name = "flow-oracle"

    def _configure(self, dataset: TaskFlowDataset) -> None:
        self._source_of(dataset)

    def _source_of(self, dataset: TaskFlowDataset) -> object:
        source = dataset.source
        if source is None or not hasattr(source, "model"):
            raise ValueError(
                f"flow-oracle reads the wave-flow generator behind a synthetic data set; "
                f"{dataset.name!r} has none (a data set read from a file, or generated with "
                "--flow poisson, does not carry it)"
            )
        return source

    def _means(self, dataset: TaskFlowDataset, frames: np.ndarray) -> np.ndarray:
        source = self._source_of(dataset)
        origins = np.asarray(frames, dtype=np.int64) + source.first_frame  # type: ignore[attr-defined]
        mean, _ = source.model.oracle_forecast(origins, self.horizon, source.scale)  # type: ignore[attr-defined]
        return mean
