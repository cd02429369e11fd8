"""Episode limits of the registered envs: the scenario's own, and ``make``'s reaching the config."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import warehouse_env  # noqa: F401  (registers the ids)
from benchmarks.rl.ppo import run_env_episode

SCENARIO = {"tasks": 150, "arrival_window_s": 1080.0, "robots": 10}


def test_preschedule__time_limit_follows_scenario() -> None:
    env = gym.make("warehouse_env/PreSchedule-v0", **SCENARIO)
    # ceil((1080 + 4 h) / 5 s): the scenario's own window, not the preset's.
    assert env.spec is not None and env.spec.max_episode_steps == 3096
    assert env.unwrapped.config.max_steps() == 3096  # type: ignore[attr-defined]
    slower = gym.make("warehouse_env/PreSchedule-small-v0", **SCENARIO, decision_interval_s=10.0)
    assert slower.spec is not None and slower.spec.max_episode_steps == 1548
    rebuilt = gym.make(env.spec)  # the spec rebuilds the same limit
    assert rebuilt.spec is not None and rebuilt.spec.max_episode_steps == 3096


def test_preschedule__make_max_episode_steps_reaches_config_and_evaluation() -> None:
    env = gym.make("warehouse_env/PreSchedule-v0", **SCENARIO, max_episode_steps=600)
    base = env.unwrapped
    assert env.spec is not None and env.spec.max_episode_steps == 600
    assert base.config.max_episode_steps == 600  # type: ignore[attr-defined]
    # task_wait_s is bounded by the limit's time plus a day: 600 * 5 s + 86400 s.
    assert env.observation_space["task_wait_s"].high.max() == 89400.0  # type: ignore[index]
    assert base.observation_space is env.observation_space
    rebuilt = gym.make(env.spec)
    assert rebuilt.unwrapped.config.max_episode_steps == 600  # type: ignore[attr-defined]
    out = run_env_episode(env, lambda obs: np.zeros(10, dtype=np.int64), scenario_seed=3)
    assert out["steps"] == 600 and out["truncated"]
