"""The residual env on the dwell floor: the action moves dwell-km's quota, zero is dwell-km."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import warehouse_env  # noqa: F401  (registers the ids)
from benchmarks.runs import run_policy
from warehouse_env.envs import PreScheduleSectorsEnv
from warehouse_env.envs.floors import zigzag_deviation
from warehouse_env.types import RobotState

SMALL = {"tasks": 300, "arrival_window_s": 900.0}
SECTORS = 6
ZERO = np.zeros(SECTORS, dtype=np.int64)


def test_zigzag_deviation__code_zero_is_no_move_then_plus_minus_alternate() -> None:
    np.testing.assert_array_equal(zigzag_deviation(np.arange(7)), [0, 1, -1, 2, -2, 3, -3])


def test_sectors_env__dwell_floor_zero_action_is_dwell_km_bit_for_bit() -> None:
    env = gym.make("warehouse_env/PreScheduleSectors-small-v0", **SMALL, floor="dwell")
    env.reset(options={"scenario_seed": 3})
    done, info = False, {}
    while not done:
        _, _, term, trunc, info = env.step(ZERO)
        done = term or trunc
    # The `warehouse-bench simulate --policy dwell-km --seed 3` path, same scenario.
    expected = run_policy("small", "dwell-km", 3, tasks=300, window_h=900.0 / 3600.0)
    assert info["metrics"]["prepositioning_share"] > 0.0  # dwell-km holds robots
    assert info["metrics"] == {key: expected[key] for key in info["metrics"]}


def test_sectors_env__dwell_floor_action_moves_the_quota_by_its_deviation() -> None:
    env = PreScheduleSectorsEnv(**SMALL, floor="dwell")
    assert env.action_space == gym.spaces.MultiDiscrete([5] * SECTORS)  # deviations -2 .. 2
    obs, _ = env.reset(seed=4)
    cap = env.floor.cap  # type: ignore[attr-defined]
    quota = np.rint(obs["quota"] * cap).astype(np.int64)
    assert quota.sum() == round(0.4 * 30)  # dwell-km holds 40 % of the fleet
    action = np.array([1, 2, 3, 4, 0, 0])  # +1, -1, +2, -2, 0, 0
    obs, *_ = env.step(action)
    moved = np.clip(quota + np.array([1, -1, 2, -2, 0, 0]), 0, cap)
    np.testing.assert_array_equal(obs["target"], (moved / cap).astype(np.float32))
    sim = env.core._require_sim()
    held = (sim.robot_state == RobotState.PREPOSITIONING) & (sim.robot_sector >= 0)
    per_sector = np.bincount(sim.robot_sector[held], minlength=SECTORS)
    # Every held robot heads for a home of its sector, never more than the homes.
    homes = env.anchors
    for robot in np.flatnonzero(held):
        assert sim.robot_target_node[robot] in homes[sim.robot_sector[robot]]
    assert np.all(per_sector <= cap)


def test_sectors_env__dwell_floor_passes_check_env_and_replays_a_seed() -> None:
    from gymnasium.utils.env_checker import check_env

    made = gym.make("warehouse_env/PreScheduleSectors-v0", **SMALL, floor="dwell")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(made.unwrapped)
    assert [str(w.message) for w in caught] == []
    env = made.unwrapped

    def rollout(seed: int) -> list[float]:
        env.reset(seed=seed)
        env.action_space.seed(seed)
        out = []
        for _ in range(20):
            obs, reward, *_ = env.step(env.action_space.sample())
            assert env.observation_space.contains(obs)
            out.append(float(reward))
        return out

    assert rollout(2) == rollout(2)


def test_sectors_env__dwell_floor_clips_and_counts_codes_out_of_range() -> None:
    env = PreScheduleSectorsEnv(**SMALL, floor="dwell")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([9, -1, 0, 0, 0, 0]))
    assert info["invalid_actions"] == 2


def test_sectors_env__floor_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="floor must be one of"):
        PreScheduleSectorsEnv(floor="median")
    with pytest.raises(ValueError, match="history_days"):
        PreScheduleSectorsEnv(floor="dwell", history_days=0.0)


def test_sectors_env__vs_floor_frame_reward_is_the_floor_frame_wait_minus_the_agents() -> None:
    plain = PreScheduleSectorsEnv(**SMALL, floor="dwell")
    versus = PreScheduleSectorsEnv(**SMALL, floor="dwell", reward="vs_floor_frame")
    plain.reset(seed=6)
    versus.reset(seed=6)
    rng = np.random.default_rng(0)
    rewards = []
    for step in range(30):
        action = ZERO if step % 3 == 0 else rng.integers(0, 5, SECTORS)
        obs_p, _, term, _, info_p = plain.step(action)
        obs_v, reward, _, _, info_v = versus.step(action)
        # The copy played beside it leaves the real episode as it is.
        assert info_v["wait_s"] == info_p["wait_s"]
        for key in obs_p:
            np.testing.assert_array_equal(obs_p[key], obs_v[key])
        assert reward == pytest.approx((info_v["floor_wait_s"] - info_v["wait_s"]) / (30 * 30.0))
        if step % 3 == 0:
            assert reward == 0.0  # the floor's own action: the same frame exactly
        rewards.append(reward)
        if term:
            break
    assert any(r != 0.0 for r in rewards)


def test_sectors_env__vs_floor_episode_reward_sums_to_the_wait_saved_on_the_floor() -> None:
    floor = PreScheduleSectorsEnv(**SMALL, floor="dwell")
    _, _, floor_info = play_to_end(floor, lambda _: ZERO, seed=6)
    versus = PreScheduleSectorsEnv(**SMALL, floor="dwell", reward="vs_floor_episode")
    plain = PreScheduleSectorsEnv(**SMALL, floor="dwell")
    rng = np.random.default_rng(1)
    actions = [rng.integers(0, 5, SECTORS) for _ in range(600)]
    total, waits, info = play_to_end(versus, replay(actions), seed=6)
    _, plain_waits, plain_info = play_to_end(plain, replay(actions), seed=6)
    assert waits == plain_waits and info["metrics"] == plain_info["metrics"]  # same episode
    # Return = (total floor wait - total wait) / (R * frame_s) = N (MPT_floor - MPT) / (R * 30)
    mpt_floor, mpt = floor_info["metrics"]["mpt_min"], info["metrics"]["mpt_min"]
    assert total == pytest.approx(300 * (mpt_floor - mpt) * 60.0 / (30 * 30.0), rel=1e-6)
    assert mpt != mpt_floor
    _, _, zero_info = play_to_end(versus, lambda _: ZERO, seed=6)
    assert zero_info["floor_wait_s"] == zero_info["wait_s"]  # the floor's own episode


def replay(actions: list[np.ndarray]):
    """An ``act(obs)`` that plays ``actions`` in order."""
    stream = iter(actions)
    return lambda _obs: next(stream)


def play_to_end(env: PreScheduleSectorsEnv, act, seed: int) -> tuple[float, list[float], dict]:
    """Plays ``act(obs)`` to the end; the return, each step's wait and the last info."""
    obs, _ = env.reset(options={"scenario_seed": seed})
    total, waits, done, info = 0.0, [], False, {}
    while not done:
        obs, reward, term, trunc, info = env.step(act(obs))
        total += float(reward)
        waits.append(info["wait_s"])
        done = term or trunc
    return total, waits, info


def test_sectors_env__reward_setting_is_validated() -> None:
    with pytest.raises(ValueError, match="reward must be one of"):
        PreScheduleSectorsEnv(reward="mpt")


def test_dwell_floor__refuses_a_share_margin_it_does_not_apply() -> None:
    from warehouse_env.envs.floors import DwellFloor
    from warehouse_env.sim.dwell_plan import DwellConfig
    from warehouse_env.world.warehouse import Warehouse

    with pytest.raises(ValueError, match="release_margin only"):
        DwellFloor(Warehouse.from_preset("small"), 30, 2, 30.0, 7.0, DwellConfig(share_margin=0.5))
