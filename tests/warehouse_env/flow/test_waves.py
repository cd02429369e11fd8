"""Tests of the wave-released task flow (warehouse_env.flow.waves) and its profiles."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse_env.flow.merchant_config import TaskFlowConfig
from warehouse_env.flow.profiles import PROFILES, generate_dataset, profile
from warehouse_env.flow.waves import FlowEvents, WaveFlowConfig, WaveFlowModel

DAY = 2880  # frames of 30 s


def _quiet(**overrides: object) -> WaveFlowConfig:
    """A flat calendar (no shifts' edges to speak of), no bursts, no noise: waves only."""
    calendar = TaskFlowConfig(
        num_sectors=3,
        num_merchants=2,
        mean_rate=2.0,
        shifts=((0.0, 24.0),),
        night_level=1.0,
        weekday_weights=(1.0,) * 7,
        merchant_jitter=0.0,
        bursts_per_day=0.0,
    )
    kwargs: dict[str, object] = {"calendar": calendar, "noise_share": 0.0}
    kwargs.update(overrides)
    return WaveFlowConfig(**kwargs)  # type: ignore[arg-type]


def test_taskflow__same_seed_same_flow_bit_for_bit() -> None:
    a = generate_dataset("synthetic-ja", days=2, seed=7)
    b = generate_dataset("synthetic-ja", days=2, seed=7)
    c = generate_dataset("synthetic-ja", days=2, seed=8)
    assert np.array_equal(a.counts, b.counts) and a.counts.sum() > 0
    assert not np.array_equal(a.counts, c.counts)


def test_taskflow__a_frame_has_the_same_tasks_whichever_range_asks() -> None:
    model = WaveFlowModel.from_seed(profile("synthetic-bb"), 3)
    whole = model.sample_counts(0, 2 * DAY)
    part = model.sample_counts(DAY - 40, 100)
    assert np.array_equal(whole[DAY - 40 : DAY + 60], part)
    events = model.events(DAY - 40, 100)
    assert np.all(np.diff(events.time_s) >= 0)
    assert np.all((events.time_s >= (DAY - 40) * 30.0) & (events.time_s < (DAY + 60) * 30.0))


def test_taskflow__each_wave_releases_exactly_its_orders_within_its_duration() -> None:
    model = WaveFlowModel.from_seed(_quiet(), 0)
    rel = model.day_releases(0)
    events = model._day_events(0, 1.0)
    waved = ~np.isnan(events.origin_s)
    # One row per (wave, sector): the events of that wave and sector are exactly its count.
    for row in np.flatnonzero(rel.count > 0)[:50]:
        mine = waved & (events.origin_s == rel.start_s[row]) & (events.sector == rel.sector[row])
        assert mine.sum() == rel.count[row]
        times = events.time_s[mine]
        assert times.min() >= rel.start_s[row]
        assert times.max() < rel.start_s[row] + rel.duration_s[row]
    # A day of orders: the released total equals the sum of the waves' sizes.
    assert waved.sum() == rel.count.sum()


def test_taskflow__paced_release_is_under_dispersed_within_a_wave() -> None:
    model = WaveFlowModel.from_seed(_quiet(wave_period_min=(40.0, 40.0)), 1)
    rel = model.day_releases(1, scale=3.0)
    row = int(np.argmax(rel.count))
    start, duration, m = rel.start_s[row], rel.duration_s[row], int(rel.count[row])
    assert m > 2 * duration / 30.0  # more than two tasks per frame on average
    events = model.events(0, 3 * DAY, scale=3.0)
    mine = (events.origin_s == start) & (events.sector == rel.sector[row])
    first, last = int(np.ceil(start / 30.0)), int(np.floor((start + duration) / 30.0))
    frame = (events.time_s[mine] // 30.0).astype(int)
    inside = frame[(frame >= first) & (frame < last)] - first  # frames wholly in the release
    per_frame = np.bincount(inside, minlength=last - first)
    assert per_frame.max() - per_frame.min() <= 1  # paced: within one of the pace
    assert per_frame.var() < per_frame.mean()  # under-dispersed (Poisson: var == mean)


def test_taskflow__intensity_is_the_mean_of_the_realised_flow() -> None:
    model = WaveFlowModel.from_seed(profile("synthetic-tg"), 0)
    counts = model.sample_counts(0, 7 * DAY)
    lam = model.intensity(0, 7 * DAY)
    assert lam.shape == counts.shape and np.all(lam >= 0)
    assert counts.mean() == pytest.approx(lam.mean(), rel=0.05)
    assert lam.mean() == pytest.approx(PROFILES["synthetic-tg"].mean_rate, rel=0.05)
    # Same frame, same value, whichever range.
    assert np.allclose(model.intensity(DAY + 5, 30), lam[DAY + 5 : DAY + 35])


@pytest.mark.parametrize(
    ("name", "mean"), [("synthetic-tg", 1.7), ("synthetic-ja", 1.7), ("synthetic-bb", 2.0)]
)
def test_taskflow__profiles_hold_the_papers_mean_tasks_per_sector_frame(
    name: str, mean: float
) -> None:
    data = generate_dataset(name, days=14, seed=0)
    assert data.counts.mean() == pytest.approx(mean, rel=0.1)
    assert data.source is not None and data.source.first_frame == 0


def test_taskflow__oracle_is_exact_where_no_wave_starts() -> None:
    model = WaveFlowModel.from_seed(_quiet(), 2)
    counts = model.sample_counts(0, DAY)
    origins = np.arange(100, DAY - 20)
    mean, std = model.oracle_forecast(origins, 5)
    starts = np.concatenate([model.waves(d)[0] for d in (0, 1)])
    start_frames = np.floor(starts / 30.0).astype(int)
    for k in range(5):
        # no wave starts in frames t0 .. t0 + k: everything due was known at t0
        clear = np.array(
            [not np.any((start_frames >= t) & (start_frames <= t + k)) for t in origins]
        )
        assert clear.sum() > 100
        truth = counts[origins[clear] + k]
        assert np.array_equal(mean[clear, k], truth)
        assert np.all(std[clear, k] == pytest.approx(1e-3))


def test_taskflow__oracle_never_reads_a_wave_that_starts_after_the_forecast(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    model = WaveFlowModel.from_seed(profile("synthetic-bb"), 4)
    t0 = DAY + 600
    before, _ = model.oracle_forecast(np.array([t0, t0 + 30]), 15)
    original = WaveFlowModel.events

    def later_waves_doubled(
        self: WaveFlowModel, start: int, num: int, scale: float = 1.0
    ) -> FlowEvents:
        ev = original(self, start, num, scale)
        late = ev.origin_s >= t0 * 30.0  # waves and bursts that start at or after t0
        pick = np.concatenate([np.arange(ev.time_s.size), np.flatnonzero(late)])
        return FlowEvents(ev.time_s[pick], ev.sector[pick], ev.origin_s[pick])

    monkeypatch.setattr(WaveFlowModel, "events", later_waves_doubled)
    after, _ = model.oracle_forecast(np.array([t0, t0 + 30]), 15)
    assert np.array_equal(after[0], before[0])  # made at t0: the later waves are unknown to it
    assert not np.array_equal(after[1], before[1])  # made later: it knows them (not vacuous)


def test_taskflow__unknown_profile_or_flow_is_refused_with_the_known_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown task-flow profile 'tg'.*synthetic-bb"):
        profile("tg")
    with pytest.raises(ValueError, match=r"unknown task flow 'gauss'; valid: wave, poisson"):
        generate_dataset("synthetic-tg", days=1, flow="gauss")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("wave_period_min", (30.0, 10.0), r"wave_period_min must be \(low, high\) with 0 < low"),
        ("wave_duration", (0.5, 1.5), r"wave_duration must be \(low, high\) with .*<= 1"),
        ("wave_size_shape", 0.0, r"wave_size_shape must be a number > 0"),
        ("wave_concentration", float("nan"), r"wave_concentration must be a finite number > 0"),
        ("noise_share", 1.0, r"noise_share must be a finite number in \[0, 1\)"),
        ("calendar", "tg", r"calendar must be a TaskFlowConfig"),
    ],
)
def test_taskflow__wave_config_rejects_bad_field(field: str, value: object, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        _quiet(**{field: value})


def test_taskflow__bad_ranges_raise() -> None:
    model = WaveFlowModel.from_seed(_quiet(), 0)
    with pytest.raises(ValueError, match="start_frame must be a non-negative integer, got -1"):
        model.events(-1, 10)
    with pytest.raises(ValueError, match="scale must be a finite number >= 0"):
        model.events(0, 10, scale=float("inf"))
    with pytest.raises(ValueError, match="forecast frames must be >= 0"):
        model.oracle_forecast(np.array([-2]), 3)
    with pytest.raises(ValueError, match="horizon must be an integer >= 1"):
        model.oracle_forecast(np.array([2]), 0)


def test_taskflow__slices_keep_the_source_aligned() -> None:
    data = generate_dataset("synthetic-bb", days=1, seed=0)
    part = data.slice_frames(100, 400)
    assert part.source is not None and part.source.first_frame == 100
    assert np.array_equal(part.source.model.sample_counts(100, 300), part.counts)
