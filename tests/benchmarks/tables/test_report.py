"""``warehouse-bench report``: the results page from results stores, its paired comparison
checked by hand, its determinism, its errors, and the committed ``docs/results.md``."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

from benchmarks.cli import main
from benchmarks.tables.leaderboard import policy_groups
from benchmarks.tables.report import load_stores, oracle_shares, paired_reductions, render_report
from benchmarks.tables.store import cell_key

ROOT = Path(__file__).resolve().parents[3]


def _row(policy: str, seed: int, mpt: float, run: int = 0, **extra: object) -> dict:
    config = {"kind": "simulate", "map": "small", "load": "moderate", "flow": "wave",
              "seed": seed, "run": run, "policy": policy, **extra}  # fmt: skip
    metrics = {"err": 0.5, "err_pickup": 0.2, "mpt_min": mpt, "mtr": 0.01}
    return {"key": cell_key(config), "config": config, "metrics": metrics,
            "git_commit": "a" * 40, "version": "0.1.0",
            "finished_at": "2026-12-23T10:00:00+00:00", "wall_s": 30.0}  # fmt: skip


def _store(tmp_path: Path) -> Path:
    rows = [
        _row("null-km", 10, 2.0), _row("null-km", 11, 4.0),
        _row("hybrid-km", 10, 1.0, predictor="p", horizon=10),
        _row("hybrid-km", 11, 3.0, predictor="p", horizon=10),
        _row("oracle-km", 10, 0.8, horizon=10), _row("oracle-km", 11, 2.4, horizon=10),
    ]  # fmt: skip
    path = tmp_path / "store" / "results.jsonl"
    path.parent.mkdir()
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def test_paired_reductions__per_scenario_then_mean_and_interval_by_hand(tmp_path: Path) -> None:
    ((_, rows, _),) = load_stores([_store(tmp_path)])
    (group,) = policy_groups(rows)
    paired = paired_reductions(group)
    # hybrid-km: 100 (1 - 1/2) = 50 and 100 (1 - 3/4) = 25 -> mean 37.5; sd 17.678, n 2,
    # t(0.975, 1) = 12.706: half-width 12.706 * 17.678 / sqrt(2) = 158.83
    mean, ci, n = paired["hybrid-km (p) h=10"]
    assert (mean, n) == (37.5, 2)
    assert ci == pytest.approx(158.83, abs=0.01)
    # oracle-km: 60 and 40 -> 50; null-km against itself: 0
    assert paired["oracle-km h=10"][0] == pytest.approx(50.0)
    assert paired["null-km"][:2] == (0.0, 0.0)


def test_report__dwell_km_in_a_group_adds_the_paired_column_against_it(tmp_path: Path) -> None:
    store = _store(tmp_path)
    dwell = [_row("dwell-km", 10, 1.25), _row("dwell-km", 11, 3.75)]
    with store.open("a") as handle:
        handle.write("".join(json.dumps(r) + "\n" for r in dwell))
    ((_, rows, _),) = load_stores([store])
    (group,) = policy_groups(rows)
    against = paired_reductions(group, control_label="dwell-km")
    # hybrid-km: 100 (1 - 1/1.25) = 20 and 100 (1 - 3/3.75) = 20 -> 20 ± 0
    assert against["hybrid-km (p) h=10"][:2] == pytest.approx((20.0, 0.0))
    out = tmp_path / "r.md"
    assert main(["report", "--results", str(store), "--out", str(out), "--no-plots"]) == 0
    text = out.read_text()
    assert "| Policy | MPT (min) | MPT vs null-km (%) | MPT vs dwell-km (%) |" in text
    assert "| hybrid-km (p) h=10 | 2.00 ± 12.71 | 37.5 ± 158.8 | 20.0 ± 0.0 |" in text
    # without dwell-km the column is absent (the pages made before it stay as they were)
    (tmp_path / "b").mkdir()
    assert main(["report", "--results", str(_store(tmp_path / "b")), "--out", str(out),
                 "--no-plots"]) == 0  # fmt: skip
    assert "vs dwell-km" not in out.read_text()


def test_report__page_names_store_commit_command_and_share_of_the_oracle(tmp_path: Path) -> None:
    store = _store(tmp_path)
    out = tmp_path / "page" / "results.md"
    assert main(["report", "--results", str(store.parent), "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith(f"# Results\n\n```bash\nwarehouse-bench report --results {store.parent}")
    assert f"| `{store}` | 6 | aaaaaaa | 0.1.0 | 2026-12-23 | 3 | - |" in text
    # MPT mean over the two scenarios 2.0 (1.0, 3.0); share 37.5 / 50 = 75 %
    assert "| hybrid-km (p) h=10 | 2.00 ± 12.71 | 37.5 ± 158.8 | 75 % |" in text
    assert "| oracle-km h=10 (reference) |" in text
    (png,) = (out.parent / "img").glob("results-*.png")
    assert f"]({png.relative_to(out.parent).as_posix()})" in text
    again = tmp_path / "page" / "again.md"
    assert main(["report", "--results", str(store.parent), "--out", str(again)]) == 0
    assert again.read_text() == text.replace(str(out), str(again))  # byte for byte otherwise


def test_report__a_cut_line_left_by_a_resumed_sweep_is_skipped_and_named(tmp_path: Path) -> None:
    store = _store(tmp_path)
    lines = store.read_text().splitlines(keepends=True)
    # killed mid-write after two rows, then resumed: the cut line stays, closed by a newline
    store.write_text("".join(lines[:2]) + '{"key": "cut sho\n' + "".join(lines[2:]))
    out = tmp_path / "r.md"
    assert main(["report", "--results", str(store), "--out", str(out), "--no-plots"]) == 0
    text = out.read_text()
    assert f"| `{store}` | 6 | aaaaaaa | 0.1.0 | 2026-12-23 | 3 | 3 |" in text
    assert "![" not in text  # --no-plots: no plot named


def test_paired_reductions__runs_of_a_seed_are_averaged_first(tmp_path: Path) -> None:
    rows = [
        _row("null-km", 10, 2.0), _row("null-km", 10, 4.0, run=1),
        _row("null-km", 11, 2.0), _row("null-km", 11, 2.0, run=1),
        _row("x", 10, 1.0), _row("x", 10, 2.0, run=1),  # seed 10: 1.5 against 3.0 -> 50
        _row("x", 11, 1.0), _row("x", 11, 1.0, run=1),  # seed 11: 1.0 against 2.0 -> 50
    ]  # fmt: skip
    (group,) = policy_groups(rows)
    assert paired_reductions(group)["x"] == (50.0, 0.0, 2)


def test_oracle_shares__against_the_oracle_of_the_same_horizon_and_blank_for_a_loss() -> None:
    rows = [
        _row("null-km", 10, 2.0),
        _row("oracle-km", 10, 1.0, horizon=5),  # 50 % at h=5
        _row("oracle-km", 10, 1.5, horizon=10),  # 25 % at h=10
        _row("hybrid-km", 10, 1.5, predictor="p", horizon=5),  # 25 %: half the h=5 oracle
        _row("hybrid-km", 10, 1.8, predictor="p", horizon=10),  # 10 %: 40 % of the h=10 one
        _row("classic-km", 10, 1.9),  # no horizon: against the default (h=10) oracle
        _row("greedy", 10, 4.0),  # loses to null-km: no share
        _row("hybrid-km", 10, 1.6, predictor="p", horizon=15),  # no oracle at h=15
    ]
    (group,) = policy_groups(rows)
    shares = oracle_shares(group, paired_reductions(group))
    assert shares == pytest.approx({
        "oracle-km h=5": 100.0, "oracle-km h=10": 100.0, "null-km": 0.0,
        "hybrid-km (p) h=5": 50.0, "hybrid-km (p) h=10": 40.0, "classic-km": 20.0,
    })  # fmt: skip


def test_report__a_policy_on_other_scenarios_is_its_own_group_and_a_nan_is_a_dash(
    tmp_path: Path,
) -> None:
    rows = [_row("null-km", 10, 2.0), _row("null-km", 11, 4.0), _row("late", 12, 1.0)]
    predict = {"kind": "predict", "dataset": "d", "days": 1.0, "epochs": 1, "seed": 0,
               "predictor": "p", "flow": "wave"}  # fmt: skip
    rows.append({"key": cell_key(predict), "config": predict,
                 "metrics": {"h3": {"mae": 1.0, "wmape": None}}})  # fmt: skip
    path = tmp_path / "results.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    titles = [g.title for g in policy_groups(rows)]
    assert titles == [
        "small, moderate load, wave flow: scenarios 10-11 x runs 0",
        "small, moderate load, wave flow: scenarios 12 x runs 0",
    ]
    out = tmp_path / "r.md"
    assert main(["report", "--results", str(path), "--out", str(out), "--no-plots"]) == 0
    assert "| p | - | - |" in out.read_text()


def test_report__a_dirty_tree_stays_visible_in_the_commit(tmp_path: Path) -> None:
    row = _row("null-km", 10, 2.0)
    row["git_commit"] = "b" * 40 + "+dirty"
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps(row) + "\n")
    text = render_report(load_stores([path]), "c", tmp_path / "r.md", plots=False)
    assert "| bbbbbbb+dirty |" in text


def test_report__missing_results_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["report", "--results", str(tmp_path / "none"), "--out", "x.md"]) == 2
    assert "no results at" in capsys.readouterr().err


def test_report__committed_results_page_is_the_output_of_its_command(tmp_path: Path) -> None:
    """docs/results.md re-rendered from the committed stores is the committed page."""
    page = ROOT / "docs" / "results.md"
    committed = page.read_text()
    first = committed.split("```bash\n", 1)[1].split("\n", 1)[0]
    words = shlex.split(first)
    assert words[:2] == ["warehouse-bench", "report"] and "--out" in words
    results = words[words.index("--results") + 1 : words.index("--out")]
    stores = load_stores([ROOT / r for r in results])
    assert all(rows for _, rows, _ in stores)
    text = render_report(
        [(f.relative_to(ROOT), rows, skipped) for f, rows, skipped in stores],
        first,
        tmp_path / "docs" / "results.md",
        plots="--no-plots" not in words,
    )
    assert text == committed


def test_report__tdtgcns_ablation_is_paired_with_the_full_model_per_budget(tmp_path: Path) -> None:
    def cell(predictor: str, seed: int, wmape: float, epochs: int = 200) -> dict:
        config = {"kind": "predict", "dataset": "synthetic-bb", "flow": "wave", "days": 60.0,
                  "epochs": epochs, "max_windows": 4000, "patience": 8, "seed": 0,
                  "train_seed": seed, "predictor": predictor}  # fmt: skip
        metrics = {f"h{h}": {"mae": wmape, "rmse": wmape, "wmape": wmape} for h in (3, 15)}
        return {"key": cell_key(config), "config": config, "metrics": metrics,
                "git_commit": "a" * 40, "version": "0.1.0"}  # fmt: skip

    rows = [cell("tdtgcn", 0, 0.30), cell("tdtgcn", 1, 0.32)]
    rows += [cell("tdtgcn-no-dwt", 0, 0.33), cell("tdtgcn-no-dwt", 1, 0.33)]
    # Another budget (20 epochs) of the same seeds: paired within itself, not with the above.
    rows += [cell("tdtgcn", 0, 0.40, 20), cell("tdtgcn-no-dwt", 0, 0.35, 20)]
    rows += [cell("tdtgcn-no-fft", 0, 0.50, 20), cell("tdtgcn", 0, 0.60, 7)]  # 7: no variant
    path = tmp_path / "ablation" / "results.jsonl"
    path.parent.mkdir()
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    text = render_report(load_stores([path]), "cmd", tmp_path / "r.md", plots=False)
    section = text.split("## TDTGCN ablation, paired with the full model\n", 1)[1]
    short, long = section.split("### synthetic-bb (wave flow, 60 days, 20 epochs")[1].split(
        "### synthetic-bb (wave flow, 60 days, 200 epochs"
    )
    # Pairs +0.03 and +0.01: mean +0.02, half-width 12.706 * 0.01414 / 1.414 = 0.127.
    assert "| tdtgcn-no-dwt | 0,1 | 0.330 ± 0.000 | +0.020 ± 0.127 |" in long
    assert "| tdtgcn-no-dwt | 0 | 0.350 | -0.050 |" in short  # 0.35 - 0.40, its own pair
    assert "| tdtgcn-no-fft | 0 | 0.500 | +0.100 |" in short
    assert "7 epochs" not in section  # a budget without variants has no section
    without = render_report(load_stores([_store(tmp_path)]), "cmd", tmp_path / "r.md", plots=False)
    assert "TDTGCN ablation, paired" not in without  # no variants: no section
