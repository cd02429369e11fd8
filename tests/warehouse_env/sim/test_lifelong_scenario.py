"""The lifelong scenario of Table IV: days of flow, its busiest hour at the calibrated load."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse_env.sim.scenario import lifelong_scenario, preset_scenario
from warehouse_env.world.layouts import preset
from warehouse_env.world.warehouse import Warehouse


@pytest.fixture(scope="module")
def small() -> Warehouse:
    return Warehouse.from_preset("small")


def test_lifelong_scenario__busiest_hour_carries_the_calibrated_rate(small: Warehouse) -> None:
    # The Poisson flow: its busiest hour of the week is in the first day at seed 0.
    scenario = lifelong_scenario("small", 1.0, seed=0, warehouse=small, flow="poisson")
    spec = preset("small")
    assert scenario.config.start_hour == 0.0 and scenario.config.arrival_window_s == 86400.0
    publish = scenario.tasks.publish_s
    per_hour = np.bincount((publish // 3600).astype(int), minlength=24)
    calibrated = spec.tasks / (spec.arrival_window_s / 3600.0)  # 6398 / 4.5 = 1421.8 per hour
    # The busiest hour matches it up to multinomial noise (sd about sqrt(1422) = 38).
    assert abs(per_hour.max() - calibrated) < 0.06 * calibrated
    # Daily period: the night is far quieter than the busiest hour.
    assert per_hour[2:5].mean() < 0.25 * per_hour.max()
    # Same flow model as the preset scenario of that seed (so the same history generator).
    base = preset_scenario("small", seed=0, warehouse=small, flow="poisson")
    np.testing.assert_array_equal(scenario.flow.intensity(0, 100), base.flow.intensity(0, 100))
    assert scenario.history(1.0).num_frames == 2880


def test_lifelong_scenario__wave_flow_puts_the_weeks_busiest_regular_hour_at_the_rate(
    small: Warehouse,
) -> None:
    scenario = lifelong_scenario("small", 1.0, seed=1, warehouse=small)
    calibrated = preset("small").tasks / 4.5  # tasks per hour of the saturated window
    flow, config = scenario.flow, scenario.config
    volume = flow.intensity(config.start_frame, config.window_frames).sum()
    week = flow.intensity(config.start_frame, 7 * 2880, bursts=False).sum(axis=1)  # type: ignore[call-arg]
    peak_hour = week.reshape(7 * 24, 120).sum(axis=1).max()
    # Bursts are anomalies: the regular flow's busiest hour of the week sets the rate.
    assert config.tasks / volume * peak_hour == pytest.approx(calibrated, rel=0.01)
    # The realised hours follow the day's expected shape up to the waves' lumpiness.
    day = flow.intensity(config.start_frame, 2880).sum(axis=1).reshape(24, 120).sum(axis=1)
    expected = config.tasks / volume * day
    publish = scenario.tasks.publish_s
    per_hour = np.bincount((publish // 3600).astype(int), minlength=24)
    busy = expected > 0.5 * expected.max()
    assert np.all(np.abs(per_hour[busy] - expected[busy]) < 0.3 * expected[busy])
    assert per_hour[2:5].mean() < 0.25 * per_hour.max()


def test_lifelong_scenario__same_seed_same_tasks_and_rejects_bad_days(small: Warehouse) -> None:
    a = lifelong_scenario("small", 0.5, seed=3, warehouse=small)
    b = lifelong_scenario("small", 0.5, seed=3, warehouse=small)
    np.testing.assert_array_equal(a.tasks.publish_s, b.tasks.publish_s)
    np.testing.assert_array_equal(a.robot_start, b.robot_start)
    with pytest.raises(ValueError, match="days > 0"):
        lifelong_scenario("small", 0.0, warehouse=small)


def test_lifelong_scenario__the_same_hours_get_the_same_rate_whatever_the_length(
    small: Warehouse,
) -> None:
    one = lifelong_scenario("small", 1.0, seed=1, warehouse=small)
    two = lifelong_scenario("small", 2.0, seed=1, warehouse=small)
    first_day = int((two.tasks.publish_s < 86400.0).sum())
    # Two days carry the first day's tasks again (up to multinomial noise) plus the second's.
    assert abs(first_day - one.config.tasks) < 0.03 * one.config.tasks


def test_scenario__history_pickups_match_the_history_counts_per_sector(small: Warehouse) -> None:
    from warehouse_env.sim.scenario import preset_scenario

    scenario = preset_scenario("small", seed=2, warehouse=small)
    pickups = scenario.history_pickups(1.0)
    roadmap = small.roadmap
    assert pickups.shape == (roadmap.num_nodes,)
    assert (pickups[roadmap.role != 1] == 0).all()  # only storage nodes are pickups
    per_sector = np.bincount(roadmap.sector[roadmap.storage_nodes],
                             weights=pickups[roadmap.storage_nodes],
                             minlength=small.sectors.num_sectors)  # fmt: skip
    np.testing.assert_array_equal(per_sector, scenario.history(1.0).counts.sum(axis=0))
    np.testing.assert_array_equal(pickups, scenario.history_pickups(1.0))  # same seed, same draw
