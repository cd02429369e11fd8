"""The one interface: registry, forecast shapes, checkpoints, mismatches, speed, real models."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import predictors
from predictors.embedding import EmbeddedBackbone
from predictors.neural import NeuralPredictor, default_adjacency
from predictors.registry import EMBEDDED
from tests.predictors.helpers import random_dataset as _random
from tests.predictors.test_d2stgnn import SMALL_FIELDS as D2STGNN_SMALL
from tests.predictors.test_ddstgcn import SMALL_OPTIONS as DDSTGCN_SMALL
from tests.predictors.test_stsgcn import SMALL_FIELDS as STSGCN_SMALL
from tests.predictors.test_train import FAST, TinyModel, overfit_loss_drop  # registers "tiny"
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.flow.profiles import generate_dataset
from warehouse_env.types import Forecast

torch.set_num_threads(1)

# Small configurations of the real models, so that the tests stay fast on two CPU cores.
SMALL = {
    "stgcn": {"channels": (8, 4, 8)},
    "graph-wavenet": {
        "residual_channels": 8,
        "dilation_channels": 8,
        "skip_channels": 16,
        "end_channels": 16,
        "blocks": 2,
    },
}
LEARNED = ("tiny", "stgcn", "graph-wavenet")
# Small configurations of the other Table II backbones (from their own test modules).
for _name, _fields in (
    ("ddstgcn", DDSTGCN_SMALL),
    ("stsgcn", STSGCN_SMALL),
    ("d2stgnn", D2STGNN_SMALL),
):
    SMALL[_name] = dict(_fields)
    SMALL[f"{_name}+embed"] = {**_fields, "embed_kernels": 4}
ROUND_TRIP = (
    *LEARNED,
    "ddstgcn",
    "ddstgcn+embed",
    "stsgcn",
    "stsgcn+embed",
    "d2stgnn",
    "d2stgnn+embed",
)


def _make(name: str, **extra: object) -> predictors.Predictor:
    return predictors.make(name, **{**SMALL.get(name, {}), **FAST, **extra})


def test_registry__lists_every_builtin_and_refuses_unknown_names() -> None:
    names = set(predictors.available())
    assert {"zero", "last-value", "moving-average", "historical-average", "seasonal-naive"} <= names
    assert {"stgcn", "graph-wavenet", "tdtgcn", "stgcn+embed", "graph-wavenet+embed"} <= names
    for backbone in ("ddstgcn", "stsgcn", "d2stgnn"):
        assert {backbone, f"{backbone}+embed"} <= names
        assert EMBEDDED[backbone] == f"{backbone}+embed"
    with pytest.raises(ValueError, match=r"unknown predictor 'no-such-model'; available: .*stgcn"):
        predictors.make("no-such-model")
    with pytest.raises(ValueError, match="already registered"):
        predictors.register("zero", lambda **c: predictors.make("last-value"))


def test_default_adjacency__complete_graph_row_normalised() -> None:
    a = default_adjacency(4)
    np.testing.assert_allclose(a.sum(axis=1), 1.0)
    assert np.all(np.diag(a) == 0) and a[0, 1] == pytest.approx(1 / 3)
    assert default_adjacency(1).tolist() == [[1.0]]


@pytest.mark.parametrize("name", LEARNED)
@pytest.mark.parametrize("sectors", [2, 7, 29])
def test_learned__forecast_shape_for_several_sector_counts(name: str, sectors: int) -> None:
    data = _random(sectors)
    model = _make(name, epochs=1, max_windows=32, max_val_windows=32)
    model.fit(data)
    forecast = model.predict(data)
    assert isinstance(forecast, Forecast)
    assert forecast.mean.shape == (sectors, 15) and forecast.std.shape == (sectors, 15)
    assert (forecast.mean >= 0).all() and (forecast.std > 0).all()
    assert forecast.frame == 400 and forecast.frame_s == 600.0
    batched = model.predict_at(data, [380, 385])
    assert batched.shape == (2, 15, sectors)
    np.testing.assert_allclose(
        batched[1], model.predict(data.slice_frames(0, 385)).mean.T, atol=1e-5
    )


@pytest.mark.parametrize("name", ["stgcn", "graph-wavenet"])
def test_learned__real_model_overfits_a_tiny_batch(name: str) -> None:
    data = _random(5, seed=1)
    small = {"channels": (16, 8, 16)} if name == "stgcn" else SMALL[name]
    predictor = predictors.make(name, **small, dropout=0.0)
    assert isinstance(predictor, NeuralPredictor)
    torch.manual_seed(0)
    model = predictor._build_model(5, 3, default_adjacency(5))
    assert overfit_loss_drop(model, data, steps=200) < 0.1


@pytest.mark.parametrize("name", ROUND_TRIP)
def test_learned__checkpoint_round_trip_gives_identical_forecasts(name: str, tmp_path) -> None:
    data = _random(4, seed=2)
    model = _make(name, epochs=1, max_windows=32, max_val_windows=32)
    model.fit(data)
    assert isinstance(model, NeuralPredictor)
    # A +embed name wraps its backbone in the embedding plug-in; a plain name does not.
    assert isinstance(model.model, EmbeddedBackbone) == name.endswith("+embed")
    model.save(tmp_path / "model.pt")
    loaded = predictors.load(tmp_path / "model.pt")
    assert isinstance(loaded, NeuralPredictor) and loaded.name == name
    a, b = model.predict(data), loaded.predict(data)
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.std, b.std)
    np.testing.assert_array_equal(model.predict_at(data, [300]), loaded.predict_at(data, [300]))


@pytest.mark.parametrize(
    ("adjacency", "message"),
    [
        (np.zeros((5, 4)), "square"),
        (np.zeros((4, 4)), r"expected \(5, 5\)"),
        (-np.ones((5, 5)), "non-negative"),
        (np.full((5, 5), np.nan), "finite"),
    ],
    ids=["non-square", "wrong-size", "negative", "nan"],
)
@pytest.mark.parametrize(
    "name", ["stgcn", "graph-wavenet", "ddstgcn", "stsgcn", "d2stgnn", "tdtgcn"]
)
def test_models__invalid_adjacency_is_refused(name: str, adjacency, message) -> None:
    predictor = predictors.make(name)
    assert isinstance(predictor, NeuralPredictor)
    with pytest.raises(ValueError, match=message):
        predictor.model_cls(predictor.model_config, 5, 1, 12, 15, adjacency)


def test_checkpoint__mismatched_setting_fails_clearly(tmp_path) -> None:
    data = _random(4)
    model = _make("tiny", epochs=1)
    model.fit(data)
    model.save(tmp_path / "tiny.pt")
    with pytest.raises(ValueError, match="history has 5 sectors; the model was fitted on 4"):
        model.predict(_random(5))
    with pytest.raises(ValueError, match="history has 5 frames; tiny needs 12"):
        model.predict(data.slice_frames(0, 5))
    half_minute = TaskFlowDataset(name="h", counts=data.counts, interval_s=30.0)
    with pytest.raises(ValueError, match=r"frames of 30.0 s; the model was fitted on 600.0 s"):
        model.predict(half_minute)
    payload = torch.load(tmp_path / "tiny.pt", weights_only=True)
    payload["signature"]["num_sectors"] = 6
    torch.save(payload, tmp_path / "tampered.pt")
    with pytest.raises(ValueError, match=r"tampered\.pt.*scaler has shape \(4, 1\).*\(6, 1\)"):
        predictors.load(tmp_path / "tampered.pt")
    payload["signature"]["num_sectors"] = 4
    payload["config"]["hidden"] = 32
    torch.save(payload, tmp_path / "resized.pt")
    with pytest.raises(ValueError, match=r"resized\.pt.*weights do not fit TinyModel"):
        predictors.load(tmp_path / "resized.pt")
    payload["format_version"] = 99
    torch.save(payload, tmp_path / "future.pt")
    with pytest.raises(ValueError, match="format version 99"):
        predictors.load(tmp_path / "future.pt")
    baseline = predictors.make("zero")
    baseline.fit(data)
    baseline.save(tmp_path / "zero.pt")
    with pytest.raises(ValueError, match="holds a ZeroPredictor"):
        NeuralPredictor.load(tmp_path / "zero.pt")
    assert isinstance(TinyModel, type)


@pytest.mark.parametrize("name", ["stgcn", "graph-wavenet"])
def test_learned__repeated_predict_is_identical_at_29_sectors(name: str) -> None:
    # Inference has no dropout or other randomness: the env may call predict any number of times.
    # (Its speed is measured by benchmarks/perf/hybrid.py, not asserted here.)
    data = _random(29, frames=300)
    model = predictors.make(name, epochs=1, max_windows=8, max_val_windows=8, progress=False)
    model.fit(data)  # the default (paper-size) configuration
    first = model.predict(data)
    again = model.predict(data)
    assert first.mean.shape == (29, 15) and np.isfinite(first.mean).all()
    np.testing.assert_array_equal(first.mean, again.mean)


@pytest.mark.parametrize("name", ["stgcn", "graph-wavenet"])
def test_integration__real_model_fits_evaluates_and_round_trips(name: str, tmp_path) -> None:
    data = generate_dataset("synthetic-ja", days=1.0, seed=1)  # 2880 frames, 12 sectors
    model = _make(name, epochs=1, checkpoint_dir=str(tmp_path))
    report = model.fit(data)
    assert report.epochs == 1 and report.num_parameters > 0
    metrics = predictors.evaluate(model, data)
    assert set(metrics) == {3, 5, 10, 15}
    assert all(np.isfinite(m["mae"]) and m["wmape"] > 0 for m in metrics.values())
    loaded = predictors.load(tmp_path / "best.pt")
    np.testing.assert_array_equal(loaded.predict(data).mean, model.predict(data).mean)


@pytest.mark.parametrize("name", ["historical-average", "tiny"])
def test_interface__environment_forecast_wrapper_accepts_a_predictor(name: str) -> None:
    from warehouse_env.envs import PreScheduleEnv
    from warehouse_env.envs.wrappers import ForecastObservation

    model = _make(name, epochs=1) if name == "tiny" else predictors.make(name)
    model.fit(generate_dataset("synthetic-bb", days=1.0, seed=2))  # 6 sectors, 30 s frames
    env = ForecastObservation(
        PreScheduleEnv(tasks=300, arrival_window_s=900.0, horizon_frames=5),
        model,
        history_days=0.5,
    )
    obs, _ = env.reset(seed=0)
    assert obs["forecast_mean"].shape == (6, 5)
    expected = model.predict(env.history()).mean[:, :5]
    np.testing.assert_allclose(obs["forecast_mean"], expected, rtol=1e-5, atol=1e-6)
