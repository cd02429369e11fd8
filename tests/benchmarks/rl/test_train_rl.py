"""The RL training scripts (residual PPO, MaskablePPO) on tiny budgets, and their agents played
through ``simulate`` as ``residual-ppo:`` / ``maskable-ppo:`` policies."""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from benchmarks.rl import train_maskable, train_residual
from benchmarks.rl.agents import FlatActionMask, flat_mask, make_env
from benchmarks.rl.training import PROGRESS_COLUMNS
from benchmarks.runs import run_policy

pytest.importorskip("sb3_contrib")

TINY = ["--tasks", "30", "--window-h", "0.05", "--eval-seeds", "3"]


def read_progress(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames or ()) == PROGRESS_COLUMNS
        return list(reader)


def sb3_temp_folders() -> set[Path]:
    """The ``SB3-<date>`` folders SB3 makes in the temp folder when a run sets no logger."""
    return set(Path(tempfile.gettempdir()).glob("SB3-*"))


@pytest.fixture(scope="module")
def residual(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("residual")
    argv = [*TINY, "--timesteps", "256", "--n-steps", "128", "--eval-every", "128"]
    argv += ["--envs", "1"]  # in-process: the worker envs have their own test
    before = sb3_temp_folders()
    report = train_residual.main([*argv, "--budget-minutes", "1", "--out", str(out)])
    report["sb3_temp_folders"] = sb3_temp_folders() - before
    return report


@pytest.fixture(scope="module")
def maskable(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("maskable")
    argv = [*TINY, "--timesteps", "100000", "--n-steps", "64", "--batch-size", "64"]
    argv += ["--eval-every", "64", "--eval-max-steps", "40", "--budget-minutes", "0.08"]
    return train_maskable.main([*argv, "--out", str(out)])


def test_flat_mask__is_what_the_env_accepts_on_a_random_rollout() -> None:
    from sb3_contrib.common.maskable.distributions import MaskableMultiCategoricalDistribution
    from torch import zeros

    env = make_env({"kind": "maskable-ppo", "env": {"tasks": 30, "arrival_window_s": 180.0}})
    assert isinstance(env, FlatActionMask)
    core = env.unwrapped.core  # type: ignore[attr-defined]
    nvec = env.action_space.nvec  # type: ignore[attr-defined]
    dist = MaskableMultiCategoricalDistribution(list(nvec))
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(6):
        mask = env.action_masks()
        assert mask.shape == (int(nvec.sum()),) and mask.dtype == bool
        assert np.array_equal(mask, flat_mask(obs))
        per_robot = mask.reshape(len(nvec), -1)  # (R, 1+K+λ+λ·C), robot-major
        for c in range(per_robot.shape[1]):  # candidate c for every robot: masked = invalid
            _, counts = core.decode(np.full(len(nvec), c))
            assert counts["invalid_actions"] == int((~per_robot[:, c]).sum())
        # MaskablePPO's own distribution, given this mask, only samples valid candidates.
        dist.proba_distribution(zeros(1, int(nvec.sum())))
        dist.apply_masking(mask[None])
        action = dist.sample()[0].numpy()
        assert per_robot[np.arange(len(nvec)), action].all()
        if rng.random() < 0.5:  # and a random valid action, to move the rollout on
            action = np.array([rng.choice(np.flatnonzero(row)) for row in per_robot])
        obs, _, terminated, truncated, info = env.step(action)
        assert info["invalid_actions"] == 0
        if terminated or truncated:
            obs, _ = env.reset()


def check_outputs(report: dict[str, Any]) -> None:
    rows = read_progress(Path(report["progress"]))
    assert rows and int(rows[-1]["timesteps"]) == report["timesteps"]
    for row in rows:
        assert float(row["wall_s"]) > 0 and 0.0 <= float(row["err"]) <= 1.0
        assert np.isfinite(float(row["mean_return"]))
    for key in ("best_model", "last_model"):
        path = Path(report[key])
        assert path.exists() and path.with_suffix(".json").exists()


def test_train_residual__logs_saves_and_plays_through_simulate(residual: dict[str, Any]) -> None:
    assert residual["sb3_temp_folders"] == set()  # nothing left behind in /tmp
    check_outputs(residual)
    assert residual["timesteps"] == 256 and not residual["out_of_budget"]
    assert len(read_progress(Path(residual["progress"]))) == 2  # at 128 and 256 steps
    result = run_policy(
        "small", f"residual-ppo:{residual['best_model']}", 5, tasks=30, window_h=0.05
    )
    assert result["policy"].startswith("residual-ppo:") and result["seed"] == 5
    assert result["tasks_delivered"] == result["tasks_total"] == 30  # null-km serves them all
    assert 0.0 <= result["err"] <= 1.0 and result["mpt_min"] > 0


def test_train_maskable__stops_at_the_budget_saves_and_plays_through_simulate(
    maskable: dict[str, Any],
) -> None:
    check_outputs(maskable)
    assert maskable["out_of_budget"] and 0 < maskable["timesteps"] < 100_000
    result = run_policy(
        "small", f"maskable-ppo:{maskable['last_model']}", 5, tasks=30, window_h=0.05, max_steps=80
    )
    assert result["policy"].startswith("maskable-ppo:") and result["tasks_total"] == 30
    assert 0 < result["tasks_delivered"] <= 30 and 0.0 <= result["err"] <= 1.0
    assert result["steps"] <= 80


def test_train_residual__with_a_forecast_in_the_observation(tmp_path: Path) -> None:
    argv = [*TINY, "--forecast", "historical-average", "--timesteps", "64", "--n-steps", "64"]
    argv += ["--envs", "1"]
    report = train_residual.main([*argv, "--eval-every", "64", "--out", str(tmp_path)])
    from benchmarks.rl.agents import load_agent

    model, settings = load_agent("residual-ppo", report["best_model"])
    assert settings["forecast"] == "historical-average"
    assert {"forecast_mean", "forecast_std"} <= set(model.observation_space.spaces)
    result = run_policy("small", f"residual-ppo:{report['best_model']}", 2, tasks=30, window_h=0.05)
    assert result["tasks_delivered"] == 30


def test_simulate__agent_for_another_fleet_is_a_clear_error(
    residual: dict[str, Any], maskable: dict[str, Any]
) -> None:
    for kind, report in (("residual-ppo", residual), ("maskable-ppo", maskable)):
        with pytest.raises(ValueError, match=r"trained for 30 robots.*pass --robots 30"):
            run_policy(
                "small", f"{kind}:{report['best_model']}", 0, robots=12, tasks=30, window_h=0.05
            )


def test_simulate__agent_of_another_kind_or_missing_is_a_clear_error(
    residual: dict[str, Any], tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match="saved as a residual-ppo model"):
        run_policy("small", f"maskable-ppo:{residual['best_model']}", 0, tasks=30, window_h=0.05)
    with pytest.raises(ValueError, match="no residual-ppo model"):
        run_policy("small", f"residual-ppo:{tmp_path / 'none.zip'}", 0, tasks=30, window_h=0.05)


def test_train_residual__worker_envs_reproduce_with_a_seed(tmp_path: Path) -> None:
    from benchmarks.rl.agents import load_agent

    argv = [*TINY, "--envs", "2", "--timesteps", "64", "--n-steps", "32", "--batch-size", "32"]
    argv += ["--eval-every", "100000"]

    def weights(seed: int, name: str) -> dict[str, Any]:
        report = train_residual.main([*argv, "--seed", str(seed), "--out", str(tmp_path / name)])
        assert report["envs"] == 2 and report["floor"] == "dwell" and report["timesteps"] == 64
        assert report["cpu_minutes"] > 0.0
        model, _ = load_agent("residual-ppo", report["last_model"])
        return {k: v.clone() for k, v in model.policy.state_dict().items()}

    first, again, other = weights(3, "a"), weights(3, "b"), weights(4, "c")
    assert all(np.array_equal(first[k].numpy(), again[k].numpy()) for k in first)
    assert any(not np.array_equal(first[k].numpy(), other[k].numpy()) for k in first)


def test_residual_agent__plays_by_name_from_the_shipped_folder(
    residual: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import shutil

    from benchmarks.labels import agent_name
    from benchmarks.rl import ppo

    best = Path(residual["best_model"])
    shutil.copy(best, tmp_path / "tiny.zip")
    shutil.copy(best.with_suffix(".json"), tmp_path / "tiny.json")
    monkeypatch.setattr(ppo, "SHIPPED_DIR", tmp_path)
    assert ppo.shipped_agents() == ["tiny"]
    result = run_policy("small", "residual-ppo:tiny", 5, tasks=30, window_h=0.05)
    by_path = run_policy("small", f"residual-ppo:{best}", 5, tasks=30, window_h=0.05)
    assert result["mpt_min"] == by_path["mpt_min"] and result["tasks_delivered"] == 30
    assert agent_name("residual-ppo:tiny") == agent_name(f"residual-ppo:{best}")
    with pytest.raises(ValueError, match=r"no shipped agent of that name: tiny"):
        run_policy("small", "residual-ppo:nameless", 5, tasks=30, window_h=0.05)


def test_shipped_agents__each_is_small_loads_and_plays_a_short_episode() -> None:
    from benchmarks.rl.ppo import SHIPPED_DIR, shipped_agents

    names = shipped_agents()
    assert names, "the package ships at least one residual-ppo agent"
    for name in names:
        assert (SHIPPED_DIR / f"{name}.zip").stat().st_size <= 5 * 2**20
        result = run_policy("small", f"residual-ppo:{name}", 1, tasks=40, window_h=0.05)
        assert result["tasks_delivered"] == result["tasks_total"] == 40
        assert result["policy"] == f"residual-ppo:{name}"
