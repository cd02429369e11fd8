"""``warehouse-bench tables`` and ``quickstart`` through the CLI: sweeps, resume after a kill,
a learned predictor trained once, failing cells, plug-ins, the Ray backend, bad overrides. The
store, the renderers, the plans and the leaderboard have their own files."""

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
from benchmarks.tables.plans import SCALES, plan_table3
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
    assert (
        "table II: 3 of 6 cells still to run; --render-only runs none (--status lists them)"
        in capsys.readouterr().err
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


@pytest.mark.slow
def test_tables__headroom_and_ablation_sweep_through_the_cli(tmp_path: Path) -> None:
    args = ["tables", "--table", "5", "6", "--out", str(tmp_path), "--workers", "2"]
    args += ["--maps", "small", "--scenarios", "1", "--loads", "moderate", "saturated"]
    args += ["--predictor", "historical-average", "--no-progress"]
    assert main(args) == 0
    for stem in ("table5", "table6"):
        assert (tmp_path / f"{stem}.md").read_text().startswith("## Table")
    assert (tmp_path / "table5_headroom.png").read_bytes()[:4] == b"\x89PNG"
