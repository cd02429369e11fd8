"""Imitation of the privileged oracle deviation: the student fits the teacher and plays unaided."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from benchmarks.rl import imitate
from benchmarks.runs import run_policy

pytest.importorskip("stable_baselines3")

TINY = ["--tasks", "60", "--window-h", "0.1", "--eval-seeds", "3", "--epochs", "3"]


def test_imitate__fits_the_teacher_saves_a_residual_agent_and_plays_it(tmp_path: Path) -> None:
    argv = [*TINY, "--episodes", "2", "--dagger-rounds", "1", "--dagger-episodes", "1"]
    report = imitate.main([*argv, "--out", str(tmp_path / "agent")])
    with (tmp_path / "agent" / "progress.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["round"]) for r in rows] == [0, 1]
    assert int(rows[1]["timesteps"]) > int(rows[0]["timesteps"]) > 0  # DAgger added states
    # Cross-entropy of 6 sectors' codes starts at 6 ln 5 = 9.66 for a uniform policy.
    assert float(rows[-1]["loss"]) < 6 * np.log(5)
    result = run_policy("small", f"residual-ppo:{report['best_model']}", 4, tasks=60, window_h=0.1)
    assert result["tasks_delivered"] == 60 and result["policy"].startswith("residual-ppo:")


def test_collect__labels_every_frame_with_the_teachers_action() -> None:
    from benchmarks.rl.agents import make_env

    env = make_env(
        {"kind": "residual-ppo", "env": {"tasks": 40, "arrival_window_s": 300.0, "floor": "dwell"}}
    )
    observations, labels = imitate.collect(env, [5], None, np.random.default_rng(0))
    assert len(labels) == len(observations["quota"]) > 0
    assert all(label.shape == (6,) and label.min() >= 0 and label.max() <= 4 for label in labels)


def test_make_env__moving_average_forecast_is_the_recent_rate_of_the_episode() -> None:
    from benchmarks.rl.agents import make_env

    settings = {
        "kind": "residual-ppo",
        "env": {"tasks": 40, "arrival_window_s": 300.0, "floor": "dwell"},
        "forecast": "moving-average",
    }
    env = make_env(settings)
    obs, _ = env.reset(seed=5)
    for _ in range(3):
        obs, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.int64))
    predictor = env.predictor  # type: ignore[attr-defined]
    assert predictor._model.name == "moving-average" and predictor._model.input_frames == 12
    history = env.history()  # type: ignore[attr-defined]  # what the forecast was made from
    # (λ,) the mean of the latest 12 frames, in the observation's count units
    expected = np.asarray(history.counts[-12:], dtype=np.float64).mean(axis=0) / env.scale  # type: ignore[attr-defined]
    assert expected.sum() > 0  # the test reads a busy stretch, not zeros
    np.testing.assert_allclose(obs["forecast_mean"][:, 0], expected, rtol=1e-6)
    np.testing.assert_allclose(obs["forecast_mean"][:, -1], expected, rtol=1e-6)
