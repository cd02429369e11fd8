"""TDTGCN's ablation paired with the full model seed by seed: by hand, and through the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.cli import main
from benchmarks.tables.table2_ablation import paired_ablation, render_table2_ablation


def _cell(predictor: str, seed: int, h3: float, h15: float, dataset: str = "synthetic-bb") -> dict:
    config = {"kind": "predict", "dataset": dataset, "predictor": predictor, "seed": 0}
    config["train_seed"] = seed
    metrics = {"h3": {"wmape": h3}, "h15": {"wmape": h15}, "epochs_run": 10 + seed}
    metrics["stopped"] = "early stopping"
    return {"config": config, "metrics": metrics}


ROWS = [
    _cell("tdtgcn", 0, 0.30, 0.50),
    _cell("tdtgcn", 1, 0.32, 0.52),
    _cell("tdtgcn", 2, 0.34, 0.54),
    _cell("tdtgcn-no-fft", 0, 0.31, 0.49),
    _cell("tdtgcn-no-fft", 1, 0.99, 0.99),  # stored again below: the later row counts
    _cell("tdtgcn-no-fft", 1, 0.35, 0.52),
    _cell("tdtgcn-no-fft", 5, 0.50, 0.60),  # no full model of seed 5: in the mean, not paired
    _cell("graph-wavenet", 0, 0.20, 0.40),  # not TDTGCN: left out
    _cell("tdtgcn-no-dwt", 0, 0.40, 0.60, dataset="synthetic-tg"),  # no full model there
    _cell("tdtgcn", 0, 0.25, 0.45, dataset="synthetic-ja"),
]


def test_paired_ablation__differences_per_shared_seed_then_mean_and_interval_by_hand() -> None:
    entries = paired_ablation(ROWS)
    # Table II's order of data sets (TG, JA, BB); TG has no full model to pair with.
    assert [(e["dataset"], e["predictor"]) for e in entries] == [
        ("synthetic-ja", "tdtgcn"),
        ("synthetic-bb", "tdtgcn"),
        ("synthetic-bb", "tdtgcn-no-fft"),
    ]
    full, no_fft = entries[1], entries[2]
    assert full["h3"]["delta"] is None and full["paired"] == []
    assert no_fft["seeds"] == [0, 1, 5] and no_fft["paired"] == [0, 1]
    # Its own mean over seeds 0, 1 and 5: (0.31 + 0.35 + 0.50) / 3 = 1.16 / 3.
    assert no_fft["h3"]["wmape"][0] == pytest.approx(1.16 / 3) and no_fft["h3"]["wmape"][2] == 3
    # Pairs at H3: 0.31 - 0.30 = +0.01, 0.35 - 0.32 = +0.03: mean 0.02, sd 0.01414, half-width
    # t(0.975, 1) sd / sqrt 2 = 12.706 * 0.01414 / 1.414 = 0.12706; worse on both.
    mean, half, n = no_fft["h3"]["delta"]
    assert (mean, n) == (pytest.approx(0.02), 2) and half == pytest.approx(0.12706, rel=1e-3)
    assert no_fft["h3"]["worse"] == 2
    # At H15: 0.49 - 0.50 = -0.01 and 0.52 - 0.52 = 0: mean -0.005, worse on neither.
    assert no_fft["h15"]["delta"][0] == pytest.approx(-0.005) and no_fft["h15"]["worse"] == 0
    assert no_fft["epochs"] == (10, 15) and no_fft["stopped"] == ["early stopping"]


def test_render_table2_ablation__signed_differences_and_the_count_of_worse_seeds() -> None:
    header, body, _ = render_table2_ablation(ROWS)
    assert header == [
        "Data set", "Variant", "seeds", "H3 WMAPE", "H3 vs full", "H15 WMAPE", "H15 vs full",
        "worse at H3", "epochs", "stopped by",
    ]  # fmt: skip
    bb_full, no_fft = body[1], body[2]
    assert bb_full[:2] == ["synthetic-bb", "tdtgcn (full model)"] and bb_full[4] == "-"
    assert no_fft[:3] == ["", "tdtgcn-no-fft", "0,1 (+5)"]  # seed 5: in its mean, not paired
    assert no_fft[4] == "+0.020 ± 0.127" and no_fft[6] == "-0.005 ± 0.064"
    assert no_fft[7:] == ["2 of 2", "10-15", "early stopping"]
    assert body[0][3] == "0.250" and body[0][7] == "-"  # one seed: its figure, no pair
    # Under a title that names the data set, the same rows without the "Data set" column.
    header_alone, body_alone, _ = render_table2_ablation(ROWS, with_dataset=False)
    assert header_alone == header[1:] and body_alone == [row[1:] for row in body]


def test_tables__table2_with_ablation_variants_writes_the_paired_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import numpy as np

    import benchmarks.predict
    from benchmarks.predict import Scored
    from predictors.base import FitReport

    def fake_fit_and_score(model, dataset, config, horizons, **kwargs):
        # A scripted score per model and seed: the variant 0.01 worse at every horizon.
        wmape = 0.3 + 0.01 * (model.name != "tdtgcn") + 0.001 * config.seed
        report = FitReport(model.name, epochs=4, best_epoch=2, stopped_early=True)
        empty = np.zeros((0, 1, 1))
        per = {h: {"mae": wmape, "rmse": wmape, "wmape": wmape} for h in horizons}
        return Scored(report, 0.0, np.zeros(0, dtype=int), empty, empty, per)

    monkeypatch.setattr(benchmarks.predict, "fit_and_score", fake_fit_and_score)
    args = ["tables", "--table", "2", "--scale", "smoke", "--dataset-days", "2", "--epochs", "4"]
    args += ["--patience", "8", "--profiles", "synthetic-bb", "--train-seeds", "0", "1"]
    args += ["--workers", "1", "--no-plots", "--no-progress", "--out", str(tmp_path)]
    assert main([*args, "--predictors", "tdtgcn"]) == 0
    assert not (tmp_path / "table2_ablation.md").exists()  # no variant: no ablation table
    assert main([*args, "--predictors", "tdtgcn", "tdtgcn-no-fft"]) == 0
    text = (tmp_path / "table2_ablation.md").read_text()
    saved = json.loads((tmp_path / "table2_ablation.json").read_text())["results"]
    # Again without the variant, into the same folder: the former ablation files go.
    assert main([*args, "--predictors", "tdtgcn", "--render-only"]) == 0
    assert not any(tmp_path.glob("table2_ablation.*"))
    assert "| synthetic-bb | tdtgcn (full model) | 0,1 | 0.300 ± 0.006 | - |" in text
    assert "|  | tdtgcn-no-fft | 0,1 | 0.310 ± 0.006 | +0.010 ± 0.000 |" in text
    assert "| 2 of 2 | 4 | early stopping |" in text
    assert [e["predictor"] for e in saved] == ["tdtgcn", "tdtgcn-no-fft"]
