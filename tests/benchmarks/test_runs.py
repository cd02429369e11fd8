"""benchmarks.runs: how a policy's predictor is fitted on a scenario's past."""

from __future__ import annotations

import pytest

from benchmarks.runs import fitted_predictor
from warehouse_env.sim.scenario import preset_scenario


@pytest.mark.parametrize("loss", ["mse", "mae"])
def test_fitted_predictor__learned_model_trains_with_the_loss_asked(loss: str) -> None:
    past = preset_scenario("small", seed=0, tasks=200, arrival_window_s=900.0).history(0.5)
    model, source = fitted_predictor("stgcn", past, 10, train_epochs=1, train_loss=loss)
    assert model.train_config.loss == loss
    assert source == f"fitted on 0.5 days of the scenario's past ({loss} loss)"


def test_fitted_predictor__defaults_to_a_mean_consistent_loss() -> None:
    past = preset_scenario("small", seed=0, tasks=200, arrival_window_s=900.0).history(0.5)
    model, _ = fitted_predictor("stgcn", past, 10, train_epochs=1)
    assert model.train_config.loss == "mse"
    statistical, source = fitted_predictor("historical-average", past, 10)
    assert statistical.name == "historical-average"
    assert source == "fitted on 0.5 days of the scenario's past"  # no loss to speak of
