"""The warehouse-bench command line, end to end (in process)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.cli import main
from tests.conftest import MAPS_DIR
from warehouse_env.flow.formats import load_npz

MAPS = MAPS_DIR


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_cli__map_info_preset_prints_the_counts(capsys: pytest.CaptureFixture[str]) -> None:
    info = run_json(capsys, "map-info", "--preset", "small", "--json")
    assert info["sectors"] == 6
    assert abs(info["nodes"] / 2745 - 1) < 0.05
    assert abs(info["edges"] / 9129 - 1) < 0.05
    assert info["stations"] > 0 and info["storage"] > 0
    assert info["paper_table_1"] == {"nodes": 2745, "edges": 9129, "sectors": 6}


def test_cli__map_info_map_file_with_sectors(capsys: pytest.CaptureFixture[str]) -> None:
    info = run_json(
        capsys, "map-info", "--map", str(MAPS / "warehouse_small.map"), "--sectors", "4", "--json"
    )
    assert info == {**info, "nodes": 1277, "stations": 40, "storage": 342, "sectors": 4}


def test_cli__simulate_prints_the_metrics(capsys: pytest.CaptureFixture[str]) -> None:
    out = run_json(
        capsys,
        "simulate",
        "--preset",
        "small",
        "--policy",
        "classic-km",
        "--seed",
        "1",
        "--tasks",
        "300",
        "--window-h",
        "0.5",
        "--json",
    )
    for key in ("err", "mpt_min", "mtr", "throughput_per_h", "makespan_s", "wall_s"):
        assert isinstance(out[key], float)
    assert out["tasks_delivered"] == out["tasks_total"] == 300
    assert out["mtr"] == 0.0
    assert 0 < out["err"] < 1


def test_cli__simulate_same_seed_same_metrics(capsys: pytest.CaptureFixture[str]) -> None:
    args = (
        "simulate",
        "--preset",
        "small",
        "--policy",
        "greedy",
        "--seed",
        "2",
        "--tasks",
        "200",
        "--window-h",
        "0.4",
        "--json",
    )
    first, second = run_json(capsys, *args), run_json(capsys, *args)
    for key in ("err", "mpt_min", "makespan_s", "tasks_delivered"):
        assert first[key] == second[key]


def test_cli__simulate_on_a_map_file(capsys: pytest.CaptureFixture[str]) -> None:
    out = run_json(
        capsys,
        "simulate",
        "--map",
        str(MAPS / "warehouse_small.map"),
        "--policy",
        "greedy",
        "--robots",
        "5",
        "--tasks",
        "60",
        "--window-h",
        "0.25",
        "--json",
    )
    assert out["map"] == "warehouse_small" and out["tasks_delivered"] == 60


def test_cli__taskflow_writes_a_loadable_npz(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    target = tmp_path / "bb.npz"
    out = run_json(
        capsys,
        "taskflow",
        "--profile",
        "synthetic-bb",
        "--days",
        "1",
        "--seed",
        "0",
        "--out",
        str(target),
        "--json",
    )
    data = load_npz(target)
    assert data.num_sectors == 6 and data.num_frames == 2880 == out["frames"]
    assert out["zero_share"] == pytest.approx(float(np.mean(data.counts == 0)))
    assert out["adjacency_links"] is None  # the synthetic profiles carry no sector graph


def test_cli__taskflow_preset_carries_the_layouts_sector_adjacency(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from warehouse_env.sim.scenario import lifelong_scenario
    from warehouse_env.world.warehouse import Warehouse

    target = tmp_path / "small.npz"
    out = run_json(
        capsys, "taskflow", "--preset", "small", "--days", "1", "--out", str(target), "--json"
    )
    data = load_npz(target)
    adjacency = Warehouse.from_preset("small").sectors.adjacency
    assert data.adjacency is not None
    np.testing.assert_array_equal(data.adjacency, adjacency.astype(np.float32))
    assert out["adjacency_links"] == int((adjacency > 0).sum()) > 0
    assert (out["preset"], out["profile"]) == ("small", None)
    assert data.num_frames == 2880 == out["frames"]
    # The day before a lifelong episode starting on day 1, at the default (moderate) load.
    scenario = lifelong_scenario("small", days=1.0, seed=0, start_day=1, load="moderate")
    past = scenario.history(1.0)
    np.testing.assert_array_equal(data.counts, past.counts)
    control = tmp_path / "small-no-graph.npz"
    out = run_json(capsys, "taskflow", "--preset", "small", "--days", "1", "--no-adjacency",
                   "--out", str(control), "--json")  # fmt: skip
    assert out["adjacency_links"] is None and load_npz(control).adjacency is None
    np.testing.assert_array_equal(load_npz(control).counts, past.counts)


def test_cli__taskflow_preset_refuses_a_history_of_no_days(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    with pytest.raises(SystemExit, match="days > 0"):
        main(["taskflow", "--preset", "small", "--days", "0", "--out", str(tmp_path / "x.npz")])


def test_cli__bad_map_file_is_a_clear_error(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 2\nwidth 3\nmap\n.S.\n.x.\n")
    assert main(["map-info", "--map", str(bad), "--json"]) == 2
    err = capsys.readouterr().err
    assert "bad.map line 6, column 2" in err and "unknown cell character 'x'" in err


def test_cli__simulate_hybrid_km_without_a_predictor_uses_and_names_the_default(
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = run_json(capsys, "simulate", "--preset", "small", "--policy", "hybrid-km",
                   "--tasks", "120", "--window-h", "0.2", "--history-days", "1",
                   "--train-epochs", "1", "--json")  # fmt: skip
    assert out["predictor"] == "graph-wavenet" and out["tasks_delivered"] == 120
    assert out["predictor_source"] == "fitted on 1 days of the scenario's past (mse loss)"


@pytest.mark.parametrize(("flag", "value", "message"), [
    ("--robots", "0", "at least 1 robot; got robots=0"),
    ("--tasks", "0", "at least 1 task; got tasks=0"),
])  # fmt: skip
def test_cli__simulate_without_robots_or_tasks_is_a_clear_error(
    capsys: pytest.CaptureFixture[str], flag: str, value: str, message: str
) -> None:
    assert main(["simulate", "--preset", "small", flag, value]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize(("argv", "message"), [
    (["simulate", "--max-steps", "0"], "argument --max-steps: expected a whole number >= 1"),
    (["predict", "--threads", "0"], "argument --threads: expected a whole number >= 1"),
    (["predict", "--max-eval-windows", "-3"], "argument --max-eval-windows: expected a whole"),
    (["tables", "--workers", "0"], "argument --workers: expected a whole number >= 1"),
    (["taskflow", "--seed", "-1", "--out", "x.npz"], "argument --seed: expected a whole number"),
])  # fmt: skip
def test_cli__counts_out_of_range_are_refused_with_the_flag_named(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    """Some reached a library error or traceback (torch's set_num_threads, numpy's seed, the
    window subsampling's); tables --workers 0 ran the sweep serially, as 1 does."""
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2 and message in capsys.readouterr().err


def test_cli__simulate_max_steps_for_a_policy_that_is_not_an_agent_is_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["simulate", "--preset", "small", "--policy", "greedy", "--max-steps", "5"]) == 2
    assert "greedy always plays the whole episode" in capsys.readouterr().err


def test_cli__every_command_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    commands = ("quickstart", "map-info", "simulate", "taskflow", "render", "replay", "tables",
                "leaderboard", "report", "cache")  # fmt: skip
    for command in commands:
        with pytest.raises(SystemExit) as stop:
            main([command, "--help"])
        assert stop.value.code == 0
        assert "usage: warehouse-bench " + command in capsys.readouterr().out


def test_cli__quickstart_compares_foresight_with_its_control_and_bounds(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # The main job as the README runs it, with one training epoch to keep the test short.
    out = run_json(capsys, "quickstart", "--out", str(tmp_path), "--train-epochs", "1", "--json")
    assert out["load"] == "moderate"
    rows = {row["policy"]: row for row in out["results"]}
    assert list(rows) == [
        "greedy",
        "classic-km",
        "null-km",
        "dwell-km",
        "hybrid-km",
        "oracle-km",
        "clairvoyant-km",
    ]
    hybrid = rows["hybrid-km"]
    assert hybrid["policy_label"] == "hybrid-km (graph-wavenet)"
    assert hybrid["predictor_parameters"] > 0 and hybrid["predictor_test"]["wmape"] > 0
    for png in ("metrics.png", "map.png", "forecast.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "predictor.pt").exists()
    assert all(row["tasks_delivered"] == 6398 for row in rows.values())
    # Foresight against its control (the same matcher, no forecast), under its bounds.
    assert hybrid["mpt_min"] < rows["null-km"]["mpt_min"]
    assert rows["oracle-km"]["mpt_min"] < rows["null-km"]["mpt_min"]
    assert rows["clairvoyant-km"]["mpt_min"] < rows["oracle-km"]["mpt_min"]
    assert rows["null-km"]["prepositioning_share"] == 0.0
    assert rows["dwell-km"]["mpt_min"] < rows["null-km"]["mpt_min"]  # dwelling, no forecast
    # The moderate load keeps classic-km about 75 % busy.
    assert abs(rows["classic-km"]["utilisation"] - 0.75) < 0.04
    assert rows["classic-km"]["mpt_min"] < rows["greedy"]["mpt_min"]
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert [row["policy"] for row in saved][:2] == ["greedy", "classic-km"]


def test_cli__simulate_with_traffic_names_it_and_reports_blocked_time(
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = ("simulate", "--policy", "classic-km", "--tasks", "200", "--window-h", "0.3", "--json")
    free = run_json(capsys, *args)
    traffic = run_json(capsys, *args, "--traffic", "pibt")
    assert "traffic" not in free and free["blocked_share"] == 0.0
    assert traffic["traffic"] == "pibt"
    assert traffic["tasks_delivered"] == traffic["tasks_total"] == 200
    assert traffic["blocked_share"] > 0.0


def test_cli__simulate_table_shows_blocked_time_only_under_traffic(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from benchmarks.cli import main

    args = ["simulate", "--policy", "greedy", "--tasks", "100", "--window-h", "0.2"]
    assert main(args) == 0
    assert "blocked %" not in capsys.readouterr().out
    assert main([*args, "--traffic", "pibt"]) == 0
    assert "blocked %" in capsys.readouterr().out
