"""The Markdown formatter and the table renderers against hand-written tables: marks, widths,
averages over runs and scenarios, missing metrics, cut runs, Table II's skill column."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks.tables.formatting import Cell, mark_best, markdown_table, natural_key
from benchmarks.tables.render import render_table3
from benchmarks.tables.store import cell_key


def test_mark_best__lowest_is_bold_next_is_underlined_ties_share() -> None:
    assert mark_best([3.0, 1.0, 2.0]) == ["", "best", "second"]
    assert mark_best([1.0, 1.0, 2.0, None]) == ["best", "best", "second", ""]
    assert mark_best([None, float("nan"), 5.0]) == ["", "", "best"]
    assert mark_best([]) == []


def _row(policy: str, seed: int, err: float, mpt: float, mtr: float, **extra: object) -> dict:
    config = {"table": "3", "kind": "simulate", "map": "small", "seed": seed, "run": 0}
    config.update({"policy": policy, **extra})
    return {
        "key": cell_key(config),
        "config": config,
        "metrics": {"err": err, "err_pickup": err / 2, "mpt_min": mpt, "mtr": mtr},
    }


def test_render_table3__matches_a_hand_written_table() -> None:
    hybrid = {"predictor": "historical-average", "horizon": 5}
    rows = [
        _row("classic-km", 0, 0.30, 5.0, 0.0),
        _row("classic-km", 1, 0.32, 5.2, 0.0),
        _row("null-km", 0, 0.30, 4.5, 0.0),
        _row("null-km", 1, 0.30, 4.7, 0.0),
        _row("hybrid-km", 0, 0.28, 4.0, 0.001, **hybrid),
        _row("hybrid-km", 1, 0.30, 4.2, 0.003, **hybrid),
        _row("greedy", 0, 0.40, 20.0, 0.0),
        _row("greedy", 1, 0.40, 20.0, 0.0),
        _row("oracle-km", 0, 0.27, 3.9, 0.0005, horizon=5),
        _row("oracle-km", 1, 0.27, 3.9, 0.0005, horizon=5),
        _row("clairvoyant-km", 0, 0.27, 2.0, 0.0, horizon=5),
        _row("clairvoyant-km", 1, 0.27, 2.0, 0.0, horizon=5),
    ]
    header, body = render_table3(rows, ["small"])
    # By hand: two values a, a + d have mean a + d/2 and a 95 % half-width
    # t(0.975, 1) * sd / sqrt(2) = 12.706 * (d / sqrt 2) / sqrt 2 = 6.353 d.
    # ERR d = 2 -> 12.71; ERR (pickup) d = 1 -> 6.35; MPT d = 0.2 -> 1.27; MTR d = 0.2 -> 1.27.
    # Ranked: classic-km, null-km, hybrid-km; greedy and the bounds are references (italics).
    expected = """\
| Metric | Policy | small - | small h=5 |
|:---|:---|---:|---:|
| ERR (%) | classic-km | 31.00 ± 12.71 |  |
|  | null-km | <u>30.00 ± 0.00</u> |  |
|  | hybrid-km (historical-average) |  | **29.00 ± 12.71** |
|  | greedy | *40.00 ± 0.00* |  |
|  | oracle-km |  | *27.00 ± 0.00* |
|  | clairvoyant-km |  | *27.00 ± 0.00* |
| ERR (pickup) (%) | classic-km | 15.50 ± 6.35 |  |
|  | null-km | <u>15.00 ± 0.00</u> |  |
|  | hybrid-km (historical-average) |  | **14.50 ± 6.35** |
|  | greedy | *20.00 ± 0.00* |  |
|  | oracle-km |  | *13.50 ± 0.00* |
|  | clairvoyant-km |  | *13.50 ± 0.00* |
| MPT (min) | classic-km | 5.10 ± 1.27 |  |
|  | null-km | <u>4.60 ± 1.27</u> |  |
|  | hybrid-km (historical-average) |  | **4.10 ± 1.27** |
|  | greedy | *20.00 ± 0.00* |  |
|  | oracle-km |  | *3.90 ± 0.00* |
|  | clairvoyant-km |  | *2.00 ± 0.00* |
| MTR (%) | classic-km | **0.00 ± 0.00** |  |
|  | null-km | **0.00 ± 0.00** |  |
|  | hybrid-km (historical-average) |  | <u>0.20 ± 1.27</u> |
|  | greedy | *0.00 ± 0.00* |  |
|  | oracle-km |  | *0.05 ± 0.00* |
|  | clairvoyant-km |  | *0.00 ± 0.00* |
| MPT vs null-km (%) | classic-km | <u>-10.87 ± 3.00</u> |  |
|  | hybrid-km (historical-average) |  | **10.87 ± 3.00** |
|  | greedy | *-334.99 ± 120.15* |  |
|  | oracle-km |  | *15.18 ± 23.43* |
|  | clairvoyant-km |  | *56.50 ± 12.02* |
"""
    # The paired rows by hand, 100 (1 - policy / null-km) per seed against null-km's 4.5, 4.7:
    # classic-km -11.11, -10.64 (mean -10.87, d = 0.47 -> 6.353 d = 3.00); hybrid-km +11.11,
    # +10.64; greedy -344.44, -325.53 (d = 18.91 -> 120.15); oracle-km 13.33, 17.02 (d = 3.69
    # -> 23.43); clairvoyant-km 55.56, 57.45 (d = 1.89 -> 12.02). Higher is better there; no
    # dwell-km rows, so no "vs dwell-km" block.
    assert markdown_table(header, body, left=2) == expected


def test_markdown_table__rejects_a_row_of_the_wrong_width() -> None:
    assert markdown_table(["a", "b"], [["x", Cell("1", 1.0, "best")]]) == (
        "| a | b |\n|:---|---:|\n| x | **1** |\n"
    )
    with pytest.raises(ValueError, match="row has 1 entries, the header 2"):
        markdown_table(["a", "b"], [["x"]])


def test_render__a_missing_metric_shows_a_dash_and_the_run_count(tmp_path: Path) -> None:
    rows = [
        _row("classic-km", 0, 0.30, 5.0, 0.0),
        _row("classic-km", 1, 0.32, 5.2, 0.0),
        _row("classic-km", 2, 0.31, 5.1, 0.0),
        _row("hybrid-km", 0, 0.28, 4.0, 0.001, predictor="x", horizon=5),
        _row("hybrid-km", 1, 0.29, 4.1, 0.001, predictor="x", horizon=5),
        _row("hybrid-km", 2, 0.29, 4.1, 0.001, predictor="x", horizon=5),
    ]
    rows[4]["metrics"]["mpt_min"] = None  # NaN in the store: no task delivered in that run
    _, body = render_table3(rows, ["small"])
    mpt_hybrid = next(r for r in body if r[0] == "" and r[1].startswith("hybrid") and
                      "(n=2)" in r[3].render())  # fmt: skip
    assert mpt_hybrid[3].text.startswith("4.05 ± ") and mpt_hybrid[3].mark == "best"
    from benchmarks.tables.render import render_table4

    _, table4 = render_table4(rows)
    assert [r[0] for r in table4] == ["classic-km", "hybrid-km (x) h=5"]


def test_aggregate__averages_each_scenarios_runs_before_the_interval() -> None:
    from benchmarks.tables.render import aggregate as _aggregate

    rows = []
    for seed, errs in ((0, (0.30, 0.32)), (1, (0.34, 0.36))):
        for run, err in enumerate(errs):
            row = _row("classic-km", seed, err, 5.0, 0.0)
            row["config"]["run"] = run
            rows.append(row)
    mean, ci, n = _aggregate(rows)[("small", "classic-km", None)]["err"]
    # Scenario means 31 and 35: mean 33, sd 2 sqrt 2, half-width 12.706 * 2 sqrt 2 / sqrt 2.
    assert (mean, n) == (pytest.approx(33.0), 2)
    assert ci == pytest.approx(12.7062 * 2.0, rel=1e-4)
    # One scenario: the interval is over its runs.
    mean, ci, n = _aggregate(rows[:2])[("small", "classic-km", None)]["err"]
    assert (mean, n) == (pytest.approx(31.0), 2) and ci == pytest.approx(12.7062, rel=1e-4)


def test_render__a_cell_with_an_undelivered_task_is_flagged(tmp_path: Path) -> None:
    from benchmarks.tables.render import render_table4
    from benchmarks.tables.render import write_table as _write

    rows = [_row("classic-km", 0, 0.30, 5.0, 0.0), _row("greedy", 0, 0.40, 9.0, 0.0)]
    rows[1]["metrics"].update(tasks_delivered=90, tasks_total=100, truncated=True)
    table = render_table4(rows)
    texts = {r[0]: r[1].text for r in table[1]}
    assert texts == {"classic-km": "30.00", "greedy": "40.00 †"}
    md = _write(tmp_path, "table4", "t", table, rows, [], left=1)
    assert "† some runs of this cell were cut" in md


def test_render_table2__skill_against_historical_average_rank_and_the_papers_wmape() -> None:
    from benchmarks.tables.render import render_table2

    def row(name: str, wmape: float) -> dict:
        metrics = {f"h{h}": {"mae": wmape, "rmse": wmape, "wmape": wmape} for h in (3, 5, 10, 15)}
        return {"config": {"dataset": "synthetic-tg", "predictor": name}, "metrics": metrics}

    header, body = render_table2(
        [
            row("historical-average", 0.5),
            row("flow-oracle", 0.1),
            row("tdtgcn", 0.4),
            row("stgcn", 0.6),
        ]
    )
    assert header[2:6] == ["H3 MAE", "H3 RMSE", "H3 WMAPE", "H3 skill"]
    assert header[-3:] == ["rank", "paper H3 WMAPE", "paper H15 WMAPE"]
    by_name = {r[1]: r for r in body}
    assert by_name["tdtgcn"][5].text == "+0.200"  # 1 - 0.4 / 0.5
    assert by_name["stgcn"][5].text == "-0.200"
    assert by_name["historical-average"][5].text == "+0.000"
    # Ranked by mean WMAPE; flow-oracle reads the generator and is not ranked.
    assert [by_name[n][-3] for n in ("tdtgcn", "historical-average", "stgcn", "flow-oracle")] == [
        "1", "2", "3", "-"
    ]  # fmt: skip
    assert by_name["tdtgcn"][-2:] == ["0.2036", "0.5644"]  # the paper's TG row of "ours"
    assert by_name["stgcn"][-2:] == ["-", "-"]  # the paper's rows are the +embed variants


def test_natural_key__orders_numbers_by_value_and_keeps_text_order_between_them() -> None:
    titles = [
        "seed 10",
        "seed 2",
        "seed 2b",
        "alpha",
        "seed 02",
        "0.5 days",
        "10 days",
        "0.25 days",
    ]
    assert sorted(titles, key=natural_key) == [
        "0.25 days",
        "0.5 days",
        "10 days",
        "alpha",
        "seed 02",
        "seed 2",
        "seed 2b",
        "seed 10",
    ]
    assert natural_key("a1b22.5") == (("a", 1.0, "b", 22.5, ""), "a1b22.5")
    # Exponents, as ``:g`` writes a large budget, read as part of the number.
    assert sorted(["1e+06 s", "5e+05 s", "10800 s"], key=natural_key) == [
        "10800 s",
        "5e+05 s",
        "1e+06 s",
    ]
    assert natural_key("2.5E-3x") == (("", 0.0025, "x"), "2.5E-3x")
    # An e that does not sit between a number and digits is text: labels and units stay apart.
    assert natural_key("h3 epochs") == (("h", 3.0, " epochs"), "h3 epochs")
    assert natural_key("3epochs") == (("", 3.0, "epochs"), "3epochs")
    assert natural_key("e2-w1000") == (("e", 2.0, "-w", 1000.0, ""), "e2-w1000")
    # A title that ends where another goes on with a number compares without a type error.
    assert sorted(["a1 2", "a1 "], key=natural_key) == ["a1 ", "a1 2"]
