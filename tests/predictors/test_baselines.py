"""The statistical baselines on hand-built series whose forecasts are known exactly."""

from __future__ import annotations

import numpy as np
import pytest

import predictors
from predictors.baselines import HistoricalAverage, SeasonalNaive
from warehouse_env.flow.formats import TaskFlowDataset

FRAME_S = 600.0  # 10-minute frames: 144 per day, so a few days stay tiny
DAY = 144
BASELINES = ("zero", "last-value", "moving-average", "historical-average", "seasonal-naive")


def _daily(days: int = 4, sectors: int = 2) -> TaskFlowDataset:
    """Sector s holds (s + 1) * (frame of the day % 6): the same every day."""
    t = np.arange(days * DAY)
    counts = ((t % DAY) % 6)[:, None] * (np.arange(sectors) + 1)[None, :]
    return TaskFlowDataset(name="daily", counts=counts.astype(np.float32), interval_s=FRAME_S)


def test_zero__forecasts_zero_with_positive_std_and_wmape_one() -> None:
    data = _daily()
    model = predictors.make("zero")
    model.fit(data)
    forecast = model.predict(data)
    assert forecast.mean.shape == (2, 15) and not forecast.mean.any()
    assert (forecast.std > 0).all()
    assert predictors.evaluate(model, data)[3]["wmape"] == 1.0


def test_last_value__repeats_the_latest_frame() -> None:
    data = _daily()
    model = predictors.make("last-value")
    model.fit(data)
    history = data.slice_frames(0, 100)  # frame 99 is 99 % 6 = 3 -> sectors 3, 6
    forecast = model.predict(history)
    assert forecast.mean.tolist() == [[3.0] * 15, [6.0] * 15]
    assert forecast.frame == 100 and forecast.frame_s == FRAME_S


def test_moving_average__repeats_the_mean_of_the_latest_frames() -> None:
    data = _daily()
    model = predictors.make("moving-average", input_frames=4)
    model.fit(data)
    # frames 96..99 of the day hold 0, 1, 2, 3 (t % 6): mean 1.5 in sector 0, 3.0 in sector 1
    forecast = model.predict(data.slice_frames(0, 100))
    assert forecast.mean.tolist() == [[1.5] * 15, [3.0] * 15]
    assert model.input_frames == 4 and model.describe() == "the mean of the latest 4 frames"
    default = predictors.make("moving-average")
    default.fit(data)  # 12 frames: two whole cycles of 0..5, mean 2.5 and 5.0
    assert default.predict(data.slice_frames(0, 100)).mean[:, 0].tolist() == [2.5, 5.0]
    batched = model.predict_at(data, [100, 103])  # the batched form reads the same frames
    assert batched[:, 0, 0].tolist() == [1.5, 3.0]  # 103: frames 99..102 hold 3, 4, 5, 0
    with pytest.raises(ValueError, match="input_frames must be an integer >= 1"):
        predictors.make("moving-average", input_frames=0)


def test_moving_average__reads_unsorted_frames_and_the_first_possible_one() -> None:
    data = _daily()
    model = predictors.make("moving-average", input_frames=5)
    model.fit(data)
    frames = [103, 5, 50]  # unsorted; 5 is the first frame with 5 frames of history
    batched = model.predict_at(data, frames)
    for k, f in enumerate(frames):
        expected = np.asarray(data.counts[f - 5 : f], dtype=np.float64).mean(axis=0)
        np.testing.assert_allclose(batched[k], np.repeat(expected[None], 15, axis=0))
    with pytest.raises(ValueError, match="needs 5"):
        model.predict_at(data, [4])


def test_moving_average__checkpoint_keeps_its_window(tmp_path) -> None:
    data = _daily(days=3, sectors=3)
    model = predictors.make("moving-average", input_frames=5)
    model.fit(data)
    model.save(tmp_path / "ma.pt")
    loaded = predictors.load(tmp_path / "ma.pt")
    assert loaded.input_frames == 5
    np.testing.assert_array_equal(
        loaded.predict_at(data, [100, 7]), model.predict_at(data, [100, 7])
    )


def test_seasonal_naive__a_daily_series_is_forecast_exactly() -> None:
    data = _daily()
    model = predictors.make("seasonal-naive")
    model.fit(data)
    assert isinstance(model, SeasonalNaive) and model.input_frames == DAY
    history = data.slice_frames(0, 2 * DAY + 7)
    expected = data.counts[2 * DAY + 7 : 2 * DAY + 22].T
    np.testing.assert_array_equal(model.predict(history).mean, expected)
    assert predictors.evaluate(model, data)[15]["mae"] == 0.0


def test_seasonal_naive__too_short_history_says_how_much_it_needs() -> None:
    model = predictors.make("seasonal-naive")
    data = _daily()
    model.fit(data)
    with pytest.raises(ValueError, match="history has 100 frames; seasonal-naive needs 144"):
        model.predict(data.slice_frames(0, 100))


def test_historical_average__uses_training_frames_only_by_day_and_time() -> None:
    data = _daily(days=8)
    counts = data.counts.copy()
    counts[round(0.7 * len(counts)) :] += 50.0  # validation and test: far off the training mean
    shifted = TaskFlowDataset(name="shifted", counts=counts, interval_s=FRAME_S)
    model = HistoricalAverage(bin_s=FRAME_S)
    model.fit(shifted)
    # Every bin of every training day holds the same value, so the average is exact.
    history = shifted.slice_frames(0, 7 * DAY + 10)
    np.testing.assert_array_equal(model.predict(history).mean, data.counts[7 * DAY + 10 :][:15].T)


def test_historical_average__separates_days_of_the_week() -> None:
    t = np.arange(14 * DAY)
    day_of_week = (t // DAY) % 7  # DEFAULT_START is a Monday
    counts = np.where(day_of_week >= 5, 0.0, 4.0)[:, None].astype(np.float32)  # weekends idle
    data = TaskFlowDataset(name="week", counts=counts, interval_s=FRAME_S)
    model = predictors.make("historical-average", bin_s=3600.0)
    model.fit(data)
    saturday = 12 * DAY  # the second Saturday
    assert model.predict(data.slice_frames(0, saturday)).mean.max() == 0.0
    assert model.predict(data.slice_frames(0, saturday - 20)).mean[0, 0] == 4.0
    flat = predictors.make("historical-average", bin_s=3600.0, by_day_of_week=False)
    flat.fit(data)
    assert 0.0 < flat.predict(data.slice_frames(0, saturday)).mean[0, 0] < 4.0


@pytest.mark.parametrize("name", BASELINES)
@pytest.mark.parametrize("sectors", [1, 3, 29])
def test_baselines__forecast_shape_for_several_sector_counts(name: str, sectors: int) -> None:
    rng = np.random.default_rng(sectors)
    counts = rng.poisson(0.5, size=(3 * DAY, sectors)).astype(np.float32)
    data = TaskFlowDataset(name="random", counts=counts, interval_s=FRAME_S)
    model = predictors.make(name)
    model.fit(data)
    forecast = model.predict(data)
    assert forecast.mean.shape == (sectors, 15) and forecast.std.shape == (sectors, 15)
    assert (forecast.mean >= 0).all() and (forecast.std > 0).all()
    frames = [3 * DAY - 20, 3 * DAY - 16]
    batched = model.predict_at(data, frames)
    for k, f in enumerate(frames):
        np.testing.assert_allclose(batched[k], model.predict(data.slice_frames(0, f)).mean.T)


@pytest.mark.parametrize("name", BASELINES)
def test_baselines__checkpoint_round_trip_gives_identical_forecasts(name: str, tmp_path) -> None:
    data = _daily(days=3, sectors=3)
    model = predictors.make(name)
    model.fit(data)
    model.save(tmp_path / "m.pt")
    loaded = predictors.load(tmp_path / "m.pt")
    assert type(loaded) is type(model)
    a, b = model.predict(data), loaded.predict(data)
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.std, b.std)


def test_baselines__mismatched_history_and_unfitted_use_fail_clearly() -> None:
    model = predictors.make("last-value")
    with pytest.raises(ValueError, match="last-value is not fitted"):
        model.predict(_daily())
    model.fit(_daily(sectors=2))
    with pytest.raises(ValueError, match="history has 3 sectors; the model was fitted on 2"):
        model.predict(_daily(sectors=3))
    with pytest.raises(ValueError, match="bin_s must be a number"):
        predictors.make("historical-average", bin_s=-1.0)


# ---------------------------------------------------------------- any frame length


def _series(interval_s: float, frames: int, sectors: int = 2, seed: int = 0) -> TaskFlowDataset:
    counts = np.random.default_rng(seed).poisson(2.0, size=(frames, sectors))
    return TaskFlowDataset("series", counts.astype(np.float32), interval_s=interval_s)


@pytest.mark.parametrize(
    ("interval_s", "description"),
    [
        (30.0, "10-minute-of-week bins (7 x 144 = 1008 cells), chosen for 30 s frames"),
        (600.0, "10-minute-of-week bins (7 x 144 = 1008 cells), chosen for 600 s frames"),
        (900.0, "hour-of-week bins (7 x 24 = 168 cells), chosen for 900 s frames"),
        (3600.0, "hour-of-week bins (7 x 24 = 168 cells), chosen for 3600 s frames"),
        (21600.0, "day-of-week bins (7 cells), chosen for 21600 s frames"),
        (86400.0, "day-of-week bins (7 cells), chosen for 86400 s frames"),
        (
            604800.0,
            "a single bin (the per-sector mean of the training part), chosen for 604800 s frames",
        ),
    ],
)
def test_historical_average__calendar_bins_follow_the_frame_length(
    interval_s: float, description: str
) -> None:
    model = predictors.make("historical-average")
    assert model.describe() is None  # chosen at fit
    model.fit(_series(interval_s, 400))
    assert isinstance(model, HistoricalAverage)
    assert model.bins_description == description
    assert model.describe() == description


def test_historical_average__30_s_frames_keep_the_10_minute_weekday_table() -> None:
    data = _series(30.0, 3 * 2880, sectors=3)
    auto = predictors.make("historical-average")
    auto.fit(data)
    given = HistoricalAverage(bin_s=600.0, by_day_of_week=True)
    given.fit(data)
    assert (
        given.bins_description == "10-minute-of-week bins (7 x 144 = 1008 cells), bin_s=600 given"
    )
    frames = np.arange(2 * 2880, 3 * 2880 - 15, 97)
    np.testing.assert_array_equal(auto.predict_at(data, frames), given.predict_at(data, frames))


def test_historical_average__hourly_frames_average_each_hour_of_the_week() -> None:
    t = np.arange(4 * 168)  # four weeks of hourly frames; the value is the hour of the week
    data = TaskFlowDataset("hourly", (t % 168)[:, None].astype(np.float32), interval_s=3600.0)
    model = predictors.make("historical-average")
    model.fit(data)
    history = data.slice_frames(0, 3 * 168 + 30)
    np.testing.assert_array_equal(model.predict(history).mean[0], np.arange(30, 45))


def test_historical_average__weekly_frames_forecast_the_training_mean_per_sector() -> None:
    data = _series(604800.0, 300, sectors=3)
    model = predictors.make("historical-average")
    model.fit(data)
    train_mean = data.counts[: round(0.7 * 300)].astype(np.float64).mean(axis=0)
    np.testing.assert_allclose(model.predict(data).mean, np.repeat(train_mean[:, None], 15, 1))


def test_historical_average__checkpoint_keeps_the_bins_chosen_at_fit(tmp_path) -> None:
    data = _series(3600.0, 400)
    model = predictors.make("historical-average")
    model.fit(data)
    model.save(tmp_path / "m.pt")
    loaded = predictors.load(tmp_path / "m.pt")
    assert loaded.describe() == "hour-of-week bins (7 x 24 = 168 cells), chosen for 3600 s frames"
    np.testing.assert_array_equal(loaded.predict(data).mean, model.predict(data).mean)


def test_seasonal_naive__frames_longer_than_a_day_blame_the_frame_length() -> None:
    with pytest.raises(
        ValueError,
        match=r"^seasonal-naive: frames of 604800 s are longer than a day, so there is no "
        r"day-ago frame; it needs frames of at most 5760 s \(a day of at least 15 frames, the "
        r"horizon\)$",
    ):
        predictors.make("seasonal-naive").fit(_series(604800.0, 300))


def test_seasonal_naive__a_day_of_fewer_frames_than_the_horizon_says_both_ways_out() -> None:
    with pytest.raises(
        ValueError,
        match=r"^seasonal-naive: frames of 7200 s make a day of 12 frames, fewer than the horizon "
        r"of 15 \(the day-ago frame of a later forecast frame is in the future\); it needs frames "
        r"of at most 5760 s, or a horizon of at most 12 frames$",
    ):
        predictors.make("seasonal-naive").fit(_series(7200.0, 300))
    model = predictors.make("seasonal-naive", horizon=12)
    model.fit(_series(7200.0, 300))
    assert model.describe() == "the count one day (12 frames) earlier"
