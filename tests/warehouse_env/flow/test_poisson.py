"""Tests of the legacy Poisson task-flow generator (warehouse_env.flow.poisson, --flow poisson)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from warehouse_env.flow import profiles as flowprofiles
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.flow.poisson import FRAME_S, TaskFlowConfig, TaskFlowModel
from warehouse_env.flow.poisson import POISSON_PROFILES as PROFILES


def generate_dataset(name: str, days: float = 60.0, seed: int = 0) -> TaskFlowDataset:
    """The profile's data set from the Poisson generator (what --flow poisson generates)."""
    return flowprofiles.generate_dataset(name, days=days, seed=seed, flow="poisson")


def profile(name: str) -> TaskFlowConfig:
    flowprofiles.profile(name)  # the same names, and the same error for an unknown one
    return PROFILES[name]


FRAMES_PER_DAY = 2880

# Measured for seed 0 over 14 days (see the profile comments in poissonflow.py).
MEASURED_ZERO_SHARE = {"synthetic-tg": 0.688, "synthetic-ja": 0.832, "synthetic-bb": 0.529}
MEASURED_MEAN = {"synthetic-tg": 0.501, "synthetic-ja": 0.299, "synthetic-bb": 0.754}


@pytest.fixture(scope="module")
def two_weeks() -> dict[str, TaskFlowDataset]:
    return {name: generate_dataset(name, days=14, seed=0) for name in PROFILES}


def _quiet(**overrides: object) -> TaskFlowConfig:
    """A small config without bursts or noise, for checking one mechanism at a time."""
    base: dict[str, object] = {"num_sectors": 4, "bursts_per_day": 0.0, "noise_share": 0.0}
    base.update(overrides)
    return TaskFlowConfig(**base)  # type: ignore[arg-type]


def test_taskflow__frame_s_constant_is_30_seconds() -> None:
    assert FRAME_S == 30.0
    assert TaskFlowConfig(num_sectors=3).frame_s == 30.0


def test_taskflow__same_seed_gives_identical_counts() -> None:
    a = generate_dataset("synthetic-ja", days=2, seed=7)
    b = generate_dataset("synthetic-ja", days=2, seed=7)
    assert np.array_equal(a.counts, b.counts)
    assert a.counts.sum() > 0


def test_taskflow__different_seed_gives_different_counts() -> None:
    a = generate_dataset("synthetic-ja", days=2, seed=7)
    b = generate_dataset("synthetic-ja", days=2, seed=8)
    assert not np.array_equal(a.counts, b.counts)


def test_taskflow__model_from_same_seed_is_identical_and_from_seedsequence_too() -> None:
    cfg = profile("synthetic-tg")
    a = TaskFlowModel.from_seed(cfg, 3)
    b = TaskFlowModel.from_seed(cfg, np.random.SeedSequence(3))
    c = TaskFlowModel.from_seed(cfg, 4)
    assert np.array_equal(a.intensity(0, 5000), b.intensity(0, 5000))
    assert not np.array_equal(a.intensity(0, 5000), c.intensity(0, 5000))


def test_taskflow__intensity_same_frame_same_value_in_any_range() -> None:
    model = TaskFlowModel.from_seed(profile("synthetic-bb"), 1)
    assert np.array_equal(model.intensity(0, 200)[100:], model.intensity(100, 100))
    # Across a day boundary, where bursts of the previous day may spill over.
    whole = model.intensity(0, 3 * FRAMES_PER_DAY)
    part = model.intensity(FRAMES_PER_DAY - 50, FRAMES_PER_DAY + 100)
    assert np.array_equal(whole[FRAMES_PER_DAY - 50 : 2 * FRAMES_PER_DAY + 50], part)
    assert np.array_equal(model.intensity(2 * FRAMES_PER_DAY + 7, 1)[0], whole[5767])


def test_taskflow__intensity_is_finite_nonnegative_float64_with_shape() -> None:
    model = TaskFlowModel.from_seed(profile("synthetic-tg"), 0)
    lam = model.intensity(123, 4000)
    assert lam.shape == (4000, 24)
    assert lam.dtype == np.float64
    assert np.all(np.isfinite(lam))
    assert lam.min() >= 0.0
    assert model.intensity(5, 0).shape == (0, 24)


def test_taskflow__regular_intensity_has_weekly_mean_rate() -> None:
    cfg = _quiet(mean_rate=0.4, noise_share=0.1)
    lam = TaskFlowModel.from_seed(cfg, 2).intensity(0, 7 * FRAMES_PER_DAY)
    assert lam.mean() == pytest.approx(0.4, rel=1e-3)


def test_taskflow__mean_rate_includes_bursts() -> None:
    cfg = TaskFlowConfig(num_sectors=4, mean_rate=0.5, bursts_per_day=4.0, burst_size=200.0)
    assert cfg.burst_rate == pytest.approx(4 * 200 / (2880 * 4))
    means = [TaskFlowModel.from_seed(cfg, s).intensity(0, 14 * 2880).mean() for s in range(4)]
    assert np.mean(means) == pytest.approx(0.5, rel=0.08)


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_taskflow__profile_is_sparse_in_measured_band(
    name: str, two_weeks: dict[str, TaskFlowDataset]
) -> None:
    counts = two_weeks[name].counts
    zero_share = float(np.mean(counts == 0))
    assert 0.5 <= zero_share <= 0.9
    assert abs(zero_share - MEASURED_ZERO_SHARE[name]) <= 0.05
    assert abs(float(counts.mean()) - MEASURED_MEAN[name]) <= 0.05
    assert 0.2 <= counts.mean() <= 1.0


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_taskflow__mean_count_matches_profile_mean_rate(
    name: str, two_weeks: dict[str, TaskFlowDataset]
) -> None:
    assert two_weeks[name].counts.mean() == pytest.approx(PROFILES[name].mean_rate, rel=0.08)


def test_taskflow__profiles_differ_like_three_factories() -> None:
    tg, ja, bb = (profile(n) for n in ("synthetic-tg", "synthetic-ja", "synthetic-bb"))
    assert (tg.num_sectors, ja.num_sectors, bb.num_sectors) == (24, 12, 6)
    assert len({tg.num_merchants, ja.num_merchants, bb.num_merchants}) == 3
    assert len({tg.mean_rate, ja.mean_rate, bb.mean_rate}) == 3
    assert len({tg.bursts_per_day, ja.bursts_per_day, bb.bursts_per_day}) == 3
    assert len({tg.wave_period_min, ja.wave_period_min, bb.wave_period_min}) == 3


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_taskflow__daily_period_beats_half_day(
    name: str, two_weeks: dict[str, TaskFlowDataset]
) -> None:
    total = two_weeks[name].counts.sum(axis=1).astype(np.float64)
    x = total - total.mean()

    def autocorr(lag: int) -> float:
        return float((x[:-lag] * x[lag:]).mean() / x.var())

    assert autocorr(FRAMES_PER_DAY) > 0.3
    assert autocorr(FRAMES_PER_DAY) > autocorr(FRAMES_PER_DAY // 2) + 0.3


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_taskflow__shift_hours_busier_than_night(
    name: str, two_weeks: dict[str, TaskFlowDataset]
) -> None:
    data = two_weeks[name]
    hour = (data.time_of_day() * 24).astype(int)
    per_hour = np.array([data.counts[hour == h].mean() for h in range(24)])
    assert per_hour[8:11].mean() > 2.5 * per_hour[1:4].mean()


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_taskflow__weekend_lower_than_weekdays(
    name: str, two_weeks: dict[str, TaskFlowDataset]
) -> None:
    data = two_weeks[name]
    dow = data.day_of_week()
    assert data.counts[dow < 5].mean() > 1.5 * data.counts[dow >= 5].mean()


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_taskflow__bursts_make_max_far_above_mean(
    name: str, two_weeks: dict[str, TaskFlowDataset]
) -> None:
    counts = two_weeks[name].counts
    assert counts.max() > 25 * counts.mean()


def test_taskflow__bursts_add_to_one_or_two_sectors_over_a_few_frames() -> None:
    cfg = profile("synthetic-tg")
    with_bursts = TaskFlowModel.from_seed(cfg, 5)
    found = [b for day in range(7) for b in with_bursts.bursts(day)]
    assert len(found) >= 7
    for first, length, sectors, per_frame in found:
        assert cfg.burst_frames[0] <= length <= cfg.burst_frames[1]
        assert 1 <= sectors.size <= 2 and sectors.size == per_frame.size
        assert np.all(per_frame > 0)
        assert -FRAMES_PER_DAY <= first < 8 * FRAMES_PER_DAY
    # Without bursts the same seed gives the same merchants; the regular part is scaled down by
    # the burst rate so that mean_rate stays the mean including bursts.
    no_bursts = TaskFlowModel.from_seed(dataclasses.replace(cfg, bursts_per_day=0.0), 5)
    regular = no_bursts.intensity(0, 7 * FRAMES_PER_DAY) * (1 - cfg.burst_rate / cfg.mean_rate)
    excess = with_bursts.intensity(0, 7 * FRAMES_PER_DAY) - regular
    assert np.abs(excess).max() > 1.0
    expected = np.zeros_like(excess)
    for first, length, sectors, per_frame in found:
        lo, hi = max(first, 0), min(first + length, 7 * FRAMES_PER_DAY)
        if lo < hi:
            expected[lo:hi, sectors] += per_frame
    np.testing.assert_allclose(excess, expected, atol=1e-9)


def test_taskflow__order_waves_repeat_with_their_period() -> None:
    cfg = _quiet(num_merchants=1, wave_period_min=(20.0, 20.0), wave_depth=0.8)
    model = TaskFlowModel.from_seed(cfg, 0)
    period_frames = round(float(model.wave_period_s[0]) / cfg.frame_s)
    assert period_frames == 40
    # Ten o'clock to half past one on the Monday: inside a shift, away from its edges.
    x = model.intensity(1200, 420).sum(axis=1)
    x = x - x.mean()

    def autocorr(lag: int) -> float:
        return float((x[:-lag] * x[lag:]).mean() / x.var())

    assert autocorr(period_frames) > 0.8
    assert autocorr(period_frames // 2) < -0.3


def test_taskflow__spatial_affinity_is_clustered_around_home_sector() -> None:
    xy = np.stack([np.arange(20) * 10.0, np.zeros(20)], axis=1)  # a row of sectors 10 m apart
    cfg = TaskFlowConfig(num_sectors=20, num_merchants=8, affinity_length_m=15.0)
    model = TaskFlowModel.from_seed(cfg, 0, sector_xy=xy)
    assert model.affinity.shape == (8, 20)
    assert np.allclose(model.affinity.sum(axis=1), 1.0)
    for row in model.affinity:
        home = int(np.argmax(row))
        dist = np.abs(np.arange(20) - home) * 10.0
        assert row[dist <= 15].mean() > 5 * row[dist >= 50].mean()
    with pytest.raises(ValueError, match=r"sector_xy has shape \(3, 2\); expected \(20, 2\)"):
        TaskFlowModel.from_seed(cfg, 0, sector_xy=np.zeros((3, 2)))


def test_taskflow__sample_counts_poisson_and_overdispersed() -> None:
    cfg = _quiet(num_sectors=8, mean_rate=2.0)
    model = TaskFlowModel.from_seed(cfg, 1)
    lam = model.intensity(0, 7 * FRAMES_PER_DAY)
    poisson = model.sample_counts(0, 7 * FRAMES_PER_DAY, np.random.default_rng(0))
    assert poisson.dtype == np.int64 and poisson.shape == lam.shape
    pearson = float(((poisson - lam) ** 2).sum() / lam.sum())
    assert pearson == pytest.approx(1.0, abs=0.03)

    k = 2.0
    nb_model = TaskFlowModel.from_seed(dataclasses.replace(cfg, dispersion=k), 1)
    assert np.array_equal(nb_model.intensity(0, 100), lam[:100])
    nb = nb_model.sample_counts(0, 7 * FRAMES_PER_DAY, np.random.default_rng(0))
    expected = 1.0 + float((lam**2).sum() / lam.sum()) / k  # Var = mu + mu^2 / k
    assert float(((nb - lam) ** 2).sum() / lam.sum()) == pytest.approx(expected, rel=0.08)

    scaled = model.sample_counts(0, 7 * FRAMES_PER_DAY, np.random.default_rng(0), scale=0.5)
    assert scaled.mean() == pytest.approx(0.5 * lam.mean(), rel=0.03)
    assert model.sample_counts(0, 10, np.random.default_rng(0), scale=0.0).sum() == 0


def test_taskflow__sample_counts_draws_two_months_of_24_sectors() -> None:
    # Its speed is measured by benchmarks/perf/world.py, not asserted here.
    model = TaskFlowModel.from_seed(profile("synthetic-tg"), 0)
    counts = model.sample_counts(0, 172_800, np.random.default_rng(0))
    assert counts.shape == (172_800, 24)
    assert counts.dtype.kind in "iu" and counts.min() >= 0 and counts.sum() > 0


def test_taskflow__generate_dataset_two_months_shape_and_name() -> None:
    data = generate_dataset("synthetic-bb")
    assert isinstance(data, TaskFlowDataset)
    assert data.name == "synthetic-bb"
    assert data.counts.shape == (172_800, 6)
    assert data.counts.dtype == np.float32
    assert data.interval_s == 30.0
    assert data.start_time == np.datetime64("2026-01-05T00:00:00", "s")
    assert data.adjacency is None
    assert np.all(data.counts == np.round(data.counts))


def test_taskflow__does_not_touch_global_rngs() -> None:
    import random

    np.random.seed(123)
    random.seed(123)
    before_np, before_py = np.random.get_state(), random.getstate()
    generate_dataset("synthetic-ja", days=1, seed=0)
    after_np = np.random.get_state()
    assert random.getstate() == before_py
    assert all(np.array_equal(a, b) for a, b in zip(before_np, after_np, strict=True))


def test_taskflow__unknown_profile_lists_known_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown task-flow profile 'tg'.*synthetic-bb"):
        profile("tg")
    with pytest.raises(ValueError, match="synthetic-ja"):
        generate_dataset("nope")


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("num_sectors", 0, r"TaskFlowConfig.num_sectors must be a positive integer, got 0"),
        ("num_merchants", 2.5, r"num_merchants must be a positive integer, got 2.5"),
        ("frame_s", -30.0, r"frame_s must be a finite number > 0.0, got -30.0"),
        ("mean_rate", math.nan, r"mean_rate must be .*, got nan"),
        ("noise_share", 1.5, r"noise_share must be .*<= 1.0, got 1.5"),
        ("wave_depth", -0.1, r"wave_depth must be .*, got -0.1"),
        ("dispersion", 0.0, r"dispersion must be .*> 0.0, got 0.0"),
        ("bursts_per_day", -1.0, r"bursts_per_day must be .*>= 0.0, got -1.0"),
        ("weekday_weights", (1.0, 1.0), r"weekday_weights must be 7 finite numbers"),
        ("shifts", ((16.0, 8.0),), r"shifts must be pairs with 0 <= start_h < 24"),
        ("shift_weights", (1.0, 2.0, 3.0), r"shift_weights must be 2 finite numbers"),
        ("wave_period_min", (40.0, 10.0), r"wave_period_min must be \(low, high\) minutes"),
        ("burst_frames", (0, 5), r"burst_frames must be \(low, high\) integers"),
        ("burst_size", 1e6, r"burst_size must be small enough .* below mean_rate"),
        ("start", "not a date", r"start must be an ISO 8601 date-time, got 'not a date'"),
    ],
)
def test_taskflow__config_rejects_bad_field(field: str, value: object, pattern: str) -> None:
    kwargs: dict[str, object] = {"num_sectors": 4, field: value}
    with pytest.raises(ValueError, match=pattern):
        TaskFlowConfig(**kwargs)  # type: ignore[arg-type]


def test_taskflow__config_normalises_lists_to_tuples_and_is_hashable() -> None:
    cfg = TaskFlowConfig(num_sectors=2, shifts=[[8, 16]], weekday_weights=[1] * 7)  # type: ignore[arg-type]
    assert cfg.shifts == ((8.0, 16.0),)
    assert cfg.weekday_weights == (1.0,) * 7
    same = TaskFlowConfig(num_sectors=2, shifts=((8.0, 16.0),), weekday_weights=(1.0,) * 7)
    assert cfg == same and hash(cfg) == hash(same)


def test_taskflow__bad_ranges_and_arguments_raise() -> None:
    model = TaskFlowModel.from_seed(_quiet(), 0)
    with pytest.raises(ValueError, match="start_frame must be a non-negative integer, got -1"):
        model.intensity(-1, 10)
    with pytest.raises(ValueError, match="num_frames must be a non-negative integer"):
        model.intensity(0, -5)
    with pytest.raises(ValueError, match="scale must be a finite number >= 0, got -1"):
        model.sample_counts(0, 5, np.random.default_rng(0), scale=-1.0)
    with pytest.raises(ValueError, match=r"rng must be a numpy\.random\.Generator"):
        model.sample_counts(0, 5, 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seed must be a non-negative int"):
        TaskFlowModel.from_seed(_quiet(), -3)
    with pytest.raises(ValueError, match="days must be a positive finite number"):
        generate_dataset("synthetic-tg", days=0)
