"""The leaderboard's layout: the default flow and load first, one row per policy at its
defaults; variants, other loads and the legacy flow in sections of their own."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.cli import main
from benchmarks.tables.leaderboard import policy_groups, render_leaderboard
from benchmarks.tables.store import cell_key


def _sim(policy: str, mpt: float, *, load: str | None = "moderate", flow: str = "wave",
         **extra: object) -> list[dict]:  # fmt: skip
    rows = []
    for seed in (10, 11):
        config = {"kind": "simulate", "map": "small", "seed": seed, "run": 0, "policy": policy,
                  "flow": flow, **({"load": load} if load else {}), **extra}  # fmt: skip
        metrics = {"err": 0.5, "err_pickup": 0.2, "mpt_min": mpt, "mtr": 0.0}
        rows.append({"key": cell_key(config), "config": config, "metrics": metrics})
    return rows


def _predict(name: str, flow: str, wmape: float) -> dict:
    config = {"kind": "predict", "dataset": "synthetic-bb", "days": 60.0, "epochs": 5,
              "max_windows": 1000, "seed": 0, "predictor": name, "flow": flow}  # fmt: skip
    metrics = {"h3": {"mae": 1.0, "rmse": 1.0, "wmape": wmape}}
    return {"key": cell_key(config), "config": config, "metrics": metrics}


ROWS = [
    *_sim("null-km", 1.0),
    *_sim("classic-km", 1.2),
    *_sim("hybrid-km", 0.8, predictor="p", horizon=10, history_days=7.0),
    *_sim("hybrid-km", 0.9, predictor="p", horizon=5, history_days=7.0),  # a variant
    *_sim("hybrid-km", 0.7, predictor="p", horizon=10, history_days=7.0, options={"x": 1}),
    *_sim("oracle-km", 0.5, horizon=10),
    *_sim("null-km", 3.0, load="heavy"),
    *_sim("null-km", 2.0, flow="poisson"),
    _predict("p", "wave", 0.4),
    _predict("q", "poisson", 0.6),
]


def _section(text: str, heading: str) -> str:
    return text.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]


def test_leaderboard__leads_with_the_default_flow_and_load_at_default_settings() -> None:
    text = render_leaderboard(ROWS)
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    assert headings == [
        "## Policies: wave flow, moderate load",
        "## Predictors: wave flow",
        "## Variants: other horizons, options and ablation variants",
        "## Other loads, fleets and traffic",
        "## Legacy Poisson flow",
    ]
    lead = _section(text, "Policies: wave flow, moderate load")
    assert "### small, moderate load, wave flow: scenarios 10-11 x runs 0" in lead
    names = [line.split(" | ")[1] for line in lead.splitlines() if line.startswith("| ")][1:]
    assert names == ["hybrid-km (p, 7 days) h=10", "null-km", "classic-km", "oracle-km h=10"]
    variants = _section(text, "Variants: other horizons, options and ablation variants")
    assert "| 1 | hybrid-km (p, 7 days) h=10 [x=1] | **0.70** |" in variants
    assert "| 2 | hybrid-km (p, 7 days) h=5 | <u>0.90</u> |" in variants
    assert "null-km" not in variants
    assert "### small, heavy load, wave flow" in _section(text, "Other loads, fleets and traffic")
    legacy = _section(text, "Legacy Poisson flow")
    assert "### small, moderate load, poisson flow" in legacy and "| 1 | q |" in legacy
    assert "| 1 | p |" in _section(text, "Predictors: wave flow")


def test_policy_groups__a_group_knows_its_map_load_flow_and_defaults() -> None:
    groups = {g.title: g for g in policy_groups(ROWS)}
    lead = groups["small, moderate load, wave flow: scenarios 10-11 x runs 0"]
    assert (lead.map, lead.load, lead.flow, lead.is_default_setting) == (
        "small", "moderate", "wave", True,
    )  # fmt: skip
    assert lead.defaults == {
        "null-km",
        "classic-km",
        "hybrid-km (p, 7 days) h=10",
        "oracle-km h=10",
    }
    assert not groups["small, heavy load, wave flow: scenarios 10-11 x runs 0"].is_default_setting


def test_leaderboard__two_cells_of_one_episode_that_disagree_keep_the_later_and_say_so() -> None:
    older = _sim("null-km", 1.0)
    newer = _sim("null-km", 1.0, table="5")  # same label and episodes, another key
    newer[0]["metrics"] = {**newer[0]["metrics"], "mpt_min": 1.5}  # seed 10 disagrees
    older[0].update(finished_at="2026-01-01T00:00:00+00:00", git_commit="aaaaaaa111")
    newer[0].update(finished_at="2026-02-01T00:00:00+00:00", git_commit="bbbbbbb222")
    for rows in ([*older, *newer], [*newer, *older]):  # whichever store is read first
        (group,) = policy_groups(rows)
        assert group.runs["null-km"][(10, 0)]["metrics"]["mpt_min"] == 1.5
        assert group.runs["null-km"][(11, 0)]["metrics"]["mpt_min"] == 1.0
        text = render_leaderboard(rows)
        listed = _section(text, "Disagreeing cells")
        assert "null-km, seed 10 run 0: kept MPT 1.5000 min (commit bbbbbbb" in listed
        assert "dropped MPT 1.0000 min (commit aaaaaaa" in listed
        assert "seed 11" not in listed  # the agreeing episode is not a disagreement
        assert "| null-km | 1.25 |" in text.replace("**", "")  # mean of 1.5 and 1.0


def test_leaderboard__cells_that_agree_are_one_episode_without_a_note() -> None:
    rows = [*_sim("null-km", 1.0), *_sim("null-km", 1.0, table="5")]
    (group,) = policy_groups(rows)
    assert len(group.runs["null-km"]) == 2
    assert "Disagreeing cells" not in render_leaderboard(rows)


def test_leaderboard_command__warns_on_stderr_of_each_disagreeing_cell(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    older = _sim("null-km", 1.0)
    newer = _sim("null-km", 1.0, table="5")
    newer[0]["metrics"] = {**newer[0]["metrics"], "mpt_min": 1.5}
    older[0].update(finished_at="2026-01-01T00:00:00+00:00", git_commit="aaaaaaa111")
    newer[0].update(finished_at="2026-02-01T00:00:00+00:00", git_commit="bbbbbbb222")
    store = tmp_path / "results.jsonl"
    store.write_text("".join(json.dumps(row) + "\n" for row in [*older, *newer]))
    assert main(["leaderboard", "--results", str(tmp_path), "--out", str(tmp_path / "L.md")]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "disagree" in line]
    assert len(warnings) == 1  # seed 11 agrees: no warning for it
    assert "null-km, seed 10 run 0" in warnings[0] and "bbbbbbb" in warnings[0]
    assert "Disagreeing cells" in (tmp_path / "L.md").read_text()


def test_leaderboard__committed_page_is_the_output_of_its_command() -> None:
    """LEADERBOARD.md is ``warehouse-bench leaderboard --results docs/stores --out
    LEADERBOARD.md`` (docs/reproducibility.md), byte for byte."""
    from benchmarks.tables.leaderboard import collect_rows

    root = Path(__file__).resolve().parents[3]
    command = "warehouse-bench leaderboard --results docs/stores --out LEADERBOARD.md"
    assert command in (root / "docs" / "reproducibility.md").read_text()
    rows = collect_rows(root / "docs" / "stores")
    assert render_leaderboard(rows) == (root / "LEADERBOARD.md").read_text()


def test_leaderboard__orders_a_hand_made_results_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def sim(policy: str, errs: tuple[float, ...], mpt: float, **extra: object) -> list[dict]:
        rows = []
        for run, err in enumerate(errs):
            config = {"kind": "simulate", "map": "small", "seed": 0, "run": run,
                      "policy": policy, **extra}  # fmt: skip
            rows.append({"key": cell_key(config), "config": config,
                         "metrics": {"err": err, "mpt_min": mpt, "mtr": 0.0}})  # fmt: skip
        return rows

    def pred(name: str, wmapes: tuple[float, float]) -> dict:
        config = {"kind": "predict", "dataset": "synthetic-tg", "days": 10.0, "epochs": 1,
                  "max_windows": 256, "seed": 0, "predictor": name}  # fmt: skip
        metrics = {"h3": {"mae": 1.0, "rmse": 1.0, "wmape": wmapes[0]},
                   "h15": {"mae": 2.0, "rmse": 2.0, "wmape": wmapes[1]}}  # fmt: skip
        return {"key": cell_key(config), "config": config, "metrics": metrics}

    rows = [
        *sim("A", (0.30, 0.30), 5.0),
        *sim("B", (0.30, 0.30), 4.0),  # lowest MPT: first
        *sim("C", (0.20, 0.40), 9.0),  # highest MPT: last
        *sim("hybrid-km", (0.25, 0.25), 4.5, predictor="p1", horizon=10, history_days=7.0),
        *sim("oracle-km", (0.10, 0.10), 1.0, horizon=10),  # the reference: listed, not ranked
        *sim("D", (0.01,), 0.1),  # run on run 0 only: not ranked against the others
        pred("p1", (0.5, 0.7)),  # mean 0.60
        pred("p2", (0.4, 0.9)),  # mean 0.65
        pred("flow-oracle", (0.1, 0.2)),  # reads the generator: a reference, not ranked
        *sim("B", (0.50, 0.50), 7.0, flow="wave"),  # another task flow: its own group
        *sim("residual-ppo:/tmp/x/run3/best_model.zip", (0.5, 0.5), 6.0, flow="wave"),
    ]
    path = tmp_path / "results.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"cut": ')
    assert main(["leaderboard", "--results", str(tmp_path)]) == 0
    text = (tmp_path / "LEADERBOARD.md").read_text()
    assert text in capsys.readouterr().out  # printed too
    both_runs = text.split("### small, poisson flow: scenarios 0 x runs 0-1")[1].split("###")[0]
    policy_rows = [
        line.split(" | ")[:2] for line in both_runs.splitlines() if line.startswith("| ")
    ]
    assert policy_rows[1:] == [
        ["| 1", "B"],
        ["| 2", "hybrid-km (p1, 7 days) h=10"],
        ["| 3", "A"],
        ["| 4", "C"],
        ["| ref", "oracle-km h=10"],
    ]
    assert "| 2 | hybrid-km (p1, 7 days) h=10 | <u>4.50</u> | - | 25.00 |" in both_runs
    assert "| ref | oracle-km h=10 | *1.00* | *-* | 10.00 | 0.00 | 2 |" in both_runs
    assert "| 4 | C | 9.00 | - | 30.00 | 0.00 | 2 |" in both_runs
    assert "### small, poisson flow: scenarios 0 x runs 0\n" in text
    assert "| 1 | D | **0.10** |" in text
    wave = text.split("### small, wave flow: scenarios 0 x runs 0-1")[1].split("###")[0]
    assert "| 1 | residual-ppo:run3/best_model.zip | **6.00** |" in wave  # folder and file
    assert "| 2 | B | <u>7.00</u> |" in wave and "| A |" not in wave
    assert "| 1 | p1 | **0.6000** |" in text and "| 2 | p2 | <u>0.6500</u> |" in text
    assert "| ref | flow-oracle | *0.1500* |" in text


def test_leaderboard__missing_results_folder_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["leaderboard", "--results", str(tmp_path / "nothing")]) == 2
    assert "run `warehouse-bench tables` first" in capsys.readouterr().err
    # A folder that is there but holds no cells: an error too, and no empty board written.
    (tmp_path / "notes.jsonl").write_text('{"not": "a cell"}\n')
    assert main(["leaderboard", "--results", str(tmp_path)]) == 2
    assert f"no stored cells at {tmp_path}" in capsys.readouterr().err
    assert not (tmp_path / "LEADERBOARD.md").exists()


def test_leaderboard__an_ablation_variant_is_its_own_entry_not_the_default(
    tmp_path: Path,
) -> None:
    def sim(seed: int, mpt: float, **extra: object) -> dict:
        config = {"kind": "simulate", "map": "small", "seed": seed, "run": 0,
                  "policy": "hybrid-km", "predictor": "p1", "horizon": 10,
                  "history_days": 7.0, **extra}  # fmt: skip
        return {"key": cell_key(config), "config": config,
                "metrics": {"err": 0.3, "mpt_min": mpt, "mtr": 0.0}}  # fmt: skip

    rows = [
        sim(0, 1.0, table="5"),
        sim(0, 2.0, table="6", variant="full redesign", options={}),  # the default itself
        sim(0, 3.0, table="6", variant="v0 + no sector lock", options={"sector_lock": False}),
        sim(0, 4.0, options={"leave_weight": 3.0}),  # an --option run
    ]
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert main(["leaderboard", "--results", str(tmp_path)]) == 0
    text = (tmp_path / "LEADERBOARD.md").read_text()
    assert "| hybrid-km (p1, 7 days) h=10 [v0 + no sector lock] | <u>3.00</u> |" in text
    assert "| hybrid-km (p1, 7 days) h=10 [leave_weight=3.0] | 4.00 |" in text
    assert "[full redesign]" not in text  # no options: the same entry as the default
    assert text.count("| hybrid-km (p1, 7 days) h=10 |") == 1
