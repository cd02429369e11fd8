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


def test_run_policy__hybrid_km_with_the_flow_oracle_is_a_named_privileged_bound() -> None:
    """``--predictor flow-oracle`` needs no fitting: hybrid-km forecasts from the scenario's
    wave flow, its record names the predictor and says it is privileged, and the same seed
    gives the same episode."""
    from benchmarks.runs import run_policy

    kwargs = {"tasks": 200, "window_h": 0.25, "horizon": 10}
    first = run_policy("small", "hybrid-km", 4, predictor="flow-oracle", **kwargs)
    again = run_policy("small", "hybrid-km", 4, predictor="flow-oracle", **kwargs)
    assert first["predictor"] == "flow-oracle"
    assert first["predictor_source"].startswith("privileged")
    assert first["tasks_delivered"] == 200
    assert first["mpt_min"] == again["mpt_min"] and first["mtr"] == again["mtr"]
    assert first["prepositioning_share"] > 0  # the forecast moved robots
    # The wiring is hybrid-km built by hand with the scenario's flow oracle as its forecaster.
    import allocators
    from warehouse_env.sim.flow_forecast import FlowOracleForecaster
    from warehouse_env.sim.scenario import preset_scenario

    scenario = preset_scenario("small", seed=4, tasks=200, arrival_window_s=900.0)
    past = scenario.history(7.0)
    by_hand = allocators.make(
        "hybrid-km",
        forecaster=FlowOracleForecaster(scenario, 10),
        past=past.slice_frames(max(0, past.num_frames - 3000), past.num_frames),
        horizon_frames=10,
        pickup_counts=scenario.history_pickups(7.0),
    )
    metrics = scenario.simulator().run(by_hand).metrics
    assert metrics.mpt_min == first["mpt_min"] and metrics.mtr == first["mtr"]
