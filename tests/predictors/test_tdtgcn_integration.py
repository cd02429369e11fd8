"""TDTGCN and the ``+embed`` baselines behind the predictor interface: registry, fit / predict,
calibrated uncertainty, checkpoints, speed, the CLI's ``--embed``."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
import torch

import predictors
from predictors.neural import NeuralPredictor
from tests.predictors.test_interface import _random
from warehouse_env.flow.profiles import generate_dataset

torch.set_num_threads(1)

FAST = {"max_windows": 64, "max_val_windows": 64, "batch_size": 32, "progress": False}
SMALL = {
    "tdtgcn": {
        "channels": 8,
        "skip_channels": 8,
        "end_channels": 8,
        "embed_kernels": 4,
        "mixture_components": 3,
    },
    "stgcn+embed": {"channels": (8, 4, 8), "embed_kernels": 4},
    "graph-wavenet+embed": {
        "residual_channels": 8,
        "dilation_channels": 8,
        "skip_channels": 8,
        "end_channels": 8,
        "blocks": 2,
        "embed_kernels": 4,
    },
}


def _make(name: str, **extra: object) -> predictors.Predictor:
    return predictors.make(name, **{**SMALL[name], **FAST, **extra})


@pytest.mark.parametrize("name", list(SMALL))
@pytest.mark.parametrize("sectors", [1, 7, 29])
def test_learned__forecast_shape_and_batched_agree(name: str, sectors: int) -> None:
    data = _random(sectors)
    model = _make(name, epochs=1, max_windows=32, max_val_windows=32)
    model.fit(data)
    forecast = model.predict(data)
    assert forecast.mean.shape == (sectors, 15) and forecast.std.shape == (sectors, 15)
    assert (forecast.mean >= 0).all() and (forecast.std > 0).all()
    batched = model.predict_at(data, [380, 385])
    np.testing.assert_allclose(
        batched[1], model.predict(data.slice_frames(0, 385)).mean.T, atol=1e-5
    )


@pytest.mark.parametrize("name", list(SMALL))
def test_learned__checkpoint_round_trip(name: str, tmp_path) -> None:
    data = _random(4, seed=2)
    model = _make(name, epochs=1, max_windows=32, max_val_windows=32)
    model.fit(data)
    model.save(tmp_path / "model.pt")
    loaded = predictors.load(tmp_path / "model.pt")
    assert isinstance(loaded, NeuralPredictor) and loaded.name == name
    a, b = model.predict(data), loaded.predict(data)
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.std, b.std)


def test_tdtgcn__uncertainty_is_the_calibrated_mixture_spread(tmp_path) -> None:
    data = generate_dataset("synthetic-bb", days=1.0, seed=3)  # 6 sectors, 30 s frames
    model = _make("tdtgcn", epochs=2, mc_samples=0, checkpoint_dir=str(tmp_path))
    assert isinstance(model, NeuralPredictor)
    report = model.fit(data)
    assert report.epochs == 2 and np.isfinite(report.train_loss).all()
    assert model._std_scale is not None and model._resid is not None
    assert (
        model._std_scale.shape == (6, 15)
        and (model._std_scale[np.isfinite(model._std_scale)] > 0).all()
    )
    # mc_samples = 0: the forecast std is the calibrated model std alone; it varies with the
    # history (the rmse_val term of the other models does not).
    a = model.predict(data.slice_frames(0, 2000)).std
    b = model.predict(data.slice_frames(0, 2600)).std
    assert (a > 0).all() and not np.allclose(a, b)
    loaded = predictors.load(tmp_path / "best.pt")
    np.testing.assert_array_equal(loaded.predict(data).std, model.predict(data).std)
    metrics = predictors.evaluate(model, data)
    assert all(np.isfinite(m["mae"]) for m in metrics.values())


def test_tdtgcn__repeated_predict_is_identical_at_29_sectors() -> None:
    # The default configuration has no MC dropout (the spread is the mixture's), so inference is
    # deterministic; its speed is measured by benchmarks/perf/hybrid.py, not asserted here.
    data = _random(29, frames=300)
    model = predictors.make("tdtgcn", epochs=1, max_windows=8, max_val_windows=8, progress=False)
    model.fit(data)
    first = model.predict(data)
    again = model.predict(data)
    assert first.mean.shape == (29, 15) and np.isfinite(first.std).all()
    np.testing.assert_array_equal(first.mean, again.mean)
    np.testing.assert_array_equal(first.std, again.std)


def test_tdtgcn__ablation_flags_reach_the_model_through_make() -> None:
    model = predictors.make("tdtgcn", use_fft=False, use_hetero=False, **SMALL["tdtgcn"])
    assert isinstance(model, NeuralPredictor)
    assert model.model_config.use_fft is False and model.model_config.use_hetero is False
    with pytest.raises(ValueError, match="unknown option"):
        predictors.make("tdtgcn", use_fourier=False)


def test_tdtgcn_ablations__each_name_switches_off_its_one_component(tmp_path) -> None:
    from predictors.registry import TDTGCN_ABLATIONS
    from predictors.tdtgcn.config import ABLATION_FLAGS

    assert sorted(TDTGCN_ABLATIONS.values()) == sorted(ABLATION_FLAGS)
    assert "tdtgcn-no-fft" in TDTGCN_ABLATIONS and "tdtgcn-no-reverse-mapping" in TDTGCN_ABLATIONS
    for name, flag in TDTGCN_ABLATIONS.items():
        model = predictors.make(name, **SMALL["tdtgcn"])
        assert isinstance(model, NeuralPredictor) and model.name == name
        switches = {f: getattr(model.model_config, f) for f in ABLATION_FLAGS}
        assert switches == {f: f != flag for f in ABLATION_FLAGS}, name
    with pytest.raises(ValueError, match="tdtgcn-no-fft is TDTGCN with use_fft=False"):
        predictors.make("tdtgcn-no-fft", use_fft=True)
    # A fitted variant saves under its name and loads with its component still off.
    data = _random(4, seed=2)
    model = predictors.make("tdtgcn-no-dwt", epochs=1, **{**SMALL["tdtgcn"], **FAST})
    model.fit(data)
    model.save(tmp_path / "variant.pt")
    loaded = predictors.load(tmp_path / "variant.pt")
    assert isinstance(loaded, NeuralPredictor) and loaded.name == "tdtgcn-no-dwt"
    assert loaded.model_config.use_dwt is False and loaded.model_config.use_fft is True
    np.testing.assert_array_equal(loaded.predict(data).mean, model.predict(data).mean)


def test_predict_cli__embed_adds_the_embedded_baselines(tmp_path, capsys) -> None:
    from benchmarks.predict import add_predict_parser, run_predict, with_embedded

    assert with_embedded(["zero", "stgcn", "tdtgcn", "stgcn+embed"]) == (
        "zero",
        "stgcn",
        "stgcn+embed",
        "tdtgcn",
    )
    parser = argparse.ArgumentParser(prog="warehouse-bench")
    add_predict_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(
        ["predict", "--dataset", "synthetic-bb", "--days", "1", "--models", "stgcn",
         "--embed", "--epochs", "1", "--max-windows", "16", "--max-eval-windows", "50",
         "--out", str(tmp_path), "--json"]
    )  # fmt: skip
    assert run_predict(args) == 0
    payload = json.loads(capsys.readouterr().out)
    assert list(payload) == ["stgcn", "stgcn+embed"]
