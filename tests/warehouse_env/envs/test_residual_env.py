"""The residual env (hold robots per sector on top of null-km) and the shared real-task matcher."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import allocators
import warehouse_env  # noqa: F401  (registers the ids)
from benchmarks.runs import run_policy
from warehouse_env.envs import PreScheduleSectorsEnv
from warehouse_env.envs.wrappers import ForecastObservation, OracleForecaster
from warehouse_env.sim.matching import RealTaskMatcher
from warehouse_env.sim.scenario import preset_scenario
from warehouse_env.types import RobotState

SMALL = {"tasks": 300, "arrival_window_s": 900.0}
SECTORS = 6  # of the small preset
IDS = [
    "warehouse_env/PreScheduleSectors-v0",
    "warehouse_env/PreScheduleSectors-small-v0",
    "warehouse_env/PreScheduleSectors-middle-v0",
    "warehouse_env/PreScheduleSectors-large-v0",
]


def play(env: gym.Env, action: np.ndarray, **reset: object) -> tuple[float, int, dict]:
    """Plays ``action`` every step until the episode ends; returns the return, steps, last info."""
    env.reset(**reset)  # type: ignore[arg-type]
    total, steps, done, info = 0.0, 0, False, {}
    while not done:
        _, reward, term, trunc, info = env.step(action)
        total, steps, done = total + float(reward), steps + 1, term or trunc
    return total, steps, info


def test_real_task_matcher__is_null_km_bit_for_bit() -> None:
    scenario = preset_scenario("small", seed=2, **SMALL)
    expected = scenario.simulator().run(allocators.make("null-km")).metrics.to_dict()
    assert scenario.simulator().run(RealTaskMatcher()).metrics.to_dict() == expected


def test_sectors_env__zero_action_is_null_km_bit_for_bit() -> None:
    env = gym.make("warehouse_env/PreScheduleSectors-small-v0", **SMALL)
    _, _, info = play(env, np.zeros(SECTORS, dtype=np.int64), options={"scenario_seed": 3})
    # The `warehouse-bench simulate --policy null-km --seed 3` path, same scenario.
    expected = run_policy("small", "null-km", 3, tasks=300, window_h=900.0 / 3600.0)
    assert "metrics" in info and info["metrics"]["prepositioning_share"] == 0.0
    assert info["metrics"] == {key: expected[key] for key in info["metrics"]}


def test_sectors_env__one_id_per_preset_is_registered() -> None:
    for env_id, preset in zip(IDS, ["small", "small", "middle", "large"], strict=True):
        spec = gym.spec(env_id)
        assert spec.kwargs.get("preset", "small") == preset
        assert spec.entry_point == "warehouse_env.envs.residual:PreScheduleSectorsEnv"


@pytest.mark.parametrize("env_id", IDS[:2])  # middle and large take seconds: same code
def test_sectors_env__registered_ids_pass_gymnasium_check_env(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def rollout(env: gym.Env, seed: int, steps: int) -> list[tuple]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = []
    for _ in range(steps):
        obs, reward, term, trunc, _ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        out.append((reward, term, {key: value.copy() for key, value in obs.items()}))
        if term or trunc:
            break
    return out


def test_sectors_env__same_seed_same_rollout_bit_for_bit() -> None:
    env = gym.make("warehouse_env/PreScheduleSectors-small-v0", **SMALL)
    first, second = rollout(env, 7, 25), rollout(env, 7, 25)
    assert len(first) == len(second) == 25
    for (r1, t1, o1), (r2, t2, o2) in zip(first, second, strict=True):
        assert r1 == r2 and t1 == t2
        for key in o1:
            np.testing.assert_array_equal(o1[key], o2[key])
    other = rollout(env, 8, 25)
    assert any(a[0] != b[0] for a, b in zip(first, other, strict=False))


def test_sectors_env__spaces_hold_on_random_rollouts_with_a_forecast() -> None:
    base = PreScheduleSectorsEnv(**SMALL, horizon_frames=4)
    env = ForecastObservation(base, OracleForecaster(base))
    assert env.action_space == gym.spaces.MultiDiscrete([3] * SECTORS)
    obs, _ = env.reset(seed=1)
    tasks = base.core._require_sim().tasks
    first = np.bincount(tasks.sector[np.floor(tasks.publish_s / 30.0) == 0], minlength=SECTORS)
    # Normalised like the other counts: times count_scale, the true counts of frame 0.
    np.testing.assert_allclose(obs["forecast_mean"][:, 0] * base.count_scale, first, rtol=1e-6)
    env.action_space.seed(1)
    for _ in range(40):
        action = env.action_space.sample()
        obs, _, term, trunc, _ = env.step(action)
        assert env.observation_space.contains(obs)
        np.testing.assert_array_equal(obs["target"], action / 2)  # the target in force / H
        if term or trunc:
            break


def test_sectors_env__targets_are_filled_at_anchors_and_released() -> None:
    env = PreScheduleSectorsEnv(**SMALL)
    env.reset(seed=4)
    target = np.zeros(SECTORS, dtype=np.int64)
    target[0] = 2
    obs, *_ = env.step(target)
    sim = env.core._require_sim()
    held = np.flatnonzero((sim.robot_state == RobotState.PREPOSITIONING) & (sim.robot_sector == 0))
    assert held.size == 2 and np.all(sim.robot_sector[sim.robot_sector >= 0] == 0)
    assert set(sim.robot_target_node[held].tolist()) == set(env.anchors[0].tolist())
    assert obs["held"][0] == pytest.approx(2 / 30) and obs["target"][0] == 1.0
    obs, _, _, _, info = env.step(np.zeros(SECTORS, dtype=np.int64))
    assert info["held"] == 0 and obs["held"].sum() == 0.0


def test_sectors_env__return_is_minus_total_wait_per_robot_frame() -> None:
    env = PreScheduleSectorsEnv(**SMALL)
    total, _, info = play(env, np.ones(SECTORS, dtype=np.int64), seed=5)
    metrics = info["metrics"]
    assert metrics["prepositioning_share"] > 0.0
    # N tasks * MPT (s) / (R robots * 30 s frames)
    assert total == pytest.approx(-300 * metrics["mpt_min"] * 60.0 / (30 * 30.0), rel=1e-9)


def test_sectors_env__bad_actions_raise_or_are_clipped_and_counted() -> None:
    env = PreScheduleSectorsEnv(**SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        env.step(np.zeros(5, dtype=np.int64))
    with pytest.raises(ValueError, match="integer targets"):
        env.step(np.full(SECTORS, 0.5))
    obs, _, _, _, info = env.step(np.array([5, -1, 0, 0, 0, 0]))
    assert info["invalid_actions"] == 2 and obs["target"][0] == 1.0 and obs["target"][1] == 0.0


def test_sectors_env__time_limit_follows_scenario_and_make() -> None:
    env = gym.make("warehouse_env/PreScheduleSectors-v0", **SMALL)
    assert env.spec is not None and env.spec.max_episode_steps == 510  # ceil((900 + 4 h) / 30)
    short = gym.make("warehouse_env/PreScheduleSectors-v0", **SMALL, max_episode_steps=20)
    assert short.unwrapped.config.max_episode_steps == 20  # type: ignore[attr-defined]
    _, steps, _ = play(short, np.zeros(SECTORS, dtype=np.int64), seed=0)
    assert steps == 20


def test_sectors_env__config_is_validated() -> None:
    with pytest.raises(ValueError, match="multiple of decision_interval_s"):
        PreScheduleSectorsEnv(frame_s=30.0, decision_interval_s=7.0)
    with pytest.raises(ValueError, match="max_held_per_sector"):
        PreScheduleSectorsEnv(max_held_per_sector=0)
