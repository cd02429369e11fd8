"""Table II's converged protocol: training seeds, patience, what stopped each fit."""

from __future__ import annotations

import dataclasses

import pytest

from benchmarks.tables.cells import stop_reason
from benchmarks.tables.leaderboard import rank_predictors
from benchmarks.tables.plans import SCALES, plan_table2
from benchmarks.tables.table2 import merge_train_seeds, render_table2
from predictors.base import FitReport


def _row(name: str, wmape: float, **metrics: object) -> dict:
    per = {f"h{h}": {"mae": wmape, "rmse": wmape, "wmape": wmape} for h in (3, 5, 10, 15)}
    config = {"dataset": "synthetic-tg", "predictor": name, "kind": "predict", "days": 60.0}
    config.update(epochs=200, max_windows=4000, patience=8)
    return {"config": config, "metrics": {**per, **metrics}}


def test_plan_table2__train_seeds_and_patience_enter_the_learned_cells_only() -> None:
    scale = dataclasses.replace(
        SCALES["smoke"],
        predict_train_seeds=(0, 1, 2),
        predict_patience=8,
        predict_time_budget_s=600.0,
        profiles=("synthetic-bb",),
    )
    cells = plan_table2(scale, ["historical-average", "stgcn"])
    stgcn = [c for c in cells if c["predictor"] == "stgcn"]
    assert [c["train_seed"] for c in stgcn] == [0, 1, 2]
    assert {c["seed"] for c in stgcn} == {0}  # the same data set for every training seed
    assert all(c["patience"] == 8 and c["time_budget_s"] == 600.0 for c in stgcn)
    (average,) = [c for c in cells if c["predictor"] == "historical-average"]
    assert not {"train_seed", "patience", "time_budget_s"} & set(average)
    assert {c["dataset"] for c in cells} == {"synthetic-bb"}


def test_plan_table2__without_the_protocol_keeps_the_earlier_keys() -> None:
    cells = plan_table2(SCALES["smoke"], ["stgcn"])
    assert len(cells) == 3  # one per data set
    assert not {"train_seed", "patience", "time_budget_s"} & set(cells[0])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"predict_patience": 0}, "predict_patience"),
        ({"predict_train_seeds": (1, 1)}, "predict_train_seeds"),
        ({"predict_train_seeds": (-1,)}, "predict_train_seeds"),
        ({"predict_time_budget_s": 0.0}, "predict_time_budget_s"),
        ({"profiles": ("synthetic-xx",)}, "profiles"),
        ({"profiles": ()}, "profiles"),
    ],
)
def test_scale__rejects_a_bad_table2_protocol(change: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(SCALES["smoke"], **change)


def test_stop_reason__names_what_ended_the_fit() -> None:
    assert stop_reason(FitReport("m", epochs=12, best_epoch=4, stopped_early=True)) == (
        "early stopping"
    )
    assert stop_reason(FitReport("m", epochs=3, best_epoch=3, out_of_time=True)) == "time budget"
    assert stop_reason(FitReport("m", epochs=200, best_epoch=190)) == "epoch cap"
    assert stop_reason(FitReport("historical-average")) == "-"


def test_render_table2__means_over_train_seeds_with_their_interval_and_the_fit() -> None:
    rows = [
        _row("historical-average", 0.5, epochs_run=0, stopped="-", fit_seconds=0.0),
        _row("tdtgcn", 0.4, epochs_run=12, stopped="early stopping", fit_seconds=60.0),
        _row("tdtgcn", 0.6, epochs_run=20, stopped="epoch cap", fit_seconds=180.0),
    ]
    header, body = render_table2(rows)
    assert header[2] == "seeds" and header[-3:] == ["epochs", "stopped by", "min per fit"]
    by_name = {r[1]: r for r in body}
    tdtgcn = by_name["tdtgcn"]
    assert tdtgcn[2] == "2"
    # mean 0.5; half-width t(0.975, 1) * s / sqrt(2) = 12.7062 * 0.141421 / 1.414214 = 1.2706
    assert tdtgcn[5].text == "0.5000 ± 1.2706"
    assert tdtgcn[6].text == "+0.000"  # the skill of the mean: 1 - 0.5 / 0.5
    assert tdtgcn[-3:] == ["12-20", "early stopping, epoch cap", "2.0"]  # (60 + 180) / 2 s
    assert by_name["historical-average"][2] == "1"
    assert by_name["historical-average"][5].text == "0.5000"  # one run: no interval
    assert by_name["historical-average"][-3:] == ["-", "-", "-"]


def test_render_table2__one_run_per_model_keeps_the_earlier_layout() -> None:
    header, _ = render_table2([_row("historical-average", 0.5), _row("tdtgcn", 0.4)])
    assert header[2] == "H3 MAE" and header[-1] == "paper H15 WMAPE"


def test_merge_train_seeds__keeps_the_order_of_first_appearance() -> None:
    merged = merge_train_seeds([_row("b", 0.2), _row("a", 0.1), _row("b", 0.4)])
    assert [(e["predictor"], len(e["runs"])) for e in merged] == [("b", 2), ("a", 1)]
    assert merged[0]["metrics"]["h3"]["wmape"][0] == pytest.approx(0.3)


def test_rank_predictors__averages_a_models_training_seeds_in_one_entry() -> None:
    ranked = rank_predictors([_row("tdtgcn", 0.4), _row("tdtgcn", 0.6), _row("stgcn", 0.45)])
    (budget,) = ranked
    assert "patience 8" in budget
    entries = {e["predictor"]: e for e in ranked[budget]}
    assert entries["tdtgcn"]["seeds"] == 2
    assert entries["tdtgcn"]["wmape"] == pytest.approx(0.5)
    assert [e["predictor"] for e in ranked[budget]] == ["stgcn", "tdtgcn"]
