"""dwell-km's quota rules and calendars, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.sim.dwell_plan import (
    CalendarForecaster,
    DwellConfig,
    calendar_expected,
    calendar_table,
    capped_shares,
    dwell_quotas,
    dwell_quotas_and_shares,
    dwell_shares,
    frame_time,
    held_total,
    poisson_quotas,
    share_margin_targets,
    share_values,
)


def test_capped_shares__floors_then_largest_remainders_to_the_lower_index() -> None:
    # Shares 0.5, 1, 1.5, 2: floors 0, 1, 1, 2 (4 of 5); remainders tie at 0.5 -> sector 0.
    np.testing.assert_array_equal(capped_shares(np.array([1, 2, 3, 4]), 5, 4), [1, 1, 1, 2])


def test_capped_shares__a_share_over_the_cap_is_fixed_and_the_rest_shared_again() -> None:
    # Shares 5, .5, .5 with cap 3: sector 0 fixed at 3, the other 3 shared 1.5, 1.5 -> 2, 1.
    np.testing.assert_array_equal(capped_shares(np.array([10.0, 1.0, 1.0]), 6, 3), [3, 2, 1])


def test_capped_shares__zero_weights_share_evenly_and_a_full_plan_is_capped() -> None:
    np.testing.assert_array_equal(capped_shares(np.zeros(3), 4, 4), [2, 1, 1])
    np.testing.assert_array_equal(capped_shares(np.array([1.0, 0.0, 5.0]), 99, 2), [2, 2, 2])
    np.testing.assert_array_equal(capped_shares(np.array([1.0, 2.0]), 0, 2), [0, 0])
    with pytest.raises(ValueError, match="finite and >= 0"):
        capped_shares(np.array([1.0, -1.0]), 2, 2)
    with pytest.raises(ValueError, match="finite and >= 0"):
        capped_shares(np.array([1.0, np.nan]), 2, 2)


def test_poisson_quotas__hold_the_most_likely_arrivals() -> None:
    # P(N >= k): mean 0.5 -> .3935, .0902; mean 3 -> .9502, .8009, .5768, .3528.
    np.testing.assert_array_equal(poisson_quotas(np.array([0.5, 3.0]), 3, 4), [0, 3])
    np.testing.assert_array_equal(poisson_quotas(np.array([0.5, 3.0]), 4, 4), [1, 3])
    np.testing.assert_array_equal(poisson_quotas(np.array([0.5, 3.0]), 5, 4), [1, 4])
    np.testing.assert_array_equal(poisson_quotas(np.array([0.5, 3.0]), 6, 4), [2, 4])
    # Equal means: ties go to the lower sector.
    np.testing.assert_array_equal(poisson_quotas(np.array([1.0, 1.0, 1.0]), 2, 2), [1, 1, 0])


@pytest.mark.parametrize(
    ("rule", "expected"),
    [
        ("constant", [2, 2, 2]),
        # D = 6 in proportion to 1, 4, 16: 0.29, 1.14, 4.57 -> cap 4 -> 0.4, 1.6 of 2 -> 0, 2, 4.
        ("proportional", [0, 2, 4]),
        # sqrt: 1, 2, 4 -> 0.86, 1.71, 3.43: floors 0, 1, 3, remainders .86, .71 -> 1, 2, 3.
        ("sqrt", [1, 2, 3]),
    ],
)
def test_dwell_quotas__each_rule(rule: str, expected: list[int]) -> None:
    config = DwellConfig(rule=rule, per_sector=2, fleet_share=None, max_per_sector=4)  # type: ignore[arg-type]
    quota = dwell_quotas(np.array([1.0, 4.0, 16.0]), config, num_robots=30)
    np.testing.assert_array_equal(quota, expected)


def test_dwell_quotas__fleet_share_sets_the_robots_held() -> None:
    # D = round(0.4 * 20) = 8 in proportion to 1, 1, 2: 2, 2, 4.
    config = DwellConfig(rule="proportional", fleet_share=0.4, max_per_sector=4)
    np.testing.assert_array_equal(dwell_quotas(np.array([1.0, 1.0, 2.0]), config, 20), [2, 2, 4])
    assert held_total(config, 3, 20) == 8
    assert held_total(DwellConfig(rule="constant", per_sector=2), 3, 20) == 6
    assert held_total(DwellConfig(rule="sqrt", fleet_share=None, per_sector=1.5), 4, 20) == 6


@pytest.mark.parametrize("rule", ["proportional", "sqrt", "poisson"])
def test_dwell_quotas__sum_to_the_robots_held(rule: str) -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        expected = rng.gamma(0.5, 2.0, size=7)
        per_sector = float(rng.uniform(0.2, 3.0))
        config = DwellConfig(rule=rule, per_sector=per_sector, fleet_share=None, max_per_sector=4)  # type: ignore[arg-type]
        quota = dwell_quotas(expected, config, num_robots=30)
        assert quota.sum() == min(round(per_sector * 7), 28)
        shared = DwellConfig(rule=rule, fleet_share=per_sector / 3.0, max_per_sector=4)  # type: ignore[arg-type]
        assert dwell_quotas(expected, shared, 30).sum() == min(round(per_sector * 10), 28)
        assert quota.min() >= 0 and quota.max() <= 4


def test_dwell_config__is_validated() -> None:
    with pytest.raises(ValueError, match="rule must be one of"):
        DwellConfig(rule="median")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="whole number for the constant rule"):
        DwellConfig(rule="constant", per_sector=1.5)
    with pytest.raises(ValueError, match="per_sector must be a number >= 0"):
        DwellConfig(per_sector=-1)
    with pytest.raises(ValueError, match="max_per_sector must be a positive integer"):
        DwellConfig(max_per_sector=0)
    with pytest.raises(ValueError, match=r"fleet_share must lie in \[0, 1\]"):
        DwellConfig(fleet_share=1.5)
    with pytest.raises(ValueError, match="release_margin must be an integer >= 0"):
        DwellConfig(release_margin=-1)
    with pytest.raises(ValueError, match="calendar must be one of"):
        DwellConfig(calendar="minute")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="share_margin must be a number >= 0"):
        DwellConfig(share_margin=-0.5)
    with pytest.raises(ValueError, match="needs the proportional or sqrt rule"):
        DwellConfig(rule="poisson", share_margin=0.5)


def test_share_values__are_the_unrounded_shares_capped_shares_rounds() -> None:
    # Weights 10, 1, 1 of 6 robots, cap 3: 5, .5, .5 -> sector 0 fixed at 3, then 1.5 and 1.5.
    np.testing.assert_allclose(share_values(np.array([10.0, 1.0, 1.0]), 6, 3), [3.0, 1.5, 1.5])
    np.testing.assert_allclose(share_values(np.array([1.0, 2.0]), 0, 2), [0.0, 0.0])
    # dwell_shares: 0.4 of 10 robots = 4 held in proportion to 1, 3 -> 1, 3; sqrt: to 1, 1.73.
    config = DwellConfig(fleet_share=0.4, share_margin=0.5)
    np.testing.assert_allclose(dwell_shares(np.array([1.0, 3.0]), config, 10), [1.0, 3.0])
    sqrt = DwellConfig(rule="sqrt", fleet_share=0.4)
    root3 = np.sqrt(3.0)
    np.testing.assert_allclose(
        dwell_shares(np.array([1.0, 3.0]), sqrt, 10), [4 / (1 + root3), 4 * root3 / (1 + root3)]
    )
    with pytest.raises(ValueError, match="has no share"):
        dwell_shares(np.array([1.0]), DwellConfig(rule="poisson"), 10)


def test_dwell_quotas_and_shares__round_the_shares_once_as_dwell_quotas_does() -> None:
    # sqrt rule, 4 robots held: shares 4/(1+√3) = 1.46 and 2.54 -> floors 1, 2, the larger
    # remainder (.54) takes the fourth robot: 1, 3.
    config = DwellConfig(rule="sqrt", fleet_share=0.4, share_margin=0.5)
    quota, share = dwell_quotas_and_shares(np.array([1.0, 3.0]), config, 10)
    np.testing.assert_array_equal(quota, [1, 3])
    np.testing.assert_array_equal(quota, dwell_quotas(np.array([1.0, 3.0]), config, 10))
    np.testing.assert_array_equal(share, dwell_shares(np.array([1.0, 3.0]), config, 10))


def test_share_margin_targets__keep_held_robots_up_to_share_plus_margin() -> None:
    # Shares 0.45, 1.6, 0.1, 2.0 with quotas 1, 2, 0, 2; held 1, 3, 1, 2; margin 0.5:
    # floor(0.95) = 0, floor(2.1) = 2, floor(0.6) = 0, floor(2.5) = 2 -> keep 0, 2, 0, 2;
    # the targets are the larger of quota and keep, at most the 3 homes: 1, 2, 0, 2.
    quota, held = np.array([1, 2, 0, 2]), np.array([1, 3, 1, 2])
    share = np.array([0.45, 1.6, 0.1, 2.0])
    np.testing.assert_array_equal(share_margin_targets(quota, share, held, 0.5, 3), [1, 2, 0, 2])
    # Margin 0.9: floor(1.35) = 1, floor(2.5) = 2, floor(1.0) = 1, floor(2.9) = 2 -> the
    # sector of share 0.1 keeps its robot (1.0 exactly: the 1e-9 guard), 0.45 keeps its 1.
    np.testing.assert_array_equal(share_margin_targets(quota, share, held, 0.9, 3), [1, 2, 1, 2])
    # Margin 0 is the quota itself whenever the quota is the rounded share.
    np.testing.assert_array_equal(share_margin_targets(quota, share, held, 0.0, 3), quota)


def day_history() -> TaskFlowDataset:
    """Monday 2024-01-01 00:00, 30-minute frames, one day: sector 0 gets the hour, sector 1
    gets 1 in the first frame of an hour and 3 in the second."""
    hours = np.repeat(np.arange(24.0), 2)
    second = np.tile([1.0, 3.0], 24)
    return TaskFlowDataset(
        name="day",
        counts=np.stack([hours, second], axis=1),
        interval_s=1800.0,
        start_time=np.datetime64("2024-01-01T00:00:00"),
    )


def test_calendar_table__hour_bins_and_the_static_fallback() -> None:
    history = day_history()
    static = calendar_table(history, "static")
    np.testing.assert_allclose(static.table, [[11.5, 2.0]])
    hourly = calendar_table(history, "hour_of_day")
    np.testing.assert_allclose(hourly.table[5], [5.0, 2.0])
    weekly = calendar_table(history, "hour_of_week")
    np.testing.assert_allclose(weekly.table[5], [5.0, 2.0])  # Monday 05:00
    np.testing.assert_allclose(weekly.table[24 + 5], [11.5, 2.0])  # Tuesday: no history
    # The two frames from Tuesday 05:00: hour 5 on the daily calendar.
    tuesday = frame_time(history, 48 + 10)
    np.testing.assert_allclose(hourly.rates(tuesday, 3), [[5.0, 5.0, 6.0], [2.0, 2.0, 2.0]])


def test_calendar_forecaster__forecasts_the_frames_after_the_history() -> None:
    history = day_history()
    forecast = CalendarForecaster(history, "hour_of_day", horizon=4).predict(
        history.slice_frames(0, 10)  # ends at 05:00
    )
    np.testing.assert_allclose(forecast.mean[0], [5.0, 5.0, 6.0, 6.0])
    assert forecast.frame == 10 and (forecast.std == 0).all()


def test_calendar_expected__sums_the_calendar_over_the_window_after_the_past() -> None:
    history = day_history()  # 48 frames: the episode's frame 0 is Tuesday 00:00
    hourly = calendar_table(history, "hour_of_day")
    # Episode frame 10 is Tuesday 05:00: frames at hours 5, 5, 6 give 5 + 5 + 6 and 2 + 2 + 2.
    np.testing.assert_allclose(calendar_expected(hourly, history, 10, 3), [16.0, 6.0])
