"""The warehouse world: roadmaps, sectors, task flow, simulator and metrics.

This package imports neither ``predictors`` nor ``allocators`` and works without torch.
"""

from typing import Any

from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.sim.allocation import (
    AllocationView,
    Allocator,
    AssignKind,
    Assignment,
    AssignmentError,
    FutureTasks,
)
from warehouse_env.sim.metrics import EpisodeMetrics, Trace, compute_metrics
from warehouse_env.sim.scenario import Scenario, ScenarioConfig, build_scenario, preset_scenario
from warehouse_env.sim.simulator import EpisodeResult, SimConfig, Simulator
from warehouse_env.types import Forecast, NodeRole, RobotState, TaskSet
from warehouse_env.world.layouts import PRESETS, LayoutConfig, Preset, generate_layout
from warehouse_env.world.mapfile import MapFormatError, load_octile_map
from warehouse_env.world.roadmap import Roadmap, RoadmapError
from warehouse_env.world.sectors import SectorGraph, gaussian_adjacency, partition_storage
from warehouse_env.world.warehouse import Warehouse

__version__ = "0.1.0"


def parallel_env(**kwargs: Any) -> Any:
    """The PettingZoo ``ParallelEnv`` (one agent per robot); same keywords as the Gymnasium env."""
    from warehouse_env.envs.parallel import PreScheduleParallelEnv

    return PreScheduleParallelEnv(**kwargs)


def _register_envs() -> None:
    from gymnasium.envs.registration import register, registry

    entries = {
        "PreSchedule": "warehouse_env.envs.preschedule:PreScheduleEnv",
        "PreScheduleSectors": "warehouse_env.envs.residual:PreScheduleSectorsEnv",
    }
    for family, entry in entries.items():
        _register_family(register, registry, family, entry)


def _register_family(register: Any, registry: Any, family: str, entry: str) -> None:
    """``warehouse_env/{family}-v0`` (the small preset) and one id per preset."""
    from warehouse_env.envs.limits import WRAPPER_SPEC

    ids: dict[str, str | None] = {f"warehouse_env/{family}-v0": None}
    ids.update({f"warehouse_env/{family}-{name}-v0": name for name in PRESETS})
    for env_id, name in ids.items():
        if env_id in registry:
            continue
        register(
            id=env_id,
            entry_point=entry,
            kwargs={} if name is None else {"preset": name},
            # The limit follows each make's own keywords: ScenarioTimeLimit (envs/limits.py).
            max_episode_steps=None,
            additional_wrappers=(WRAPPER_SPEC,),
        )


_register_envs()

__all__ = [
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
]
