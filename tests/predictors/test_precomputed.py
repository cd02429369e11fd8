"""The batched forecast of a whole episode equals the frame-by-frame one; each frame sees only
its own past."""

from __future__ import annotations

import numpy as np
import pytest

import predictors
from predictors.precomputed import PrecomputedForecaster
from tests.predictors.helpers import random_dataset
from tests.predictors.test_interface import _make
from warehouse_env.flow.formats import TaskFlowDataset


@pytest.fixture(scope="module")
def data() -> TaskFlowDataset:
    return random_dataset(4, frames=400, seed=3)


def fitted(name: str, data: TaskFlowDataset) -> predictors.Predictor:
    model = (
        _make(name, epochs=1, max_windows=32, max_val_windows=32)
        if name in ("tiny", "stgcn", "tdtgcn")
        else predictors.make(name)
    )
    model.fit(data)
    return model


@pytest.mark.parametrize(
    "name",
    [
        "historical-average",
        "last-value",
        "moving-average",
        "seasonal-naive",
        "zero",
        "stgcn",
        "tdtgcn",
    ],
)
def test_forecasts_at__equals_predict_on_each_prefix(name: str, data: TaskFlowDataset) -> None:
    model = fitted(name, data)
    frames = np.array([200, 201, 257, 399, 400])
    mean, std = model.forecasts_at(data, frames)
    assert mean.shape == std.shape == (5, 4, model.horizon)
    for i, f in enumerate(frames.tolist()):
        one = model.predict(data.slice_frames(0, f))
        np.testing.assert_allclose(mean[i], one.mean, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(std[i], one.std, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name", ["historical-average", "stgcn"])
def test_precomputed__serves_every_prefix_as_predict_would(
    name: str, data: TaskFlowDataset
) -> None:
    model = fitted(name, data)
    past = data.slice_frames(0, 300)
    episode = data.counts[300:]
    wrapper = PrecomputedForecaster(model, past.extended(episode), first_frame=300, chunk_frames=30)
    for f in (0, 1, 37, 100):
        history = past.extended(episode[:f])
        got, want = wrapper.predict(history), model.predict(history)
        np.testing.assert_allclose(got.mean, want.mean, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(got.std, want.std, rtol=1e-6, atol=1e-6)
        assert got.frame == want.frame == 300 + f
    assert wrapper.lookups == 4 and wrapper.direct == 0
    assert wrapper.passes == 3  # chunks at frames 0, 37 and 100: frames 1..29 came with 0


def test_precomputed__the_future_changes_no_forecast_before_it(data: TaskFlowDataset) -> None:
    # Two episodes that agree up to frame 60 and differ after it: every forecast made at or
    # before frame 60 is the same (each frame sees only its past).
    model = fitted("stgcn", data)
    past = data.slice_frames(0, 300)
    episode = data.counts[300:].copy()
    other = episode.copy()
    other[60:] = 5.0
    a = PrecomputedForecaster(model, past.extended(episode), first_frame=300)
    b = PrecomputedForecaster(model, past.extended(other), first_frame=300)
    for f in (0, 30, 60):
        history = past.extended(episode[:f])
        np.testing.assert_array_equal(a.predict(history).mean, b.predict(history).mean)
    history = past.extended(other[:61])
    assert a.predict(history).frame == 361 and a.direct == 1  # not a prefix of a's data set


def test_precomputed__rejects_a_first_frame_outside_the_data_set(data: TaskFlowDataset) -> None:
    with pytest.raises(ValueError, match="first_frame 500 lies outside"):
        PrecomputedForecaster(fitted("zero", data), data, first_frame=500)
    with pytest.raises(ValueError, match="chunk_frames must be >= 1"):
        PrecomputedForecaster(fitted("zero", data), data, first_frame=0, chunk_frames=0)


def test_precomputed__hybrid_km_decides_the_same_with_batched_and_per_frame_forecasts() -> None:
    import allocators
    from benchmarks.runs import episode_counts
    from warehouse_env.sim.scenario import ScenarioConfig, build_scenario
    from warehouse_env.world.warehouse import Warehouse

    warehouse = Warehouse.from_preset("small")
    config = ScenarioConfig(robots=10, tasks=300, arrival_window_s=1800.0)
    scenario = build_scenario(warehouse, config, seed=4)
    past = scenario.history(1.0)  # under Hybrid-KM's past_frames, so it is passed whole
    model = predictors.make("historical-average")
    model.fit(past)
    batched = PrecomputedForecaster(
        model, past.extended(episode_counts(scenario)), first_frame=past.num_frames
    )
    runs = [
        scenario.simulator().run(allocators.make("hybrid-km", forecaster=f, past=past)).trace
        for f in (model, batched)
    ]
    assert batched.lookups > 0 and batched.direct == 0
    np.testing.assert_array_equal(runs[0].task_pickup_s, runs[1].task_pickup_s)
    np.testing.assert_array_equal(runs[0].seg_distance_m, runs[1].seg_distance_m)
