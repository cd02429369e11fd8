"""A predictor trained for pre-scheduling forecasts a mean: its level on held-out flow is right.

Pre-scheduling acts on the expected count. MSE is minimised by the conditional mean; MAE by the
median, which for sparse counts (most frames 0 or 1) lies below the mean. So an MSE-trained
model's mean forecast over a held-out part of a wave flow matches the mean truth, and an
MAE-trained one's falls short.
"""

from __future__ import annotations

import numpy as np
import pytest

import predictors
from predictors.base import forecast_split
from warehouse_env.flow.profiles import generate_dataset


@pytest.fixture(scope="module")
def flow():  # type: ignore[no-untyped-def]
    # Ten days from a Monday: the held-out part is the last tenth, Wednesday, a whole day.
    return generate_dataset("synthetic-bb", days=10.0, seed=0)


_LEVELS: dict[str, float] = {}


def _level(flow, loss: str) -> float:  # type: ignore[no-untyped-def]
    if loss not in _LEVELS:
        _LEVELS[loss] = _fit_level(flow, loss)
    return _LEVELS[loss]


def _fit_level(flow, loss: str) -> float:  # type: ignore[no-untyped-def]
    # Six epochs of 2,000 windows: about a minute on one core (three of 1,000 leave the model
    # short of the level, 0.84).
    model = predictors.make(
        "stgcn", epochs=6, max_windows=2000, loss=loss, seed=0, progress=False, mc_samples=0
    )
    model.fit(flow)
    _, y_true, y_pred = forecast_split(model, flow, "test", max_windows=400)
    return float(y_pred.mean() / y_true.mean())


@pytest.mark.slow
def test_mse_predictor__mean_level_on_held_out_flow_is_within_10_percent(flow) -> None:  # type: ignore[no-untyped-def]
    assert abs(_level(flow, "mse") - 1.0) <= 0.10


@pytest.mark.slow
def test_mae_predictor__forecasts_below_the_mean_of_sparse_counts(flow) -> None:  # type: ignore[no-untyped-def]
    counts = np.asarray(flow.counts)
    assert np.median(counts) < counts.mean()  # sparse: the median is below the mean
    assert _level(flow, "mae") < _level(flow, "mse")  # measured 0.87 against 0.98


@pytest.mark.slow
def test_poisson_predictor__mean_level_on_held_out_flow_is_within_10_percent(flow) -> None:  # type: ignore[no-untyped-def]
    assert abs(_level(flow, "poisson") - 1.0) <= 0.10
