"""benchmarks.studies.forecast_level: the level and shape of a forecast over an episode."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from benchmarks.studies.forecast_level import horizon_sums, level_stats, main


def test_horizon_sums__adds_the_next_frames_per_sector_by_hand() -> None:
    counts = np.array([[1, 0], [2, 1], [0, 3], [4, 0]])  # (frames, sectors)
    sums = horizon_sums(counts, np.array([0, 1, 2]), 2)
    np.testing.assert_array_equal(sums, [[3, 1], [2, 4], [4, 3]])
    features = np.stack([counts, np.full_like(counts, 9)], axis=-1)  # feature 0 is the count
    np.testing.assert_array_equal(horizon_sums(features, np.array([1]), 3), [[6, 4]])


def test_level_stats__level_wmape_and_correlation_by_hand() -> None:
    truth = np.array([[2.0, 0.0], [1.0, 1.0]])  # 4 tasks
    half = truth / 2
    stats = level_stats(truth, half)
    assert stats["level"] == pytest.approx(0.5)  # under-predicts by half
    assert stats["wmape"] == pytest.approx(0.5)  # |1-2| + |0.5-1| + |0.5-1| = 2 over 4
    assert stats["correlation"] == pytest.approx(1.0)  # the same shape
    assert stats["true_mean"] == pytest.approx(1.0) and stats["predicted_mean"] == 0.5
    zero = level_stats(truth, np.zeros_like(truth))
    assert zero["level"] == 0.0 and zero["wmape"] == 1.0 and math.isnan(zero["correlation"])
    assert math.isnan(level_stats(np.zeros((2, 2)), half)["level"])  # no tasks: undefined
    with pytest.raises(ValueError, match=r"truth \(2, 2\) and forecast \(2, 1\) differ"):
        level_stats(truth, truth[:, :1])


def test_main__zero_forecast_has_level_zero_and_ha_a_positive_level(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "level.json"
    argv = ["--maps", "small", "--seeds", "0", "--predictors", "zero", "historical-average",
            "--stride", "200", "--json", str(out)]  # fmt: skip
    assert main(argv) == 0
    rows = json.loads(out.read_text())
    by_name = {r["predictor"]: r for r in rows}
    assert by_name["zero"]["level"] == 0.0 and by_name["zero"]["wmape"] == 1.0
    ha = by_name["historical-average"]
    assert ha["true_mean"] > 0 and ha["level"] > 0 and ha["windows"] > 0
    assert "| small | 0 | historical-average |" in capsys.readouterr().out


def test_main__the_flow_oracle_forecasts_the_sums_closer_than_the_calendar(
    tmp_path: Path,
) -> None:
    """``flow-oracle`` (the scenario's own wave flow) is measured like a predictor, and it is
    the bound: its level is about right and its WMAPE below historical-average's."""
    out = tmp_path / "level.json"
    argv = ["--maps", "small", "--seeds", "0", "--predictors", "flow-oracle",
            "historical-average", "--stride", "20", "--json", str(out)]  # fmt: skip
    assert main(argv) == 0
    by_name = {r["predictor"]: r for r in json.loads(out.read_text())}
    oracle = by_name["flow-oracle"]
    assert 0.9 < oracle["level"] < 1.1
    assert oracle["wmape"] < 0.5 * by_name["historical-average"]["wmape"]


def test_main__train_loss_reaches_the_fit_and_the_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import benchmarks.runs
    import predictors

    losses: list[str] = []

    def fake_fit(predictor: str, past: Any, horizon: int, **kwargs: str) -> tuple[object, str]:
        losses.append(kwargs["train_loss"])
        model = predictors.make("zero")
        model.fit(past)
        return model, "fake"

    monkeypatch.setattr(benchmarks.runs, "fitted_predictor", fake_fit)
    out = tmp_path / "level.json"
    argv = ["--maps", "small", "--seeds", "0", "--predictors", "zero", "--stride", "200",
            "--train-loss", "poisson", "--json", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert losses == ["poisson"]
    assert json.loads(out.read_text())[0]["train_loss"] == "poisson"


def test_main__predictor_option_reaches_the_predictor_and_the_row(tmp_path: Path) -> None:
    out = tmp_path / "level.json"
    argv = ["--maps", "small", "--seeds", "0", "--predictors", "moving-average", "--stride",
            "200", "--predictor-option", "input_frames=1", "--json", str(out)]  # fmt: skip
    assert main(argv) == 0
    one = json.loads(out.read_text())[0]
    assert one["options"] == {"input_frames": 1}
    argv = ["--maps", "small", "--seeds", "0", "--predictors", "last-value", "--stride", "200",
            "--json", str(out)]  # fmt: skip
    assert main(argv) == 0  # a 1-frame moving average is last-value
    assert json.loads(out.read_text())[0]["wmape"] == one["wmape"]
    with pytest.raises(SystemExit):
        main(["--predictor-option", "input_frames"])
