"""``warehouse-bench tables`` / ``leaderboard``: sweeps through the CLI, resume after a kill, the
results store, the Markdown formatter against hand-written tables, the leaderboard order."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from benchmarks.cli import main
from benchmarks.tables.formatting import Cell, mark_best, markdown_table
from benchmarks.tables.plans import SCALES, plan_table3
from benchmarks.tables.render import render_table3
from benchmarks.tables.store import ResultsStore, cell_key
from benchmarks.tables.sweep import run_cells

ROOT = Path(__file__).resolve().parents[3]


def _lines(path: Path) -> list[dict]:
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


# ------------------------------------------------------------------------------------ store
def test_store__appends_with_provenance_and_ignores_a_half_written_line(tmp_path: Path) -> None:
    store = ResultsStore(tmp_path / "r.jsonl")
    row = store.append(
        "3", "simulate", {"map": "small", "seed": 4}, {"err": 0.3, "x": float("nan")}
    )
    assert row["seed"] == 4 and row["metrics"] == {"err": 0.3, "x": None}
    assert {"version", "git_commit", "finished_at", "python"} <= set(row)
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", row["git_commit"])
    # A kill in the middle of a write leaves a line without its end.
    with (tmp_path / "r.jsonl").open("a") as handle:
        handle.write('{"key": "{\\"map\\":\\"small\\",\\"seed\\":5}", "metr')
    reread = ResultsStore(tmp_path / "r.jsonl")
    assert len(reread.load()) == 1 and reread.skipped_lines == [2]
    assert cell_key({"seed": 4, "map": "small"}) in reread
    # The next append starts a fresh line: the cut one stays ignored, the new one is read.
    reread.append("3", "simulate", {"map": "small", "seed": 5}, {"err": 0.2})
    final = ResultsStore(tmp_path / "r.jsonl")
    assert len(final.load()) == 2 and final.skipped_lines == [2]
    assert final.get(cell_key({"map": "small", "seed": 5}))["metrics"] == {"err": 0.2}


def test_store__pinned_provenance_is_the_one_every_later_row_records(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import benchmarks.tables.store as store_module

    monkeypatch.setattr(store_module, "git_commit", lambda: "a" * 40)
    store = ResultsStore(tmp_path / "r.jsonl")
    assert store.pin_provenance()["git_commit"] == "a" * 40
    monkeypatch.setattr(store_module, "git_commit", lambda: "b" * 40)  # HEAD moves mid-run
    first = store.append("2", "predict", {"seed": 0}, {"err": 0.1})
    second = store.append("2", "predict", {"seed": 1}, {"err": 0.2})
    assert first["git_commit"] == second["git_commit"] == "a" * 40
    # Unpinned, a store reads it at its first append.
    late = ResultsStore(tmp_path / "other.jsonl").append("2", "predict", {"seed": 0}, {"e": 1})
    assert late["git_commit"] == "b" * 40


def test_store__garbage_and_foreign_lines_are_skipped_not_fatal(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text('not json\n{"no_key": 1}\n[1, 2]\n\n')
    store = ResultsStore(path)
    assert store.load() == {} and store.skipped_lines == [1, 2, 3]


# ------------------------------------------------------------------------------- formatting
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


# --------------------------------------------------------------------------- sweeps via CLI
SMALL_SWEEP = [
    "--maps", "small", "--scenarios", "1", "--horizons", "5",
    "--predictor", "historical-average", "--no-progress",
]  # fmt: skip


@pytest.mark.slow  # about a minute: run with -m slow (the default suite stays under 10 minutes)
def test_tables__smoke_sweep_of_all_three_tables_through_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["tables", "--table", "2", "3", "4", "--out", str(tmp_path), "--workers", "2"]
    args += [*SMALL_SWEEP, "--runs", "2", "--lifelong-days", "0.1"]
    args += ["--predictors", "historical-average", "last-value", "zero"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "## Table II" in printed and "## Table III" in printed and "## Table IV" in printed
    for stem in ("table2", "table3", "table4"):
        for ext in ("md", "csv", "json"):
            assert (tmp_path / f"{stem}.{ext}").stat().st_size > 0
    for png in ("table3_horizon.png", "maps.png", "table2_flow_synthetic-tg.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = ResultsStore(tmp_path / "results.jsonl").rows()
    # Table II: 3 data sets x 3 predictors; Table III: 6 policies x 2 runs; Table IV: 6 policies.
    assert sorted(r["table"] for r in rows) == ["2"] * 9 + ["3"] * 12 + ["4"] * 6
    assert all(r["config"]["load"] == "moderate" for r in rows if r["table"] == "3")
    assert all(re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", r["git_commit"]) for r in rows)
    assert all(r["version"] not in ("", "unknown") for r in rows)
    # The table shows the mean of the stored runs.
    classic = [r["metrics"]["err"] for r in rows if r["config"].get("policy") == "classic-km"
               and r["table"] == "3"]  # fmt: skip
    table3 = json.loads((tmp_path / "table3.json").read_text())
    record = next(r for r in table3["results"] if r["policy"] == "classic-km")
    assert record["err"]["n"] == 2
    assert record["err"]["mean"] == pytest.approx(100 * sum(classic) / 2)
    md = (tmp_path / "table3.md").read_text()
    assert f"{100 * sum(classic) / 2:.2f} ± " in md
    assert "commit " + rows[0]["git_commit"] in md
    csv_lines = (tmp_path / "table3.csv").read_text().splitlines()
    assert all(line.split(",")[0] for line in csv_lines)  # group column filled on every row
    # The zero predictor forecasts 0 everywhere: its MAE is the test part's mean count and its
    # WMAPE exactly 1 (sum |0 - y| / sum y).
    table2 = json.loads((tmp_path / "table2.json").read_text())["results"]
    assert {r["config"]["predictor"] for r in table2} == {
        "historical-average",
        "last-value",
        "zero",
    }
    zero = [r["metrics"] for r in table2 if r["config"]["predictor"] == "zero"]
    assert all(m[f"h{h}"]["wmape"] == pytest.approx(1.0) for m in zero for h in (3, 5, 10, 15))
    assert "*1.0000*" in (tmp_path / "table2.md").read_text()  # a reference row, in italics
    # Table IV: a long run each, with its daily flow.
    lifelong = [r for r in rows if r["table"] == "4"]
    assert {r["config"]["policy"] for r in lifelong} == {
        "greedy", "classic-km", "null-km", "hybrid-km", "oracle-km", "clairvoyant-km"
    }  # fmt: skip
    assert all(r["config"]["scenario"] == "lifelong-0.1d" for r in lifelong)
    # A second run computes nothing and gives the same tables.
    before = (tmp_path / "table3.md").read_text()
    assert main(args) == 0
    assert "0 cells run, 12 already stored" in capsys.readouterr().err
    assert (tmp_path / "table3.md").read_text() == before
    assert len(_lines(tmp_path / "results.jsonl")) == len(rows)


def test_tables__render_only_writes_the_stored_cells_and_runs_none(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["tables", "--table", "2", "--out", str(tmp_path), "--no-plots", *SMALL_SWEEP]
    assert main([*base, "--predictors", "zero"]) == 0  # 3 cells: zero on the 3 profiles
    stored = _lines(tmp_path / "results.jsonl")
    capsys.readouterr()
    assert main([*base, "--predictors", "zero", "last-value", "--render-only"]) == 0
    assert "table II: 3 of 6 cells not stored yet, not run (--render-only)" in (
        capsys.readouterr().err
    )
    assert _lines(tmp_path / "results.jsonl") == stored  # nothing ran
    table2 = json.loads((tmp_path / "table2.json").read_text())["results"]
    assert {r["config"]["predictor"] for r in table2} == {"zero"}
    assert "zero" in (tmp_path / "table2.md").read_text()


def test_tables__resumes_after_a_kill_without_recomputing_or_losing_cells(tmp_path: Path) -> None:
    args = ["tables", "--table", "3", "--out", str(tmp_path), "--workers", "1", *SMALL_SWEEP]
    store = tmp_path / "results.jsonl"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "benchmarks.cli", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if store.exists() and len(_lines(store)) >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = _lines(store)
    assert 2 <= len(before) < 7, "the sweep must be cut in the middle"
    with store.open("a") as handle:  # and a row half-written when the kill came
        handle.write('{"key": "{\\"kind\\":\\"simulate\\"')
    assert main(args) == 0
    after = _lines(store)
    assert len(after) == 7  # 4 + 3 cells of one horizon, each exactly once
    assert len({r["key"] for r in after}) == 7
    assert after[: len(before)] == before  # the finished cells were kept, not redone


def test_tables__learned_predictor_trains_once_per_scenario_and_is_reused(tmp_path: Path) -> None:
    scale = dataclasses.replace(
        SCALES["smoke"],
        maps=("small",),
        scenarios=1,
        runs=1,
        train_epochs=1,
        train_windows=32,
        history_days=1.0,
    )
    trains, sims = plan_table3(scale, "stgcn", horizons=(5, 10))
    assert len(trains) == 1 and len(sims) == 10
    hybrid = [c for c in sims if c["policy"] == "hybrid-km"]
    assert {c["checkpoint"] for c in hybrid} == {
        "checkpoints/small-preset-moderate-seed0-stgcn-e1-w32-d1-mse.pt"
    }
    store = ResultsStore(tmp_path / "results.jsonl")
    assert run_cells(trains, store, tmp_path, progress=False).ran == 1
    checkpoint = tmp_path / hybrid[0]["checkpoint"]
    assert checkpoint.exists()
    report = run_cells(
        [c for c in sims if c["policy"] in ("classic-km", "hybrid-km")],
        store,
        tmp_path,
        progress=False,
    )
    assert report.ran == 3 and not report.failed
    rows = [store.get(cell_key(c)) for c in hybrid]
    assert all(r is not None and r["metrics"]["tasks_delivered"] == 6398 for r in rows)
    # Stored: nothing runs again; a deleted checkpoint is trained again.
    assert run_cells(trains, store, tmp_path, progress=False).skipped == 1
    checkpoint.unlink()
    assert run_cells(trains, store, tmp_path, progress=False).ran == 1 and checkpoint.exists()


def test_tables__a_failing_cell_is_reported_and_the_others_are_stored(tmp_path: Path) -> None:
    def flaky(cell: dict, out: object) -> tuple[dict, float]:
        if cell["seed"] == 1:
            raise ValueError("boom")
        return {"err": 0.1 * cell["seed"]}, 0.0

    cells = [{"table": "3", "kind": "simulate", "seed": s} for s in range(3)]
    store = ResultsStore(tmp_path / "r.jsonl")
    report = run_cells(cells, store, tmp_path, progress=False, execute=flaky)
    assert report.ran == 2 and len(report.failed) == 1 and "boom" in report.failed[0][1]
    assert len(store) == 2
    again = run_cells(cells, store, tmp_path, progress=False, execute=flaky)
    assert again.skipped == 2 and len(again.failed) == 1  # only the failed one is retried


def test_tables__unknown_plugin_fails_with_a_clear_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["tables", "--table", "3", "--out", str(tmp_path), *SMALL_SWEEP]
    assert main([*args, "--policies", "no_such_module:make"]) == 2
    assert "module 'no_such_module' does not import" in capsys.readouterr().err
    assert main([*args, "--policies", "not-registered"]) == 2
    assert "unknown policy 'not-registered'" in capsys.readouterr().err


def test_tables__ray_backend_gives_the_local_result(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ray = pytest.importorskip("ray")
    scale = dataclasses.replace(SCALES["smoke"], maps=("small",), scenarios=1, runs=1)
    _, sims = plan_table3(scale, "historical-average", horizons=(5,))
    cells = [c for c in sims if c["policy"] in ("greedy", "classic-km")]
    local = ResultsStore(tmp_path / "local.jsonl")
    run_cells(cells, local, tmp_path, workers=2, progress=False)
    # run_cells starts a local Ray with num_cpus=workers itself (no RAY_ADDRESS) and stops it.
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    remote = ResultsStore(tmp_path / "ray.jsonl")
    report = run_cells(cells, remote, tmp_path, backend="ray", workers=2, progress=False)
    assert not ray.is_initialized()
    assert report.ran == 2
    for cell in cells:
        a, b = local.get(cell_key(cell)), remote.get(cell_key(cell))
        assert a is not None and b is not None
        drop = ("sim_wall_s",)
        assert {k: v for k, v in a["metrics"].items() if k not in drop} == {
            k: v for k, v in b["metrics"].items() if k not in drop
        }


# ------------------------------------------------------------------------------ leaderboard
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


def test_leaderboard__ranks_a_plugin_policy_run_through_tables(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plugin = "tests.benchmarks.plugin_example:make_policy"
    # Two workers: the plug-in resolves in fresh (spawned) worker processes too.
    args = ["tables", "--table", "3", "--out", str(tmp_path), "--workers", "2", *SMALL_SWEEP]
    assert main([*args, "--policies", plugin]) == 0
    assert main(["leaderboard", "--results", str(tmp_path)]) == 0
    text = (tmp_path / "LEADERBOARD.md").read_text()
    assert f"| {plugin} |" in text
    rows = ResultsStore(tmp_path / "results.jsonl").rows()
    by_policy = {r["config"]["policy"]: r["metrics"] for r in rows}
    # The plug-in is classic KM under another name: the same run, the same numbers.
    assert by_policy[plugin]["err"] == by_policy["classic-km"]["err"]


def test_leaderboard__missing_results_folder_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["leaderboard", "--results", str(tmp_path / "nothing")]) == 2
    assert "run `warehouse-bench tables` first" in capsys.readouterr().err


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


def test_quickstart__runs_with_a_statistical_predictor(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["quickstart", "--out", str(tmp_path), "--predictor", "historical-average"]
    assert main([*args, "--policies", "classic-km", "hybrid-km", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    labels = [r["policy_label"] for r in out["results"]]
    assert labels == ["classic-km", "hybrid-km (historical-average)"]
    assert out["results"][1]["predictor_parameters"] == 0


def test_tables__bad_overrides_and_duplicate_policies_fail_clearly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["tables", "--table", "3", "--out", str(tmp_path), *SMALL_SWEEP]
    assert main([*args, "--scenarios", "0"]) == 2
    assert "Scale.scenarios must be >= 1, got 0" in capsys.readouterr().err
    assert main([*args, "--policies", "hybrid-km"]) == 2
    assert "already in Tables III and IV" in capsys.readouterr().err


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


# ------------------------------------------------------------------------ Tables V and VI
def _load_row(policy: str, load: str, seed: int, mpt: float, **metrics: object) -> dict:
    config = {"table": "5", "kind": "simulate", "map": "small", "seed": seed, "run": 0}
    config.update(policy=policy, load=load)
    if policy == "hybrid-km":
        config.update(predictor="historical-average", horizon=10)
    elif policy in ("oracle-km", "clairvoyant-km"):
        config["horizon"] = 10
    values = {"mpt_min": mpt, "err_pickup": mpt / 10, "mtr": 0.01, "utilisation": 0.75}
    values.update(metrics)  # type: ignore[arg-type]
    return {"key": cell_key(config), "config": config, "metrics": values}


def test_table5__reductions_are_paired_per_scenario_by_hand() -> None:
    from benchmarks.tables.headroom import reductions, render_table5

    rows = [
        _load_row("classic-km", "moderate", 0, 0.8, utilisation=0.74),
        _load_row("classic-km", "moderate", 1, 0.8, utilisation=0.76),
        _load_row("null-km", "moderate", 0, 1.0),
        _load_row("null-km", "moderate", 1, 0.5),
        _load_row("oracle-km", "moderate", 0, 0.6),  # 40 % below its own null-km
        _load_row("oracle-km", "moderate", 1, 0.4),  # 20 % below
        _load_row("hybrid-km", "moderate", 0, 0.9, mtr=0.02),
        _load_row("hybrid-km", "moderate", 1, 0.45, mtr=0.02),
        _load_row("dwell-km", "moderate", 0, 0.8),  # hybrid 12.5 % below it, then 10 % above
        _load_row("dwell-km", "moderate", 1, 0.5),
    ]
    entry = reductions(rows)[("small", "moderate")]
    vs_dwell = entry["policies"]["hybrid-km (historical-average)"]["vs_dwell"]
    # 1 - 0.9 / 0.8 = -12.5 %, 1 - 0.45 / 0.5 = +10 %: mean -1.25, d = 22.5 -> 6.353 d = 142.9.
    assert vs_dwell[0] == pytest.approx(-1.25) and vs_dwell[1] == pytest.approx(142.94, rel=1e-3)
    assert entry["policies"]["dwell-km"]["vs_dwell"] is None
    assert entry["policies"]["dwell-km"]["mpt_min"][0] == pytest.approx(10.0)  # 20 % and 0 %
    mean, ci, n = entry["policies"]["oracle-km"]["mpt_min"]
    # Paired 40 and 20 %: mean 30 (not 1 - 0.5 / 0.75 = 33 % of the pooled means), half-width
    # t(0.975, 1) * sd / sqrt 2 = 12.706 * 14.142 / 1.414 = 127.06.
    assert (mean, n) == (pytest.approx(30.0), 2) and ci == pytest.approx(127.06, rel=1e-3)
    assert entry["policies"]["hybrid-km (historical-average)"]["mpt_min"][0] == pytest.approx(10.0)
    assert entry["utilisation"][0] == pytest.approx(75.0)
    assert entry["null_mpt"][0] == pytest.approx(0.75)
    header, body, records = render_table5(rows, ["small"], ["moderate", "saturated"])
    assert header[5:7] == ["MPT reduction (%)", "MPT vs dwell-km (%)"]
    assert [r[4] for r in body] == ["dwell-km", "hybrid-km (historical-average)", "oracle-km"]
    assert body[2][5].text == "30.0 ± 127.1"
    assert [body[0][6].text, body[1][6].text] == [
        "-",
        "-1.3 ± 142.9",
    ]  # -1.25 rounds away from zero in float
    assert records[2]["mtr_pct"]["mean"] == pytest.approx(1.0)
    assert records[1]["mpt_vs_dwell_pct"]["mean"] == pytest.approx(-1.25)


def test_table5_and_6__plans_cover_every_load_policy_and_variant() -> None:
    from benchmarks.tables.ablation import CHANGES, DWELL_VARIANT, plan_table6, variants
    from benchmarks.tables.plans import plan_table5

    scale = dataclasses.replace(SCALES["smoke"], maps=("small",), scenarios=2)
    trains, cells = plan_table5(scale, "historical-average")
    assert not trains  # a statistical predictor needs no training cell
    assert {c["load"] for c in cells} == {"light", "moderate", "heavy", "saturated"}
    assert len(cells) == 4 * 2 * 6  # classic, null, dwell, oracle, clairvoyant, hybrid (HA)
    assert sum(c["policy"] == "dwell-km" for c in cells) == 4 * 2
    learned_trains, learned_cells = plan_table5(scale, "stgcn")
    assert len(learned_trains) == 4 * 2 and len(learned_cells) == 4 * 2 * 7
    assert all("-moderate-" in c["checkpoint"] or c.get("load") != "moderate"
               for c in learned_cells if c.get("checkpoint"))  # fmt: skip
    table6 = plan_table6(["small"], [0], "moderate", "historical-average", 7.0)
    assert len(variants()) == 2 + 2 * len(CHANGES)
    # null-km and dwell-km once, then both policies per slot variant and the default.
    assert len(table6) == 2 + 2 * (len(variants()) + 1)
    default = [c for c in table6 if c.get("variant") == DWELL_VARIANT]
    # hybrid-km as it ships (the dwell floor), and oracle-km on the same floor.
    assert [c["options"] for c in default] == [{}, {"floor": "dwell"}]
    v0 = next(
        c for c in table6 if c.get("variant", "").startswith("v0 (") and c["policy"] == "oracle-km"
    )
    assert v0["options"]["sector_lock"] is True and v0["options"]["hold_s"] is None
    full = next(c for c in table6 if c.get("variant") == "full redesign")
    assert full["options"] == {"floor": "none"}  # the paper's slots, whose changes it measures


def test_table6__renders_paired_reductions_by_hand() -> None:
    from benchmarks.tables.ablation import DWELL_VARIANT, render_table6

    def row(policy: str, seed: int, mpt: float, variant: str | None = None) -> dict:
        config = {"table": "6", "kind": "simulate", "map": "small", "seed": seed, "run": 0}
        config.update(policy=policy, load="moderate")
        if variant:
            config.update(variant=variant, horizon=10, options={})
        if policy == "hybrid-km":
            config["predictor"] = "historical-average"
        return {"config": config, "metrics": {"mpt_min": mpt, "mtr": 0.01}}

    rows = [row("null-km", 0, 1.0), row("oracle-km", 0, 0.7, "full redesign")]
    rows += [row("dwell-km", 0, 0.8), row("hybrid-km", 0, 0.6, DWELL_VARIANT)]
    header, body, records = render_table6(rows, ["small"])
    first = next(i for i, r in enumerate(body) if r[0] == "full redesign")
    assert [c.text for c in body[first][2:]] == ["-", "-", "-", "-"]  # no hybrid-km row there
    line = body[first + 1]
    # 0.7 against null-km's 1.0: 30 %; against dwell-km's 0.8: 1 - 0.7 / 0.8 = 12.5 %.
    assert line[1] == "oracle-km" and [c.text for c in line[2:]] == ["0.70", "30.0", "12.5", "1.00"]
    assert header[2:] == [
        "small MPT (min)", "small vs null-km (%)", "small vs dwell-km (%)", "small MTR (%)"
    ]  # fmt: skip
    assert body[0][:2] == ["-", "dwell-km"] and [c.text for c in body[0][2:]] == [
        "0.80", "20.0", "-", "1.00"
    ]  # fmt: skip
    default = next(r for r in body if r[0] == DWELL_VARIANT)
    assert [c.text for c in default[2:5]] == ["0.60", "40.0", "25.0"]  # 1 - 0.6 / 0.8
    assert records[0]["small"]["vs_dwell_pct"] is None


@pytest.mark.slow
def test_tables__headroom_and_ablation_sweep_through_the_cli(tmp_path: Path) -> None:
    args = ["tables", "--table", "5", "6", "--out", str(tmp_path), "--workers", "2"]
    args += ["--maps", "small", "--scenarios", "1", "--loads", "moderate", "saturated"]
    args += ["--predictor", "historical-average", "--no-progress"]
    assert main(args) == 0
    for stem in ("table5", "table6"):
        assert (tmp_path / f"{stem}.md").read_text().startswith("## Table")
    assert (tmp_path / "table5_headroom.png").read_bytes()[:4] == b"\x89PNG"


def test_operating_point__plans_and_renders_a_knob_sweep_by_hand() -> None:
    from benchmarks.studies.operating_point import plan, render

    cells = plan("misguide_weight", [1.0, 6.0], ["small"], [10, 11], "moderate", "zero")
    assert len(cells) == 2 * (2 + 2)  # null-km, dwell-km and the two values per scenario
    assert {c["options"]["misguide_weight"] for c in cells if c["policy"] == "hybrid-km"} == {
        1.0,
        6.0,
    }

    def row(cell: dict, mpt: float, mtr: float = 0.0) -> dict:
        return {"config": cell, "metrics": {"mpt_min": mpt, "mtr": mtr}}

    null = {c["seed"]: c for c in cells if c["policy"] == "null-km"}
    hybrid = {(c["seed"], c["options"]["misguide_weight"]): c for c in cells if "options" in c}
    rows = [row(null[10], 1.0), row(null[11], 0.5)]
    rows += [row(hybrid[(10, 1.0)], 0.8, 0.02), row(hybrid[(11, 1.0)], 0.4, 0.04)]
    header, body, records = render(rows, "misguide_weight", [1.0, 6.0], ["small"])
    assert header == ["misguide_weight", "small MPT (min)", "small vs null-km (%)", "small MTR (%)"]
    # Paired: 20 % and 20 % below null-km -> 20 (a zero interval is not printed, as in Table
    # VI); MTR 2 and 4 % -> 3 %.
    assert [c.text for c in body[0][1:]] == ["0.60 ± 2.54", "20.0", "3.00 ± 12.71"]
    assert [c.text for c in body[1][1:]] == ["-", "-", "-"]  # not run yet
    assert records[0]["small"]["vs_null_pct"][0] == pytest.approx(20.0)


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


def test_plan_table3__train_loss_mse_enters_the_training_key_checkpoint_and_row_name() -> None:
    from benchmarks.labels import policy_label
    from benchmarks.tables.cells import checkpoint_path

    smoke = dataclasses.replace(SCALES["smoke"], maps=("small",), scenarios=1)
    assert smoke.train_loss == "mse"  # the default: pre-scheduling acts on the mean
    mae = dataclasses.replace(smoke, train_loss="mae")
    trains_mae, sims_mae = plan_table3(mae, "tdtgcn", horizons=(10,))
    assert "loss" not in trains_mae[0]  # MAE keeps the keys of earlier stores
    trains, sims = plan_table3(smoke, "tdtgcn", horizons=(10,))
    assert trains[0]["loss"] == "mse" and cell_key(trains[0]) != cell_key(trains_mae[0])
    assert checkpoint_path(Path("."), trains[0]).name.endswith("-e2-w1000-d7-mse.pt")
    hybrid = next(c for c in sims if c["policy"] == "hybrid-km")
    assert hybrid["train_loss"] == "mse" and hybrid["checkpoint"].endswith("-mse.pt")
    assert policy_label(hybrid) == "hybrid-km (tdtgcn, mse loss)"
    plain = next(c for c in sims_mae if c["policy"] == "hybrid-km")
    assert policy_label(plain) == "hybrid-km (tdtgcn)"
    null_keys = {cell_key(c) for c in sims if c["policy"] == "null-km"}
    assert null_keys == {cell_key(c) for c in sims_mae if c["policy"] == "null-km"}  # reused
    with pytest.raises(ValueError, match="train_loss must be one of mae, mse, poisson, got 'l2'"):
        dataclasses.replace(smoke, train_loss="l2")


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


def test_plan_table4__holds_out_its_scenario_with_first_seed_and_runs_dwell_km() -> None:
    from benchmarks.tables.plans import plan_table4

    default = plan_table4(SCALES["smoke"], "historical-average")[1]
    assert {c["seed"] for c in default} == {0}  # the stores made before stay valid
    held_out = dataclasses.replace(SCALES["smoke"], first_seed=10)
    trains, cells = plan_table4(held_out, "stgcn")
    assert {c["seed"] for c in cells} == {10} and trains[0]["seed"] == 10
    assert "dwell-km" in {c["policy"] for c in cells}


def test_operating_point__on_the_dwell_floor_runs_dwell_km_and_pairs_against_it() -> None:
    from benchmarks.studies.operating_point import plan, render

    cells = plan("share_margin", [0.5], ["small"], [10], "moderate", "zero", floor="dwell")
    assert [c["policy"] for c in cells] == ["null-km", "dwell-km", "hybrid-km"]
    assert cells[2]["options"] == {"share_margin": 0.5}  # no floor key: the default, dwell
    assert cells[2]["train_loss"] == "mse"  # a learned predictor fits the mean, as it ships
    assert {c["flow"] for c in cells} == {"wave"}  # the default flow, said in the key
    legacy = plan("alpha", [0.1], ["small"], [10], "moderate", "zero", flow="poisson")
    assert all("flow" not in c for c in legacy)  # the keys of the stores made before
    assert "train_loss" not in plan("alpha", [0.1], ["small"], [10], "moderate", "zero")[2]
    with pytest.raises(ValueError, match="floor must be"):
        plan("share_margin", [0.5], ["small"], [10], "moderate", "zero", floor="slots")
    rows = [
        {"config": cells[0], "metrics": {"mpt_min": 1.0, "mtr": 0.0}},
        {"config": cells[1], "metrics": {"mpt_min": 0.8, "mtr": 0.01}},
        {"config": cells[2], "metrics": {"mpt_min": 0.7, "mtr": 0.02}},
    ]
    header, body, records = render(rows, "share_margin", [0.5], ["small"])
    assert header[1:] == [
        "small MPT (min)", "small vs null-km (%)", "small vs dwell-km (%)", "small MTR (%)"
    ]  # fmt: skip
    # 1 - 0.7 / 1.0 = 30 % against null-km, 1 - 0.7 / 0.8 = 12.5 % against dwell-km.
    assert [c.text for c in body[0][1:]] == ["0.70", "30.0", "12.5", "2.00"]
    assert records[0]["small"]["vs_dwell_pct"][0] == pytest.approx(12.5)


def test_operating_point__epochs_other_than_one_are_said_in_the_hybrid_cells_only() -> None:
    from benchmarks.studies.operating_point import plan

    longer = plan("fleet_share", [0.4], ["small"], [0], "moderate", "zero", floor="dwell", epochs=8)
    assert [c.get("train_epochs") for c in longer] == [None, None, 8]
    # one epoch, the budget of every sweep stored before the option: the keys stay as they were
    default = plan("fleet_share", [0.4], ["small"], [0], "moderate", "zero", floor="dwell")
    assert all("train_epochs" not in c for c in default)
    assert longer[0] == default[0] and longer[1] == default[1]  # the controls are shared


def test_operating_point__train_loss_defaults_to_how_each_floor_ships() -> None:
    from benchmarks.studies.operating_point import plan

    slots = plan("alpha", [0.1], ["small"], [0], "moderate", "zero")
    assert "train_loss" not in slots[2]  # MAE, as stored before the option
    slots_mse = plan("alpha", [0.1], ["small"], [0], "moderate", "zero", train_loss="mse")
    assert slots_mse[2]["train_loss"] == "mse"
    floor = plan("fleet_share", [0.4], ["small"], [0], "moderate", "zero", floor="dwell")
    assert floor[2]["train_loss"] == "mse"
    with pytest.raises(ValueError, match="train_loss must be"):
        plan("alpha", [0.1], ["small"], [0], "moderate", "zero", train_loss="huber")


def test_provenance_note__warns_when_the_cells_come_from_several_commits() -> None:
    from benchmarks.tables.render import provenance_note

    one = [{"git_commit": "a" * 40, "version": "0.1.0"}] * 2
    assert provenance_note(one) == f"2 cells; version 0.1.0; commit {'a' * 40}\n"
    two = [*one, {"git_commit": "b" * 40, "version": "0.1.0"}]
    note = provenance_note(two)
    assert note.startswith(f"3 cells; version 0.1.0; commit {'a' * 40}, {'b' * 40} (")
    assert "cells from several commits" in note and "check that no change" in note
