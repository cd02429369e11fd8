"""The environments with ``traffic="pibt"``: same spaces, the checkers pass, plans stay legal."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import warehouse_env
from benchmarks.perf.env import valid_random_action
from warehouse_env.envs import PreScheduleEnv
from warehouse_env.envs.residual import PreScheduleSectorsEnv
from warehouse_env.sim.traffic import TrafficSimulator
from warehouse_env.traffic import check_plan

SMALL = {"tasks": 300, "arrival_window_s": 900.0}


def test_envs_traffic__gymnasium_check_env_passes_with_the_same_spaces() -> None:
    from gymnasium.utils.env_checker import check_env

    free = PreScheduleEnv(**SMALL)
    env = gym.make("warehouse_env/PreSchedule-v0", **SMALL, traffic="pibt", render_mode="rgb_array")
    assert env.observation_space == free.observation_space
    assert env.action_space == free.action_space
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_envs_traffic__random_valid_actions_keep_the_plan_legal() -> None:
    env = PreScheduleEnv(**SMALL, traffic="pibt")
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(60):
        obs, _, term, trunc, _ = env.step(valid_random_action(obs["action_mask"], rng))
        if term or trunc:
            break
    sim = env.core.sim
    assert isinstance(sim, TrafficSimulator)
    check_plan(sim.warehouse.roadmap, sim.tick_nodes())


def test_envs_traffic__pettingzoo_api_test_passes() -> None:
    from pettingzoo.test import parallel_api_test

    env = warehouse_env.parallel_env(**SMALL, max_episode_steps=20, traffic="pibt")
    parallel_api_test(env, num_cycles=20)


def test_envs_traffic__the_residual_env_takes_traffic_and_its_spaces_are_unchanged() -> None:
    free = PreScheduleSectorsEnv(**SMALL)
    env = PreScheduleSectorsEnv(**SMALL, traffic="pibt")
    assert env.observation_space == free.observation_space
    assert env.action_space == free.action_space
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.action_space.sample())
    sim = env.core.sim
    assert isinstance(sim, TrafficSimulator)  # the traffic setting reached the simulator
    assert sim.tick_nodes().shape[0] == 1 + 3 * env.config.decision_steps * sim.ticks_per_step
    check_plan(sim.warehouse.roadmap, sim.tick_nodes())


def test_envs_traffic__an_unknown_traffic_model_is_refused() -> None:
    with pytest.raises(ValueError, match="traffic must be one of none, pibt"):
        gym.make("warehouse_env/PreSchedule-v0", traffic="gridlock")
