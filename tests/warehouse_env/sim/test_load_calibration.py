"""The presets' calibrated loads: classic-km's ERR and utilisation where each load says."""

from __future__ import annotations

import pytest

import allocators
from warehouse_env.sim.scenario import preset_scenario
from warehouse_env.world.layouts import LOADS, preset


@pytest.mark.parametrize("name", ["small", "middle", "large"])
def test_presets__classic_km_err_lies_between_30_and_40_percent_when_saturated(name: str) -> None:
    scenario = preset_scenario(name, seed=0, load="saturated")
    m = scenario.simulator().run(allocators.make("classic-km")).metrics
    assert m.tasks_delivered == m.tasks_total
    assert 0.30 <= m.err <= 0.40, f"{name}: ERR {m.err:.3f}"
    assert 1.0 < m.mpt_min < 15.0, f"{name}: MPT {m.mpt_min:.2f} min"
    # Wave flow, seeds 0-4: 94.3 ± 2.1 / 93.5 ± 2.1 / 94.6 ± 2.0 % (README,
    # benchmarks.studies.load_calibration).
    assert m.utilisation > 0.90


@pytest.mark.parametrize("name", ["small", "middle", "large"])
def test_presets__moderate_load_keeps_classic_km_about_75_percent_busy(name: str) -> None:
    scenario = preset_scenario(name, seed=1)  # moderate is the default
    assert scenario.config.arrival_window_s == preset(name).window_s("moderate")
    m = scenario.simulator().run(allocators.make("classic-km")).metrics
    assert m.tasks_delivered == m.tasks_total
    assert abs(m.utilisation - LOADS["moderate"]) < 0.04, f"{name}: {m.utilisation:.3f}"


def test_presets__windows_grow_as_the_load_falls_and_unknown_loads_list_the_valid_ones() -> None:
    for name in ("small", "middle", "large"):
        spec = preset(name)
        windows = [spec.window_s(load) for load in ("saturated", "heavy", "moderate", "light")]
        assert windows == sorted(windows)
        assert spec.window_s("saturated") == spec.arrival_window_s
    with pytest.raises(ValueError, match=r"unknown load 'busy'; valid loads: light .*moderate"):
        preset_scenario("small", load="busy")


def test_presets__a_scaled_fleet_keeps_its_load() -> None:
    half = preset_scenario("small", seed=0, robots=15, tasks=1600)
    spec = preset("small")
    expected = spec.window_s("moderate") * (1600 / spec.tasks) * (spec.robots / 15)
    assert half.config.arrival_window_s == pytest.approx(expected)
