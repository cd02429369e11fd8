"""Gymnasium and PettingZoo adapters over the simulator core."""

from warehouse_env.envs.core import DecisionCore, EnvConfig
from warehouse_env.envs.preschedule import PreScheduleEnv
from warehouse_env.envs.residual import PreScheduleSectorsEnv, SectorsEnvConfig

__all__ = [
    "DecisionCore",
    "EnvConfig",
    "PreScheduleEnv",
    "PreScheduleSectorsEnv",
    "SectorsEnvConfig",
]
