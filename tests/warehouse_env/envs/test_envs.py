"""The Gymnasium and PettingZoo environments: API checks, determinism, actions, policies."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import allocators
import warehouse_env
from warehouse_env.envs import PreScheduleEnv
from warehouse_env.envs.wrappers import ForecastObservation, OracleForecaster
from warehouse_env.types import Forecast, RobotState

SMALL = {"tasks": 300, "arrival_window_s": 900.0}
IDS = [
    "warehouse_env/PreSchedule-v0",
    "warehouse_env/PreSchedule-small-v0",
    "warehouse_env/PreSchedule-middle-v0",
    "warehouse_env/PreSchedule-large-v0",
]


@pytest.mark.parametrize("env_id", IDS)
def test_envs__every_registered_id_passes_gymnasium_check_env(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, render_mode="rgb_array")
    assert env.spec is not None and env.spec.max_episode_steps is not None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_envs__stable_baselines3_check_env_passes() -> None:
    from stable_baselines3.common.env_checker import check_env

    check_env(PreScheduleEnv(**SMALL), warn=False)


def test_envs__pettingzoo_api_and_seed_tests_pass() -> None:
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    parallel_api_test(warehouse_env.parallel_env(**SMALL, max_episode_steps=40), num_cycles=50)
    parallel_seed_test(lambda: warehouse_env.parallel_env(**SMALL, max_episode_steps=40))


def test_envs__parallel_spaces_are_the_same_object_per_agent() -> None:
    env = warehouse_env.parallel_env(**SMALL)
    agent = env.possible_agents[0]
    assert env.observation_space(agent) is env.observation_space(agent)
    assert env.action_space(agent) is env.action_space(agent)
    assert env.possible_agents == [f"robot_{i}" for i in range(30)]
    with pytest.raises(KeyError, match="unknown agent"):
        env.action_space("robot_99")


def rollout(env: gym.Env, seed: int, steps: int) -> list[tuple]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = []
    for _ in range(steps):
        obs, reward, term, trunc, _info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        out.append((reward, term, {k: v.copy() for k, v in obs.items()}))
        if term or trunc:
            break
    return out


def test_envs__same_seed_same_rollout_bit_for_bit() -> None:
    env = gym.make("warehouse_env/PreSchedule-small-v0", **SMALL)
    first, second = rollout(env, 7, 60), rollout(env, 7, 60)
    assert len(first) == len(second) == 60
    for (r1, t1, o1), (r2, t2, o2) in zip(first, second, strict=True):
        assert r1 == r2 and t1 == t2
        for key in o1:
            np.testing.assert_array_equal(o1[key], o2[key])
    other = rollout(env, 8, 60)
    assert any(
        not np.array_equal(a[2]["task_xy"], b[2]["task_xy"])
        for a, b in zip(first, other, strict=True)
    )


def test_envs__wrong_action_shape_or_dtype_is_a_value_error() -> None:
    env = PreScheduleEnv(**SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(30,\)"):
        env.step(np.zeros(29, dtype=np.int64))
    with pytest.raises(ValueError, match="integer"):
        env.step(np.full(30, 0.5))
    with pytest.raises(ValueError, match="integer"):
        env.step(np.array(["a"] * 30))


def test_envs__invalid_choices_and_conflicts_are_resolved_and_counted() -> None:
    env = PreScheduleEnv(**SMALL)
    obs, _ = env.reset(seed=1)
    k = env.core.num_slots
    while obs["task_valid"].sum() == 0:
        obs, *_ = env.step(np.zeros(30, dtype=np.int64))
    open_slots = int(obs["task_valid"].sum())
    action = np.zeros(30, dtype=np.int64)
    action[0] = action[1] = 1  # both want slot 0: robot 0 wins
    action[2] = 1 + k + 99  # out of range
    action[3] = 1 + open_slots  # an empty slot (padding)
    obs, _, _, _, info = env.step(action)
    assert info["conflicts"] == 1
    assert info["invalid_actions"] == 2
    sim = env.core.sim
    assert sim.robot_task[0] >= 0 and sim.robot_task[1] == -1
    assert sim.robot_state[2] == RobotState.IDLE and sim.robot_state[3] == RobotState.IDLE


def test_envs__node_candidate_sends_the_robot_to_an_anchor_serving_its_sector() -> None:
    env = PreScheduleEnv(**SMALL, node_candidates=3)
    obs, _ = env.reset(seed=1)
    core = env.core
    k, lam = core.num_slots, core.num_sectors
    assert core.num_candidates == 1 + k + lam + 3 * lam
    assert obs["candidate_xy"].shape == (3 * lam, 2)
    assert obs["cost"].shape == (30, k + lam + 3 * lam)
    action = np.zeros(30, dtype=np.int64)
    action[4] = 1 + k + lam + 2 * 3 + 1  # sector 2, its second candidate
    obs, _, _, _, info = env.step(action)
    sim = core.sim
    node = core.candidate_nodes[2 * 3 + 1]
    assert info["invalid_actions"] == 0
    assert sim.robot_state[4] == RobotState.PREPOSITIONING
    assert sim.robot_target_node[4] == node and sim.robot_sector[4] == 2
    assert env.warehouse.roadmap.sector[node] == 2
    np.testing.assert_allclose(obs["candidate_xy"][7], env.warehouse.roadmap.xy[node])
    # encode turns the node assignment back into the same candidate.
    from warehouse_env.sim.allocation import Assignment

    again = core.encode(Assignment.nodes([4], [node], sectors=2))
    assert again[4] == action[4]
    # No node candidates: the action space is the sector-centre one.
    plain = PreScheduleEnv(**SMALL, node_candidates=0)
    assert plain.core.num_candidates == 1 + k + lam


def test_envs__robot_task_slot_names_the_slot_a_robot_fetches() -> None:
    env = PreScheduleEnv(**SMALL)
    obs, _ = env.reset(seed=1)
    while obs["task_valid"].sum() == 0:
        obs, *_ = env.step(np.zeros(30, dtype=np.int64))
    action = np.zeros(30, dtype=np.int64)
    action[5] = 1  # slot 0
    obs, *_ = env.step(action)
    if env.core.sim.robot_state[5] == RobotState.TO_PICKUP:
        task = env.core.sim.robot_task[5]
        assert env.core._slots[obs["robot_task_slot"][5]] == task
    assert (obs["robot_task_slot"][env.core.sim.robot_state != RobotState.TO_PICKUP] == -1).all()


def test_envs__cost_block_is_every_robots_distance_plus_delay_at_every_step() -> None:
    # The fixed targets' distances come from the env's node-major table (built once): after
    # moves, new episodes and another seed they must equal a fresh read of the distance table.
    env = PreScheduleEnv(**SMALL)
    core = env.core
    rng = np.random.default_rng(0)
    for seed in (1, 2):
        obs, _ = env.reset(seed=seed)
        for _ in range(120):
            sim = core.sim
            node, ready = sim.robot_positions()
            delay_m = np.maximum(0.0, ready - sim.now_s)[:, None] * sim.config.speed_mps
            targets = np.concatenate([core.warehouse.sectors.centre, core.candidate_nodes])
            fixed = core.warehouse.distances.matrix(node, targets) + delay_m
            np.testing.assert_array_equal(
                obs["cost"][:, core.num_slots :], np.minimum(fixed, core.far_m)
            )
            m = int(obs["task_valid"].sum())
            pickups = sim.tasks.pickup[core._slots]
            tasks = core.warehouse.distances.matrix(node, pickups) + delay_m
            np.testing.assert_array_equal(obs["cost"][:, :m], np.minimum(tasks, core.far_m))
            mask = obs["action_mask"].astype(bool)
            action = np.array([rng.choice(np.flatnonzero(row)) for row in mask])
            obs, *_ = env.step(action)


def test_envs__unknown_load_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown load 'rush'; valid loads: light"):
        PreScheduleEnv(load="rush")


@settings(max_examples=25, deadline=None)
@given(st.lists(st.lists(st.integers(-5, 200), min_size=30, max_size=30), min_size=1, max_size=25))
def test_envs__adversarial_actions_never_break_invariants(actions: list[list[int]]) -> None:
    env = ENV_FOR_HYPOTHESIS
    env.reset(seed=3)
    last = -1.0
    for raw in actions:
        obs, _, _, _, _info = env.step(np.asarray(raw, dtype=np.int64))
        sim = env.core.sim
        assert sim.now_s > last
        last = sim.now_s
        held = sim.robot_task[sim.robot_task >= 0]
        assert held.size == np.unique(held).size  # no task held twice
        assert np.isfinite(sim.task_delivered_s).sum() == sim.delivered  # delivered once each
        assert env.observation_space.contains(obs)


ENV_FOR_HYPOTHESIS = PreScheduleEnv(**SMALL)


@pytest.mark.parametrize("policy", ["greedy", "classic-km"])
def test_envs__allocators_drive_the_env_with_the_simulator_metrics(policy: str) -> None:
    env = gym.make(
        "warehouse_env/PreSchedule-small-v0", tasks=400, arrival_window_s=1200.0, max_open_tasks=400
    )
    act = allocators.make(policy)
    obs, _ = env.reset(seed=11)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(act(obs))
        done = term or trunc
    assert term
    core = env.unwrapped.core
    expected = core.scenario.simulator().run(allocators.make(policy)).metrics.to_dict()
    assert info["metrics"] == expected


def test_envs__reward_is_minus_step_err_minus_wait_penalty() -> None:
    env = PreScheduleEnv(**SMALL, wait_penalty=0.0)
    env.reset(seed=2)
    _, reward, _, _, info = env.step(np.zeros(30, dtype=np.int64))  # nobody moves
    assert info["empty_robot_s"] == pytest.approx(30 * 5.0)
    assert reward == pytest.approx(-1.0)


class ConstantForecaster:
    name = "constant"

    def __init__(self, value: float, horizon: int) -> None:
        self.value, self.horizon, self.calls = value, horizon, 0

    def predict(self, history):
        self.calls += 1
        lam = history.num_sectors
        mean = np.full((lam, self.horizon), self.value)
        return Forecast(mean, np.ones_like(mean), frame=history.num_frames)


def test_wrappers__forecast_observation_calls_once_per_frame() -> None:
    base = PreScheduleEnv(**SMALL, horizon_frames=5)
    predictor = ConstantForecaster(0.25, horizon=5)
    env = ForecastObservation(base, predictor, history_days=0.5)
    obs, _ = env.reset(seed=0)
    assert obs["forecast_mean"].shape == (6, 5)
    assert env.observation_space.contains(obs)
    for _ in range(12):  # 12 steps of 5 s = 2 frames of 30 s
        obs, *_ = env.step(np.zeros(30, dtype=np.int64))
    assert predictor.calls == 3  # frames 0, 1 and 2
    np.testing.assert_allclose(obs["forecast_mean"], 0.25)
    history = env.history()
    assert history.num_frames == 1440 + 2  # half a day of past plus two episode frames


def test_wrappers__forecast_of_the_wrong_shape_is_a_clear_error() -> None:
    env = ForecastObservation(PreScheduleEnv(**SMALL, horizon_frames=5), ConstantForecaster(1, 3))
    with pytest.raises(ValueError, match=r"constant returned a forecast of shape \(6, 3\)"):
        env.reset(seed=0)


def test_wrappers__oracle_reveals_the_true_future_counts() -> None:
    base = PreScheduleEnv(**SMALL, horizon_frames=4)
    env = ForecastObservation(base, OracleForecaster(base))
    obs, _ = env.reset(seed=4)
    tasks = base.core.sim.tasks
    frames = np.floor(tasks.publish_s / 30.0).astype(int)
    for h in range(4):
        expected = np.bincount(tasks.sector[frames == h], minlength=6)
        np.testing.assert_array_equal(obs["forecast_mean"][:, h], expected)


def test_envs__rgb_array_render_shows_the_map() -> None:
    env = PreScheduleEnv(**SMALL, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(30, dtype=np.int64))
    frame = env.render()
    assert frame is not None and frame.dtype == np.uint8 and frame.ndim == 3
    assert frame.shape[2] == 3 and frame.shape[0] > 100 and frame.shape[1] > 300
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 5  # sectors, robots, tasks drawn


def test_envs__async_vector_env_steps() -> None:
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("warehouse_env/PreSchedule-small-v0", **SMALL) for _ in range(2)]
    )
    try:
        obs, _ = envs.reset(seed=[0, 1])
        assert obs["cost"].shape[0] == 2
        obs, reward, term, _trunc, _ = envs.step(np.zeros((2, 30), dtype=np.int64))
        assert reward.shape == (2,) and not term.any()
    finally:
        envs.close()


def test_envs__rllib_wraps_the_parallel_env() -> None:
    pytest.importorskip("ray.rllib")  # RLlib is optional (the rllib extra); Ray core is not
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    env = ParallelPettingZooEnv(warehouse_env.parallel_env(**SMALL, max_episode_steps=5))
    obs, _ = env.reset(seed=0)
    assert set(obs) == {f"robot_{i}" for i in range(30)}
    obs, rewards, _terms, _truncs, _ = env.step({agent: 0 for agent in obs})
    assert len(rewards) == 30


def test_envs__map_file_may_name_a_bundled_map(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("WAREHOUSE_ENV_CACHE", str(tmp_path))  # no calibration cached here
    with pytest.warns(UserWarning, match="no load calibration cached"):
        env = gym.make(
            "warehouse_env/PreSchedule-v0", map_file="warehouse_small", robots=6, tasks=40
        )
    obs, _ = env.reset(seed=0)
    assert obs["robot_node"].shape == (6,)
    assert env.unwrapped.warehouse.name == "warehouse_small"
    obs, *_ = env.step(np.zeros(6, dtype=np.int64))
    env.close()
    with pytest.raises(ValueError, match=r"neither a file nor a bundled map \(warehouse_large"):
        PreScheduleEnv(map_file="no_such_map")
