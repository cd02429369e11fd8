"""A map-file env at a named load: the window of the map's cached load calibration, else the
uncalibrated estimate with a warning; every env adapter reads the same resolved window."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import pytest

from warehouse_env.envs import PreScheduleEnv
from warehouse_env.envs.core import EnvConfig
from warehouse_env.envs.parallel import PreScheduleParallelEnv
from warehouse_env.envs.residual import PreScheduleSectorsEnv
from warehouse_env.sim.mapscenario import calibrate, estimated_window_s
from warehouse_env.world.warehouse import Warehouse

SETTINGS = {"map_file": "warehouse_small", "robots": 6, "tasks": 60}


@pytest.fixture(scope="module")
def small_map(bundled_warehouse) -> Warehouse:
    return bundled_warehouse("warehouse_small")


def test_map_env__without_a_calibration_estimates_the_window_and_says_how_to_measure(
    small_map: Warehouse, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("WAREHOUSE_ENV_CACHE", str(tmp_path))  # no calibration of other tests
    with pytest.warns(UserWarning, match="warehouse-bench simulate --map warehouse_small"):
        env = PreScheduleEnv(**SETTINGS, load="heavy", warehouse=small_map)
    expected = estimated_window_s(small_map, 6, 60, "heavy")
    assert env.config.arrival_window_s == expected
    assert env.core.scenario_config.arrival_window_s == expected
    with pytest.warns(UserWarning, match="load 'light' is estimated"):
        light = PreScheduleEnv(**SETTINGS, load="light", warehouse=small_map)
    ratio = light.core.scenario_config.arrival_window_s / expected
    assert ratio == pytest.approx(0.90 / 0.60)  # the env follows the load rule, not a fixed 4 h


def test_map_env__uses_the_cached_calibration_of_its_map_fleet_and_tasks(
    small_map: Warehouse, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("WAREHOUSE_ENV_CACHE", str(tmp_path))
    calibration = calibrate(small_map, 6, 60, lambda scenario: 0.70)  # a stand-in measurement
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # calibrated: no warning
        envs = [
            PreScheduleEnv(**SETTINGS, load="light", warehouse=small_map),
            PreScheduleParallelEnv(**SETTINGS, load="light", warehouse=small_map),
            PreScheduleSectorsEnv(**SETTINGS, load="light", warehouse=small_map),
        ]
    window = calibration.window_s("light")
    assert window == pytest.approx(0.70 * calibration.reference_window_s / 0.60)
    for env in envs:
        assert env.config.arrival_window_s == window
        assert env.core.scenario_config.arrival_window_s == window
    assert envs[0].max_episode_steps() == int(-(-(window + 4 * 3600.0) // 5.0))
    assert envs[2].max_episode_steps() == int(-(-(window + 4 * 3600.0) // 30.0))
    with pytest.warns(UserWarning, match="no load calibration cached for 7 robots"):
        other_fleet = PreScheduleEnv(**{**SETTINGS, "robots": 7}, warehouse=small_map, load="light")
    assert other_fleet.config.arrival_window_s == estimated_window_s(small_map, 7, 60, "light")


def test_map_env__an_explicit_window_wins_and_a_bare_config_cannot_guess_one(
    small_map: Warehouse,
) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = PreScheduleEnv(**SETTINGS, arrival_window_s=1800.0, warehouse=small_map)
    assert env.core.scenario_config.arrival_window_s == 1800.0
    with pytest.raises(ValueError, match="a map file's arrival window depends on the map"):
        EnvConfig(map_file="warehouse_small").scenario_config()


def test_map_env__its_spec_rebuilds_the_same_window_and_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("WAREHOUSE_ENV_CACHE", str(tmp_path))
    with pytest.warns(UserWarning, match="is estimated"):
        env = gym.make("warehouse_env/PreSchedule-v0", **SETTINGS)
    window = env.unwrapped.config.arrival_window_s  # type: ignore[attr-defined]
    assert env.spec is not None and env.spec.kwargs["arrival_window_s"] == window
    calibrate(env.unwrapped.warehouse, 6, 60, lambda scenario: 0.5)  # type: ignore[attr-defined]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the window is given: nothing to resolve again
        again = gym.make(env.spec)
    assert again.unwrapped.config.arrival_window_s == window  # type: ignore[attr-defined]
    assert again.spec is not None and again.spec.max_episode_steps == env.spec.max_episode_steps
