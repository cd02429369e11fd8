"""The public API that the README and docs promise: every name imports, every id and command exists.

The lists are written out here, not read from ``__all__``, so that moving or renaming a public
name fails this test instead of silently changing what users can import.
"""

from __future__ import annotations

import importlib

import gymnasium as gym
import pytest

WAREHOUSE_ENV = (
    "PRESETS",
    "AllocationView",
    "Allocator",
    "AssignKind",
    "Assignment",
    "AssignmentError",
    "EpisodeMetrics",
    "EpisodeResult",
    "Forecast",
    "FutureTasks",
    "LayoutConfig",
    "MapFormatError",
    "NodeRole",
    "Preset",
    "Roadmap",
    "RoadmapError",
    "RobotState",
    "Scenario",
    "ScenarioConfig",
    "SectorGraph",
    "SimConfig",
    "Simulator",
    "TaskFlowDataset",
    "TaskSet",
    "Trace",
    "Warehouse",
    "build_scenario",
    "compute_metrics",
    "gaussian_adjacency",
    "generate_layout",
    "load_octile_map",
    "parallel_env",
    "partition_storage",
    "preset_scenario",
)
# module -> names the docs import from it
DOCUMENTED_MODULES = {
    "warehouse_env.envs": ("PreScheduleEnv", "PreScheduleSectorsEnv", "EnvConfig"),
    "warehouse_env.envs.wrappers": ("ForecastObservation",),
    "warehouse_env.envs.record": ("RecordEpisode",),
    "warehouse_env.recording": ("Recording", "load_recording", "save_recording", "run_recorded"),
    "warehouse_env.sim.matching": ("RealTaskMatcher",),
    "warehouse_env.flow.profiles": ("PROFILES", "generate_dataset"),
    "allocators": ("available", "make", "register"),
    "predictors": (
        "HORIZONS",
        "DatasetSignature",
        "FitReport",
        "Predictor",
        "TrainConfig",
        "available",
        "evaluate",
        "forecast_split",
        "horizon_metrics",
        "load",
        "make",
        "register",
    ),
}
ENV_IDS = tuple(
    f"warehouse_env/{family}{preset}-v0"
    for family in ("PreSchedule", "PreScheduleSectors")
    for preset in ("", "-small", "-middle", "-large")
)
COMMANDS = (
    "quickstart",
    "map-info",
    "simulate",
    "taskflow",
    "predict",
    "render",
    "replay",
    "tables",
    "leaderboard",
    "report",
    "cache",
)
POLICIES = ("greedy", "classic-km", "null-km", "hybrid-km", "oracle-km", "clairvoyant-km")
PREDICTORS = ("zero", "last-value", "historical-average", "stgcn", "graph-wavenet", "tdtgcn")


@pytest.mark.parametrize("name", WAREHOUSE_ENV)
def test_public_api__warehouse_env_exports(name: str) -> None:
    import warehouse_env

    assert getattr(warehouse_env, name) is not None
    assert name in warehouse_env.__all__


@pytest.mark.parametrize("module", sorted(DOCUMENTED_MODULES))
def test_public_api__documented_module_names_import(module: str) -> None:
    imported = importlib.import_module(module)
    missing = [n for n in DOCUMENTED_MODULES[module] if not hasattr(imported, n)]
    assert missing == []


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_public_api__env_ids_are_registered(env_id: str) -> None:
    import warehouse_env  # noqa: F401  (registers the ids)

    assert env_id in gym.registry


def test_public_api__registries_hold_the_documented_names() -> None:
    import allocators
    import predictors

    assert set(POLICIES) <= set(allocators.available())
    assert set(PREDICTORS) <= set(predictors.available())


def test_public_api__every_command_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    from benchmarks.cli import build_parser

    parser = build_parser(with_predict=True)
    for command in COMMANDS:
        with pytest.raises(SystemExit) as done:
            parser.parse_args([command, "--help"])
        assert done.value.code == 0, command
        assert f"warehouse-bench {command}" in capsys.readouterr().out
