"""Table II's converged protocol: training seeds, patience, what stopped each fit."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from benchmarks.cli import main
from benchmarks.tables.cells import flow_fields
from benchmarks.tables.leaderboard import rank_predictors
from benchmarks.tables.plans import SCALES, plan_table2
from benchmarks.tables.store import cell_key
from benchmarks.tables.table2 import merge_train_seeds, render_table2
from predictors.base import FitReport

ROOT = Path(__file__).resolve().parents[3]


def _row(name: str, wmape: float, train_seed: int | None = None, **metrics: object) -> dict:
    per = {f"h{h}": {"mae": wmape, "rmse": wmape, "wmape": wmape} for h in (3, 5, 10, 15)}
    config = {"dataset": "synthetic-tg", "predictor": name, "kind": "predict", "days": 60.0}
    config.update(epochs=200, max_windows=4000, patience=8, seed=0)
    if train_seed is not None:
        config["train_seed"] = train_seed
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


def test_plan_table2__without_the_protocol_keeps_the_keys_of_the_committed_store() -> None:
    stored = {
        json.loads(line)["key"]
        for line in (ROOT / "docs" / "stores" / "table2-smoke" / "results.jsonl").open()
    }
    cells = plan_table2(SCALES["smoke"], ["historical-average", "stgcn", "stgcn"])
    assert len(cells) == 6  # one per data set and model; a name given twice is one row
    for cell in cells:
        cell.update(flow_fields("wave"))  # as the tables command adds it
        assert cell_key(cell) in stored


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"predict_patience": 0}, "predict_patience"),
        ({"predict_train_seeds": (1, 1)}, "predict_train_seeds"),
        ({"predict_train_seeds": (-1,)}, "predict_train_seeds"),
        ({"predict_time_budget_s": 0.0}, "predict_time_budget_s"),
        ({"profiles": ("synthetic-xx",)}, "profiles"),
        ({"profiles": ()}, "profiles"),
        ({"profiles": ("synthetic-tg", "synthetic-tg")}, "profiles"),
    ],
)
def test_scale__rejects_a_bad_table2_protocol(change: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(SCALES["smoke"], **change)


def test_fit_report__stop_reason_names_what_ended_the_fit() -> None:
    assert FitReport("m", epochs=12, best_epoch=4, stopped_early=True).stop_reason == (
        "early stopping"
    )
    assert FitReport("m", epochs=3, best_epoch=3, out_of_time=True).stop_reason == "time budget"
    assert FitReport("m", epochs=200, best_epoch=190).stop_reason == "epoch cap"
    assert FitReport("historical-average").stop_reason == "-"


def test_render_table2__means_over_train_seeds_with_their_interval_and_the_fit() -> None:
    rows = [
        _row("historical-average", 0.5, epochs_run=0, stopped="-", fit_seconds=0.0),
        _row(
            "tdtgcn",
            0.4,
            0,
            epochs_run=12,
            stopped="early stopping",
            train_seconds=60.0,
            train_cpu_seconds=90.0,
        ),
        _row(
            "tdtgcn",
            0.6,
            1,
            epochs_run=20,
            stopped="epoch cap",
            train_seconds=180.0,
            train_cpu_seconds=210.0,
        ),
    ]
    header, body = render_table2(rows)
    assert header[2] == "seeds"
    assert header[-4:] == ["epochs", "stopped by", "min per fit", "CPU min per fit"]
    by_name = {r[1]: r for r in body}
    tdtgcn = by_name["tdtgcn"]
    assert tdtgcn[2] == "2"
    # mean 0.5; half-width t(0.975, 1) * s / sqrt(2) = 12.7062 * 0.141421 / 1.414214 = 1.2706
    assert tdtgcn[5].text == "0.5000 ± 1.2706"
    assert tdtgcn[6].text == "+0.000"  # the skill of the mean: 1 - 0.5 / 0.5
    # (60 + 180) / 2 s of wall time, (90 + 210) / 2 s of CPU time
    assert tdtgcn[-4:] == ["12-20", "early stopping, epoch cap", "2.0", "2.5"]
    assert by_name["historical-average"][2] == "1"
    assert by_name["historical-average"][5].text == "0.5000"  # one run: no interval
    assert by_name["historical-average"][-4:] == ["-", "-", "-", "-"]


def test_render_table2__cpu_minutes_need_every_seeds_figure() -> None:
    fit = {"epochs_run": 9, "stopped": "early stopping", "train_seconds": 120.0}
    rows = [
        _row("stgcn", 0.4, 0, **fit, train_cpu_seconds=300.0),
        _row("stgcn", 0.5, 1, **fit, train_cpu_seconds=None),  # resumed from an old last.pt
        _row("tdtgcn", 0.3, 0, **fit, train_cpu_seconds=330.0),
    ]
    header, body = render_table2(rows)
    assert header[-2:] == ["min per fit", "CPU min per fit"]
    by_name = {r[1]: r for r in body}
    assert by_name["stgcn"][-2:] == ["2.0", "-"]
    assert by_name["tdtgcn"][-2:] == ["2.0", "5.5"]
    # No row records CPU seconds (every store before the figure existed): no column for it.
    header, body = render_table2([_row("stgcn", 0.4, 0, **fit), _row("stgcn", 0.5, 1, **fit)])
    assert header[-3:] == ["epochs", "stopped by", "min per fit"]
    assert body[0][-3:] == ["9", "early stopping", "2.0"]


def test_render_table2__one_run_per_model_keeps_the_earlier_layout() -> None:
    header, _ = render_table2([_row("historical-average", 0.5), _row("tdtgcn", 0.4)])
    assert header[2] == "H3 MAE" and header[-1] == "paper H15 WMAPE"


def test_merge_train_seeds__keeps_the_order_of_first_appearance() -> None:
    merged = merge_train_seeds([_row("b", 0.2, 0), _row("a", 0.1), _row("b", 0.4, 1)])
    assert [(e["predictor"], len(e["runs"])) for e in merged] == [("b", 2), ("a", 1)]
    assert merged[0]["metrics"]["h3"]["wmape"][0] == pytest.approx(0.3)


def test_rank_predictors__averages_a_models_training_seeds_in_one_entry() -> None:
    ranked = rank_predictors([_row("tdtgcn", 0.4, 0), _row("tdtgcn", 0.6, 1), _row("stgcn", 0.45)])
    (budget,) = ranked
    assert "patience 8" in budget
    entries = {e["predictor"]: e for e in ranked[budget]}
    assert entries["tdtgcn"]["seeds"] == 2
    assert entries["tdtgcn"]["wmape"] == pytest.approx(0.5)
    assert [e["predictor"] for e in ranked[budget]] == ["stgcn", "tdtgcn"]


def test_render_table2__a_zero_calendar_wmape_gives_no_skill_instead_of_failing() -> None:
    _, body = render_table2([_row("historical-average", 0.0), _row("tdtgcn", 0.4)])
    assert {r[1]: r[5].text for r in body} == {"historical-average": "-", "tdtgcn": "-"}


def test_render_table2__a_figure_some_seeds_lack_says_how_many_it_averages() -> None:
    full, partial = _row("tdtgcn", 0.4, 0), _row("tdtgcn", 0.6, 1)
    del partial["metrics"]["h3"]["mae"]
    _, body = render_table2([_row("historical-average", 0.5), full, partial])
    tdtgcn = {r[1]: r for r in body}["tdtgcn"]
    assert tdtgcn[3].text == "0.4000 (1 of 2)"  # H3 MAE from the one run that has it
    assert tdtgcn[5].text == "0.5000 ± 1.2706"  # H3 WMAPE from both


def test_render_table2__marks_and_ranks_the_means_over_seeds() -> None:
    rows = [
        _row("historical-average", 0.8),
        _row("stgcn", 0.3, 0),
        _row("stgcn", 0.5, 1),  # mean 0.4
        _row("tdtgcn", 0.35, 0),
        _row("tdtgcn", 0.35, 1),  # mean 0.35: best
    ]
    _, body = render_table2(rows)
    by_name = {r[1]: r for r in body}
    assert by_name["tdtgcn"][5].mark == "best" and by_name["stgcn"][5].mark == "second"
    assert by_name["tdtgcn"][6].text == "+0.562"  # 1 - 0.35 / 0.8
    assert [by_name[n][-3] for n in ("tdtgcn", "stgcn", "historical-average")] == ["1", "2", "3"]


def test_merge_train_seeds__a_row_stored_twice_counts_once() -> None:
    row = _row("tdtgcn", 0.4)
    row["key"] = "k"
    (entry,) = merge_train_seeds([row, dict(row)])
    assert len(entry["runs"]) == 1


def test_rank_predictors__ablation_variants_rank_beside_the_full_model_in_their_own_group() -> None:
    from benchmarks.tables.leaderboard import ABLATION_GROUP

    rows = [
        _row("tdtgcn", 0.40, 0),
        _row("tdtgcn", 0.42, 1),
        _row("graph-wavenet", 0.39),
        _row("tdtgcn-no-fft", 0.38),
        _row("tdtgcn-no-dwt", 0.45),
    ]
    ranked = rank_predictors(rows)
    budget, ablation = sorted(ranked)
    assert ablation == budget + ABLATION_GROUP
    assert [e["predictor"] for e in ranked[budget]] == ["graph-wavenet", "tdtgcn"]
    assert [e["predictor"] for e in ranked[ablation]] == [
        "tdtgcn-no-fft",
        "tdtgcn",
        "tdtgcn-no-dwt",
    ]
    assert ranked[ablation][1]["seeds"] == 2 and ranked[ablation][1]["wmape"] == pytest.approx(0.41)
    # A budget without variants has no ablation group; one with variants only, no other group.
    assert list(rank_predictors(rows[:3])) == [budget]
    assert list(rank_predictors(rows[3:])) == [ablation]
    assert [e["predictor"] for e in rank_predictors(rows[3:])[ablation]] == [
        "tdtgcn-no-fft",
        "tdtgcn-no-dwt",
    ]


def test_rank_predictors__a_runs_baselines_rank_with_its_learned_models() -> None:
    # The converged run stores its baselines without the learned cells' patience.
    baseline = _row("last-value", 0.45, num_parameters=0)
    del baseline["config"]["patience"]
    learned = _row("tdtgcn", 0.40, 0, num_parameters=1000)
    ranked = rank_predictors([baseline, learned])
    (budget,) = ranked
    assert "patience 8" in budget
    assert [e["predictor"] for e in ranked[budget]] == ["tdtgcn", "last-value"]
    # Scored on other test windows, the baseline is another run's: its group stays apart.
    other = _row("last-value", 0.45, num_parameters=0)
    del other["config"]["patience"]
    other["config"]["max_eval_windows"] = 512
    assert len(rank_predictors([other, learned])) == 2


def test_rank_predictors__runs_of_one_title_on_other_data_seeds_stay_apart_and_say_why() -> None:
    # Two stores read together: the same budget, another data set seed. Before, the second
    # run's seed-0 cell silently replaced the first's.
    first = _row("tdtgcn", 0.40, 0)
    second = _row("tdtgcn", 0.60, 0)
    second["config"]["seed"] = 7
    ranked = rank_predictors([first, second, _row("stgcn", 0.5)])
    assert len(ranked) == 2
    by_seed = {
        title: [(e["predictor"], e["wmape"]) for e in entries] for title, entries in ranked.items()
    }
    (seed0,) = [t for t in by_seed if "data seed 0" in t]
    (seed7,) = [t for t in by_seed if "data seed 7" in t]
    assert seed0.endswith("patience 8, data seed 0)")
    assert by_seed[seed0] == [("tdtgcn", pytest.approx(0.40)), ("stgcn", pytest.approx(0.5))]
    assert by_seed[seed7] == [("tdtgcn", pytest.approx(0.60))]
    # Other test windows are named the same way; a single run keeps its plain title.
    third = _row("tdtgcn", 0.5, 0)
    third["config"]["max_eval_windows"] = 512
    titles = sorted(rank_predictors([first, third]))
    assert [t.rsplit(", ", 1)[1] for t in titles] == ["512 test windows)", "all test windows)"]
    (plain,) = rank_predictors([first])
    assert plain.endswith("patience 8)")
    # Each run's baselines (stored without the patience) join that run's group only.
    baseline = _row("last-value", 0.7, num_parameters=0)
    del baseline["config"]["patience"]
    baseline["config"]["seed"] = 7
    for learned in (first, second):
        learned["metrics"]["num_parameters"] = 1000
    joined = rank_predictors([first, second, baseline])
    assert sorted((t[-12:], [e["predictor"] for e in es]) for t, es in joined.items()) == [
        ("data seed 0)", ["tdtgcn"]),
        ("data seed 7)", ["tdtgcn", "last-value"]),
    ]
    # Two values worded alike (no limit stored as None and as 0) stay two groups, numbered.
    zero = _row("tdtgcn", 0.5, 0)
    zero["config"]["max_eval_windows"] = 0
    assert sorted(rank_predictors([first, zero])) == [
        plain[:-1] + ", all test windows)",
        plain[:-1] + ", all test windows, run 2)",
    ]


def test_rank_predictors__orders_budgets_by_the_numbers_in_their_titles() -> None:
    # Text order put "data seed 10" before "data seed 2" and "200 epochs" before "5 epochs".
    seeds = []
    for data_seed in (10, 2):
        row = _row("tdtgcn", 0.4, 0)
        row["config"]["seed"] = data_seed
        seeds.append(row)
    assert [t.rsplit(", ", 1)[1] for t in rank_predictors(seeds)] == [
        "data seed 2)",
        "data seed 10)",
    ]
    short = _row("tdtgcn", 0.4, 0)
    short["config"]["epochs"] = 5
    titles = list(rank_predictors([_row("tdtgcn", 0.4, 0), short]))
    assert [t.split(", ")[2] for t in titles] == ["5 epochs", "200 epochs"]


def test_leaderboard__ablation_prefix_names_exactly_the_registrys_variants() -> None:
    import predictors
    from benchmarks.tables.leaderboard import ABLATION_PREFIX
    from predictors.registry import TDTGCN_ABLATIONS

    named = {n for n in predictors.available() if n.startswith(ABLATION_PREFIX)}
    assert named == set(TDTGCN_ABLATIONS) and named


def test_rank_predictors__the_same_training_seed_in_two_stores_counts_once() -> None:
    default = _row("tdtgcn", 0.4)  # a cell without train_seed: trained with the data's seed 0
    seeded = [_row("tdtgcn", w, i) for i, w in enumerate((0.4, 0.5, 0.6))]
    (entries,) = rank_predictors([default, *seeded]).values()
    assert entries[0]["seeds"] == 3


def test_tables__table2_flags_refuse_bad_values_with_the_flag_named(
    capsys: pytest.CaptureFixture[str],
) -> None:
    for argv in (["--patience", "0"], ["--time-budget", "nan"], ["--profiles", "synthetic-x"]):
        with pytest.raises(SystemExit):
            main(["tables", "--table", "2", *argv])
        err = capsys.readouterr().err
        assert f"argument {argv[0]}" in err


def test_predict_cell__trains_with_the_cells_protocol_and_records_what_stopped_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import numpy as np

    import benchmarks.predict
    from benchmarks.predict import Scored
    from benchmarks.tables.cells import execute

    seen = {}

    def fake_fit_and_score(model, dataset, config, horizons, **kwargs):
        seen["config"] = config
        report = FitReport(
            "stgcn",
            epochs=11,
            best_epoch=3,
            stopped_early=True,
            train_seconds=42.0,
            train_cpu_seconds=63.0,
            train_loss=(0.5, 0.4),
            val_loss=(0.45, 0.41),
        )
        empty = np.zeros((0, 1, 1))
        return Scored(report, 1.5, np.zeros(0, dtype=int), empty, empty, {3: {"wmape": 0.4}})

    monkeypatch.setattr(benchmarks.predict, "fit_and_score", fake_fit_and_score)
    cell = plan_table2(
        dataclasses.replace(
            SCALES["smoke"],
            dataset_days=2.0,
            predict_patience=8,
            predict_train_seeds=(7,),
            predict_time_budget_s=90.0,
            profiles=("synthetic-bb",),
        ),
        ["stgcn"],
    )[0]
    metrics, _ = execute({**cell, **flow_fields("wave")}, tmp_path)
    config = seen["config"]
    assert (config.seed, config.patience, config.time_budget_s) == (7, 8, 90.0)
    assert metrics["stopped"] == "early stopping" and metrics["epochs_run"] == 11
    assert metrics["train_seconds"] == 42.0 and metrics["fit_seconds"] == 1.5
    assert metrics["train_cpu_seconds"] == 63.0
    # The learning curves, for benchmarks.studies.fit_curves (JSON lists).
    assert metrics["train_loss"] == [0.5, 0.4] and metrics["val_loss"] == [0.45, 0.41]


def test_predict_cell__trains_a_plugin_from_its_own_training_settings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A plug-in's registered learning rate reaches its Table II fit; the cell's protocol
    (epochs, windows, seed) still overrides what the cell sets."""
    import numpy as np

    import benchmarks.predict
    from benchmarks.predict import Scored
    from benchmarks.tables.cells import execute

    seen = {}

    def fake_fit_and_score(model, dataset, config, horizons, **kwargs):
        seen["config"] = config
        empty = np.zeros((0, 1, 1))
        return Scored(FitReport(model.name), 0.0, np.zeros(0, dtype=int), empty, empty, {})

    monkeypatch.setattr(benchmarks.predict, "fit_and_score", fake_fit_and_score)
    plugin = "tests.benchmarks.plugin_example:make_predictor"
    scale = dataclasses.replace(SCALES["smoke"], dataset_days=2.0, profiles=("synthetic-bb",))
    cell = plan_table2(scale, [plugin])[0]
    execute({**cell, **flow_fields("wave")}, tmp_path)
    config = seen["config"]
    assert (config.lr, config.weight_decay) == (3e-4, 0.0)  # the plug-in's own
    assert (config.epochs, config.max_windows) == (cell["epochs"], cell["max_windows"])
    assert (config.seed, config.mc_samples) == (cell["seed"], 0)
