"""Map-file scenarios at a named load, measured with classic-km
(benchmarks.studies.load_calibration), in ``simulate`` and in the tables' map list."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from benchmarks.cli import build_parser, main
from benchmarks.studies.load_calibration import (
    MAP_FLEET_ROBOTS,
    MAP_FLEETS,
    classic_km_utilisation,
    map_calibration,
    map_fleet,
    map_load_scenario,
)
from benchmarks.tables.cells import _scenario, map_fields
from benchmarks.tables.command import _scale_of
from benchmarks.tables.plans import plan_table3
from benchmarks.tables.store import cell_key
from warehouse_env.world.mapfile import BUNDLED_MAPS_DIR
from warehouse_env.world.warehouse import Warehouse

MODERATE_TOLERANCE = 0.03  # about the presets' spread over scenario seeds at moderate (1.8-2.7)


@pytest.fixture(scope="module")
def small_map() -> Warehouse:
    return Warehouse.from_file("warehouse_small")


def test_map_scenario__moderate_load_keeps_classic_km_75_percent_busy(
    small_map: Warehouse,
) -> None:
    # Calibrated once (seed 0), the window holds on other scenario seeds too.
    busy = [
        classic_km_utilisation(map_load_scenario(small_map, 10, 300, "moderate", seed=seed))
        for seed in range(3)
    ]
    assert all(abs(u - 0.75) <= MODERATE_TOLERANCE for u in busy), busy
    assert abs(sum(busy) / len(busy) - 0.75) <= 0.02, busy


def test_map_scenario__heavier_loads_keep_the_fleet_busier(small_map: Warehouse) -> None:
    cal = map_calibration(small_map, 10, 300)
    windows = [cal.window_s(load) for load in ("light", "moderate", "heavy", "saturated")]
    assert windows[0] / windows[1] == pytest.approx(0.75 / 0.60)  # the rule, exactly
    assert windows[2] / windows[3] == pytest.approx(1.024 / 0.90)
    busy = [
        classic_km_utilisation(map_load_scenario(small_map, 10, 300, load))
        for load in ("light", "moderate", "heavy", "saturated")
    ]
    assert busy == sorted(busy) and abs(busy[0] - 0.60) <= MODERATE_TOLERANCE, busy


def test_simulate__map_file_at_moderate_uses_the_calibrated_window(
    small_map: Warehouse, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["simulate", "--map", "warehouse_small", "--robots", "10", "--tasks", "300"]
    assert main([*args, "--load", "moderate", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    expected = map_calibration(small_map, 10, 300).window_s("moderate")
    assert out["arrival_window_s"] == pytest.approx(expected)
    assert out["load"] == "moderate" and out["tasks_delivered"] == 300
    assert main([*args, "--window-h", "0.5", "--json"]) == 0  # an explicit window still wins
    out = json.loads(capsys.readouterr().out)
    assert out["arrival_window_s"] == 1800.0 and out["load"] is None


def test_tables__maps_option_adds_a_competition_map_and_keeps_the_presets_cells() -> None:
    args = build_parser(with_predict=False).parse_args(
        ["tables", "--table", "3", "--maps", "small", "warehouse_small"]
    )
    scale = dataclasses.replace(_scale_of(args), scenarios=1, runs=1)
    assert scale.maps == ("small", "warehouse_small")
    _, cells = plan_table3(scale, "historical-average", horizons=(5,))
    _, presets_only = plan_table3(
        dataclasses.replace(scale, maps=("small",)), "historical-average", horizons=(5,)
    )
    for cell in cells:
        cell.update(map_fields(cell["map"]))
    small = [cell_key(c) for c in cells if c["map"] == "small"]
    assert small == [cell_key(c) for c in presets_only]  # the presets' keys, untouched
    mapped = [c for c in cells if c["map"] == "warehouse_small"]
    assert len(mapped) == len(presets_only)
    assert all((c["robots"], c["tasks"]) == MAP_FLEETS["warehouse_small"] for c in mapped)
    assert map_fleet("warehouse_large") == MAP_FLEETS["warehouse_large"] == (100, 2_400)


def test_tables__map_file_cell_builds_its_calibrated_scenario(small_map: Warehouse) -> None:
    cell = {"kind": "simulate", "map": "warehouse_small", "seed": 1, "run": 0}
    cell |= {"load": "moderate", "flow": "wave", "robots": 10, "tasks": 300}
    scenario = _scenario(cell)
    expected = map_calibration(small_map, 10, 300).window_s("moderate")
    assert scenario.config.arrival_window_s == pytest.approx(expected)
    assert scenario.warehouse.name == "warehouse_small" and scenario.seed == 1
    with pytest.raises(ValueError, match="lifelong-2d scenarios need a preset map"):
        _scenario({**cell, "scenario": "lifelong-2d"})


def test_tables__unknown_map_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["tables", "--maps", "warehouse_huge"])
    err = capsys.readouterr().err
    assert "'warehouse_huge' is neither a preset (small, middle, large)" in err
    assert "warehouse_large, warehouse_small" in err


def test_tables__map_robots_sets_a_map_files_fleet_with_its_tasks_in_proportion(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import benchmarks.tables.cells

    def no_load(name: str) -> None:
        raise AssertionError(f"{name}: a bundled map's fleet is a constant; its map is not loaded")

    monkeypatch.setattr(benchmarks.tables.cells, "_warehouse", no_load)
    assert map_fields("warehouse_large", 300) == {"robots": 300, "tasks": 7_200}
    assert map_fields("warehouse_large") == {"robots": 100, "tasks": 2_400}
    assert map_fields("small", 300) == {}  # presets keep their fleet
    with pytest.raises(ValueError, match="--map-robots must be >= 1"):
        map_fields("warehouse_large", 0)


def test_map_fields__a_map_file_not_bundled_gets_the_first_estimates_fleet(
    tmp_path: Path,
) -> None:
    # The bundled small map under another path: not bundled, so its tasks are estimated
    # (no simulation), near the constant the bundled copy was calibrated to.
    copy = tmp_path / "my_small.map"
    shutil.copy(BUNDLED_MAPS_DIR / "warehouse_small.map", copy)
    fields = map_fields(str(copy))
    assert fields["robots"] == MAP_FLEET_ROBOTS == 100
    assert fields["tasks"] % 100 == 0
    assert abs(fields["tasks"] / MAP_FLEETS["warehouse_small"][1] - 1.0) < 0.05
    assert (fields["robots"], fields["tasks"]) == map_fleet(str(copy))


def test_tables__traffic_enters_only_the_simulated_cells_keys_and_only_when_on() -> None:
    from benchmarks.tables.cells import traffic_fields

    assert traffic_fields("none") == {}
    assert traffic_fields("pibt") == {"traffic": "pibt"}


def test_tables__a_traffic_cell_runs_its_episode_with_that_traffic(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Any
) -> None:
    import benchmarks.runs
    from benchmarks.tables.cells import execute

    seen: list[Any] = []

    def fake(scenario: Any, policy: str, **kwargs: Any) -> dict[str, Any]:
        seen.append(kwargs["sim_config"])
        return {"policy": policy, "mpt_min": 1.0}

    monkeypatch.setattr(benchmarks.runs, "run_on_scenario", fake)
    cell = {"kind": "simulate", "map": "small", "seed": 0, "run": 0, "policy": "classic-km"}
    execute({**cell, "traffic": "pibt"}, tmp_path)
    execute(cell, tmp_path)
    assert [c.traffic for c in seen] == ["pibt", "none"]


def test_leaderboard__traffic_runs_form_their_own_group_beside_the_free_flow_ones() -> None:
    from benchmarks.tables.leaderboard import policy_groups

    def row(traffic: str | None, mpt: float) -> dict[str, Any]:
        config = {"kind": "simulate", "map": "small", "seed": 10, "run": 0, "load": "moderate"}
        config |= {"flow": "wave", "policy": "null-km"}
        if traffic:
            config["traffic"] = traffic
        return {"config": config, "metrics": {"err": 0.4, "mpt_min": mpt}}

    groups = policy_groups([row(None, 1.0), row("pibt", 2.0)])
    assert len(groups) == 2
    free, traffic = sorted(groups, key=lambda g: g.traffic)
    assert free.traffic == "none" and free.is_default_setting
    assert traffic.traffic == "pibt" and not traffic.is_default_setting
    assert "traffic pibt" in traffic.title
    assert traffic.runs["null-km"][(10, 0)]["metrics"]["mpt_min"] == 2.0


def test_leaderboard__a_map_files_fleets_form_their_own_groups() -> None:
    from benchmarks.tables.leaderboard import policy_groups

    def row(robots: int, mpt: float) -> dict[str, Any]:
        config = {"kind": "simulate", "map": "warehouse_large", "seed": 10, "run": 0}
        config |= {"load": "moderate", "flow": "wave", "policy": "null-km", "robots": robots}
        return {"config": config, "metrics": {"err": 0.5, "mpt_min": mpt}}

    groups = sorted(policy_groups([row(100, 2.4), row(300, 2.3)]), key=lambda g: g.title)
    assert [g.title.split(",")[0] for g in groups] == [
        "warehouse_large (100 robots)",
        "warehouse_large (300 robots)",
    ]
    assert [g.runs["null-km"][(10, 0)]["metrics"]["mpt_min"] for g in groups] == [2.4, 2.3]
