"""RecordEpisode: RL runs in the environments write recordings that replay."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import allocators
from warehouse_env.envs.record import RecordEpisode
from warehouse_env.recording.episode import load_recording


def test_record_episode__writes_the_episode_the_env_played(tmp_path: Path) -> None:
    env = gym.make(
        "warehouse_env/PreSchedule-small-v0",
        robots=6,
        tasks=60,
        arrival_window_s=600.0,
        max_open_tasks=64,
    )
    env = RecordEpisode(env, tmp_path / "episode-{episode}.rec", meta={"agent": "classic-km"})
    act = allocators.make("classic-km")
    obs, _ = env.reset(seed=3)
    sim = env.unwrapped.core.sim  # type: ignore[attr-defined]
    positions = []  # the node each robot next stands on, and when, after each env step
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(act(obs))
        positions.append(sim.robot_positions())
        done = terminated or truncated
    assert terminated
    path = Path(info["recording"])
    assert path == tmp_path / "episode-0.rec" and env.last_path == path
    rec = load_recording(path)
    assert rec.meta["agent"] == "classic-km" and rec.meta["episode"] == 0
    assert rec.meta["metrics"] == info["metrics"]  # the env's own episode metrics
    assert rec.num_robots == 6 and rec.num_steps == len(positions) + 1  # + the reset state
    xy, robots = rec["node_xy"].astype(np.float64), np.arange(6)
    for node, when in positions:
        where = rec.positions(when)[robots, robots]  # robot r at its own time when[r]
        np.testing.assert_allclose(where, xy[node], atol=1e-3)
    # The next episode goes to the next file.
    env.reset(seed=4)
    assert env.episode == 1


def test_record_episode__residual_env_episode_replays(tmp_path: Path) -> None:
    env = gym.make(
        "warehouse_env/PreScheduleSectors-small-v0", robots=6, tasks=40, arrival_window_s=300.0
    )
    env = RecordEpisode(env, tmp_path / "residual.rec")
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        done = terminated or truncated
    rec = load_recording(info["recording"])
    assert rec.meta["metrics"]["tasks_total"] == 40
    assert rec["robot_state"].shape[1] == 6


def test_record_episode__step_before_reset_and_a_foreign_env_are_clear_errors() -> None:
    env = RecordEpisode(
        gym.make("warehouse_env/PreSchedule-small-v0", tasks=20, arrival_window_s=120.0), "x.rec"
    )
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(None)
    with pytest.raises(ValueError, match="RecordEpisode needs one of the package's environments"):
        RecordEpisode(gym.make("CartPole-v1"), "x.rec").reset(seed=0)
