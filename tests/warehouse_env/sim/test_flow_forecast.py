"""The scenario's flow oracle: hybrid-km's privileged forecaster, the ceiling of a forecast."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.sim.flow_forecast import FlowOracleForecaster
from warehouse_env.sim.scenario import preset_scenario

SMALL = {"tasks": 300, "arrival_window_s": 900.0}


def test_flow_oracle_forecaster__is_the_wave_flows_oracle_at_the_frame_after_the_history() -> None:
    scenario = preset_scenario("small", seed=1, **SMALL)
    past = scenario.history(1.0)
    episode = np.zeros((7, past.num_sectors), dtype=np.float32)  # 7 frames of the episode seen
    forecast = FlowOracleForecaster(scenario, 4).predict(past.extended(episode))
    origin = scenario.config.start_frame + 7  # the history ends where the episode starts
    mean, std = scenario.flow.oracle_forecast(np.array([origin]), 4, scenario.flow_scale)
    keep = scenario.flow_keep
    assert 0 < keep <= 1
    np.testing.assert_allclose(forecast.mean, keep * mean[0].T)
    # a thinned count: variance k^2 s^2 + k (1 - k) m
    np.testing.assert_allclose(
        forecast.std, np.sqrt(keep**2 * std[0].T ** 2 + keep * (1 - keep) * mean[0].T)
    )
    assert forecast.mean.shape == (past.num_sectors, 4)
    assert forecast.frame == past.num_frames + 7


def test_flow_oracle_forecaster__same_forecast_whatever_was_asked_before() -> None:
    """Forecasts are computed in blocks of origins and cached: asking in any order gives the
    same numbers as asking alone."""
    scenario = preset_scenario("small", seed=2, **SMALL)
    past = scenario.history(0.5)
    lam = past.num_sectors
    alone = FlowOracleForecaster(scenario, 3).predict(past.extended(np.zeros((40, lam))))
    warm = FlowOracleForecaster(scenario, 3)
    for frames in (0, 5, 300, 40):
        got = warm.predict(past.extended(np.zeros((frames, lam))))
    np.testing.assert_array_equal(got.mean, alone.mean)
    np.testing.assert_array_equal(got.std, alone.std)


def test_flow_oracle_forecaster__knows_a_wave_in_progress_better_than_the_calendar() -> None:
    """Its point: over the episode its forecast of the next frame tracks the counts closer than
    the flow's expectation alone (what a calendar could know)."""
    scenario = preset_scenario("small", seed=3)
    past = scenario.history(1.0)
    lam = past.num_sectors
    frame_s = scenario.config.frame_s
    counts = np.zeros((scenario.config.window_frames, lam))
    tasks = scenario.tasks
    np.add.at(counts, (np.floor(tasks.publish_s / frame_s).astype(int), tasks.sector), 1)
    oracle = FlowOracleForecaster(scenario, 1)
    errors = []
    for f in range(counts.shape[0] - 1):
        forecast = oracle.predict(past.extended(counts[:f]))
        errors.append(np.abs(forecast.mean[:, 0] - counts[f]).sum())
    calendar = counts.mean(axis=0)  # the episode's own mean rate, known in hindsight
    calendar_error = np.abs(calendar[None, :] - counts[:-1]).sum(axis=1)
    assert np.mean(errors) < 0.9 * np.mean(calendar_error)


def test_flow_oracle_forecaster__refuses_a_poisson_scenario_and_a_foreign_history() -> None:
    with pytest.raises(ValueError, match="Poisson flow"):
        FlowOracleForecaster(preset_scenario("small", seed=0, flow="poisson", **SMALL), 3)
    scenario = preset_scenario("small", seed=0, **SMALL)
    with pytest.raises(ValueError, match="horizon_frames"):
        FlowOracleForecaster(scenario, 0)
    foreign = TaskFlowDataset(
        name="elsewhere",
        counts=np.zeros((5, 6), dtype=np.float32),
        interval_s=30.0,
        start_time="1999-01-01T00:00:07",
    )
    with pytest.raises(ValueError, match="not this scenario's past"):
        FlowOracleForecaster(scenario, 3).predict(foreign)
    # The episode's frames alone date from the calendar's start: a forecast made there would
    # be of Monday 00:00, not of the episode.
    episode_only = TaskFlowDataset(name="episode", counts=np.zeros((5, 6)), interval_s=30.0)
    with pytest.raises(ValueError, match="before the episode's first frame"):
        FlowOracleForecaster(scenario, 3).predict(episode_only)
    other_frames = TaskFlowDataset(name="x", counts=np.zeros((5, 6)), interval_s=60.0)
    with pytest.raises(ValueError, match=r"60\.0 s"):
        FlowOracleForecaster(scenario, 3).predict(other_frames)
