"""The residual env's headroom study: scripted policies on the dwell floor."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.rl import headroom
from warehouse_env.envs.floors import zigzag_deviation
from warehouse_env.envs.residual import PreScheduleSectorsEnv


def test_zigzag_code__inverts_the_envs_deviation_coding() -> None:
    codes = np.arange(9)
    np.testing.assert_array_equal(headroom.zigzag_code(zigzag_deviation(codes)), codes)
    np.testing.assert_array_equal(headroom.zigzag_code(np.array([0, 1, -1, 2, -2])), range(5))


def test_oracle_deviation__turns_the_floor_quota_into_the_true_counts_quota() -> None:
    env = PreScheduleSectorsEnv(tasks=300, arrival_window_s=900.0, floor="dwell")
    env.reset(options={"scenario_seed": 2})
    from warehouse_env.sim.dwell_plan import dwell_quotas

    action = headroom.oracle_deviation(env, np.random.default_rng(0))
    floor = env.floor
    truth = env.core._require_sim().view().future_counts(10).sum(axis=0)
    wanted = dwell_quotas(truth, floor.config, 30)  # type: ignore[attr-defined]
    moved = floor.quota + zigzag_deviation(action)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(moved, np.clip(wanted, floor.quota - 2, floor.quota + 2))  # type: ignore[attr-defined]


def test_headroom__floor_policy_returns_zero_against_itself(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = PreScheduleSectorsEnv

    def tiny(**kwargs: object) -> PreScheduleSectorsEnv:
        return real(**kwargs, tasks=200, arrival_window_s=600.0)  # type: ignore[arg-type]

    monkeypatch.setattr(headroom, "PreScheduleSectorsEnv", tiny)
    runs = {
        name: [headroom.play("small", s, p) for s in (1, 2)]
        for name, p in headroom.POLICIES.items()
    }
    summary = headroom.summarise(runs)
    assert summary["floor (dwell-km)"]["vs_floor_pct"] == (0.0, 0.0)
    assert summary["floor (dwell-km)"]["return_vs_floor"] == (0.0, 0.0)
    # The summary's vs_floor return is the env's own vs_floor_episode return on that episode.
    versus = PreScheduleSectorsEnv(
        tasks=200, arrival_window_s=600.0, floor="dwell", reward="vs_floor_episode"
    )
    versus.reset(options={"scenario_seed": 2})
    total, done, rng = 0.0, False, np.random.default_rng(2)
    while not done:
        _, reward, done, _, _ = versus.step(headroom.random_deviation(versus, rng))
        total += float(reward)
    assert runs["random deviation"][1]["return_vs_floor"] == pytest.approx(total, rel=1e-9)
    assert "| oracle deviation (privileged) |" in headroom.render(summary, "small", [1, 2])
