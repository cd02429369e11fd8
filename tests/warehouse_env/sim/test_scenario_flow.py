"""Scenarios drawn from the wave-released flow (the default) and from the legacy Poisson one."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse_env.flow.merchants import TaskFlowModel
from warehouse_env.flow.waves import WaveFlowModel
from warehouse_env.sim.scenario import preset_scenario


def _lag1_correlation(counts: np.ndarray) -> float:
    """Mean over sectors of the correlation of a sector's counts with the next frame's."""
    values = [np.corrcoef(c[:-1], c[1:])[0, 1] for c in counts.T if c.std() > 0]
    return float(np.mean(values))


def _episode_counts(scenario) -> np.ndarray:  # type: ignore[no-untyped-def]
    frame = (scenario.tasks.publish_s // scenario.config.frame_s).astype(int)
    lam = scenario.warehouse.sectors.num_sectors
    counts = np.zeros((scenario.config.window_frames, lam))
    np.add.at(counts, (frame, scenario.tasks.sector), 1)
    return counts


def test_scenario__wave_flow_is_the_default_and_keeps_exactly_the_tasks_asked() -> None:
    scenario = preset_scenario("small", seed=3)
    assert isinstance(scenario.flow, WaveFlowModel)
    tasks, config = scenario.tasks, scenario.config
    assert tasks.publish_s.size == config.tasks
    assert np.all(np.diff(tasks.publish_s) >= 0)
    assert tasks.publish_s.min() >= 0 and tasks.publish_s.max() < config.arrival_window_s
    assert 0.5 < scenario.flow_keep <= 1.0
    again = preset_scenario("small", seed=3)
    assert np.array_equal(again.tasks.publish_s, tasks.publish_s)
    assert np.array_equal(again.tasks.pickup, tasks.pickup)
    assert np.array_equal(again.tasks.dropoff, tasks.dropoff)


def test_scenario__history_has_the_episodes_rate_and_never_its_frames() -> None:
    scenario = preset_scenario("small", seed=1)
    history = scenario.history(2.0)
    assert history.counts.shape == (5760, scenario.warehouse.sectors.num_sectors)
    per_frame = scenario.config.tasks / scenario.config.window_frames
    # The busiest hours of the week are in the episode (9:00 on a weekday); the past two days
    # hold nights too, so their mean rate is lower but of the same order.
    assert 0.2 * per_frame < history.counts.sum(axis=1).mean() < 1.5 * per_frame
    assert np.array_equal(history.counts, scenario.history(2.0).counts)


def test_scenario__wave_flow_persists_from_frame_to_frame_more_than_poisson() -> None:
    wave = preset_scenario("small", seed=2)
    poisson = preset_scenario("small", seed=2, flow="poisson")
    assert isinstance(poisson.flow, TaskFlowModel)
    assert poisson.tasks.publish_s.size == wave.tasks.publish_s.size
    assert (
        _lag1_correlation(_episode_counts(wave)) > _lag1_correlation(_episode_counts(poisson)) + 0.1
    )


def test_scenario__unknown_flow_names_the_valid_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown task flow 'gauss'; valid: wave, poisson"):
        preset_scenario("small", flow="gauss")  # type: ignore[arg-type]
