"""Reinforcement-learning policies on the environment: loading and evaluating them.

A PPO model trained by ``benchmarks/rl/train_ppo.py`` is saved as ``NAME.zip`` (stable-baselines3)
with ``NAME.json`` beside it holding the environment settings it was trained with.
``warehouse-bench simulate --policy ppo:NAME.zip`` plays it on the same scenario that the
heuristics are simulated on (``reset(options={"scenario_seed": ..., "run": ...})``) and reports
the same metrics.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from warehouse_env.envs import PreScheduleEnv, PreScheduleSectorsEnv

SHIPPED_DIR = Path(__file__).parent / "shipped"
"""Agents shipped with the package, played by name (``residual-ppo:NAME``)."""


def shipped_agents() -> list[str]:
    """The names of the agents shipped with the package (``benchmarks/rl/shipped/NAME.zip``)."""
    return sorted(p.stem for p in SHIPPED_DIR.glob("*.zip"))


def resolve_model(model: str | Path) -> Path:
    """The archive ``model`` names: a file (``.zip`` optional), else the shipped agent of that
    bare name, else ``model`` itself (which does not exist)."""
    path = Path(model)
    for candidate in (path, Path(f"{path}.zip")):
        if candidate.is_file():
            return candidate
    if path.parent == Path(".") and (SHIPPED_DIR / f"{path.name}.zip").is_file():
        return SHIPPED_DIR / f"{path.name}.zip"
    return path


def env_settings_path(model_path: str | Path) -> Path:
    """The settings JSON saved beside a model archive (``NAME.zip`` -> ``NAME.json``)."""
    path = Path(model_path)
    return path.with_suffix(".json") if path.suffix == ".zip" else Path(f"{path}.json")


def load_ppo(model_path: str | Path) -> tuple[Any, dict[str, Any]]:
    """Loads a saved PPO model and the env settings it was trained with.

    Raises:
        ValueError: When the file is missing or is not a stable-baselines3 PPO archive.
    """
    from stable_baselines3 import PPO

    path = Path(model_path)
    if not path.exists() and not Path(f"{path}.zip").exists():
        raise ValueError(f"no PPO model at {path}")
    try:
        model = PPO.load(str(path), device="cpu")
    except Exception as exc:  # sb3 raises zipfile/pickle/key errors for bad archives
        raise ValueError(f"{path} is not a loadable stable-baselines3 PPO model: {exc}") from exc
    settings: dict[str, Any] = {}
    json_path = env_settings_path(path)
    if json_path.exists():
        settings = json.loads(json_path.read_text())
    else:  # infer the two sizes that fix the spaces
        space = model.observation_space
        settings = {"max_open_tasks": int(space["task_valid"].n)}  # type: ignore[index]
    return model, settings


def run_env_episode(
    env: PreScheduleEnv | PreScheduleSectorsEnv | gym.Env[Any, Any],
    act: Callable[[dict[str, np.ndarray]], np.ndarray],
    scenario_seed: int,
    run: int = 0,
    max_steps: int | None = None,
) -> dict[str, Any]:
    """Plays one scenario with ``action = act(obs)`` until it ends; returns the metrics.

    ``env`` is a PreSchedule or PreScheduleSectors env or any wrapper chain over one
    (``gymnasium.make``). The episode
    stops at ``max_steps``, else at the limit in the env's config (which
    ``gymnasium.make(..., max_episode_steps=N)`` sets), or when the env truncates.
    """
    obs, _ = env.reset(options={"scenario_seed": scenario_seed, "run": run})
    base = env.unwrapped
    if not isinstance(base, PreScheduleEnv | PreScheduleSectorsEnv):
        raise TypeError(f"{type(base).__name__} is not a warehouse_env PreSchedule environment")
    limit = max_steps or base.max_episode_steps()
    steps = 0
    terminated = truncated = False
    while not (terminated or truncated) and steps < limit:
        obs, _, terminated, truncated, _ = env.step(act(obs))
        steps += 1
    metrics = base.core.metrics().to_dict()
    return {**metrics, "steps": steps, "truncated": not terminated}
