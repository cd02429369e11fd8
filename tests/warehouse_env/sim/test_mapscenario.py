"""The load rule of map-file scenarios and its on-disk cache (warehouse_env.sim.mapscenario).

The measurement is a stand-in here (a callable that counts its calls), so these tests run no
allocator; tests/benchmarks/test_map_scenarios.py measures with classic-km itself.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from warehouse_env.sim.mapscenario import (
    LoadCalibration,
    cache_path,
    calibrate,
    calibration_key,
    first_estimate_window_s,
    map_scenario,
    rule_window_s,
)
from warehouse_env.sim.scenario import Scenario
from warehouse_env.world.warehouse import Warehouse


@pytest.fixture(scope="module")
def small_map() -> Warehouse:
    return Warehouse.from_file("warehouse_small", cache_dir=False)


@pytest.fixture(scope="module")
def constant(small_map: Warehouse) -> float:
    """A stand-in fleet's constant that puts 5 robots and 40 tasks 70 % busy at the first
    estimate's window (so the estimate holds: one episode)."""
    return 0.7 * first_estimate_window_s(small_map, 5, 40)


class LinearFleet:
    """A stand-in measurement that follows the rule exactly: u = constant / window."""

    def __init__(self, constant_s: float) -> None:
        self.constant_s = constant_s
        self.calls = 0

    def __call__(self, scenario: Scenario) -> float:
        self.calls += 1
        return min(1.0, self.constant_s / scenario.config.arrival_window_s)


def calibration(constant_s: float = 5400.0, **fields: object) -> LoadCalibration:
    base: dict[str, object] = dict(
        map_name="m",
        map_hash="h",
        robots=10,
        tasks=100,
        flow="wave",
        reference_window_s=constant_s / 0.75,
        reference_utilisation=0.75,
        method="test",
    )
    return LoadCalibration(**{**base, **fields})  # type: ignore[arg-type]


def test_rule_window__is_the_constant_over_each_loads_target() -> None:
    # 1.5 h of utilisation x window: 2.5 h at 60 %, 2 h at 75 %, 1 h 40 at 90 %, and the
    # presets' saturated bend 5400 / 1.024 = 5273.4375 s.
    assert rule_window_s(5400.0, "light") == pytest.approx(9000.0)
    assert rule_window_s(5400.0, "moderate") == pytest.approx(7200.0)
    assert rule_window_s(5400.0, "heavy") == pytest.approx(6000.0)
    assert rule_window_s(5400.0, "saturated") == pytest.approx(5273.4375)
    with pytest.raises(ValueError, match=r"unknown load 'busy'.*moderate"):
        rule_window_s(5400.0, "busy")
    with pytest.raises(ValueError, match="positive number of seconds"):
        rule_window_s(0.0, "moderate")


def test_load_calibration__constant_is_utilisation_times_window() -> None:
    cal = calibration(reference_window_s=8000.0, reference_utilisation=0.6)
    assert cal.constant_s == pytest.approx(4800.0)
    assert cal.window_s("moderate") == pytest.approx(6400.0)  # 4800 / 0.75
    assert cal.window_s("light") == pytest.approx(8000.0)
    assert cal.window_s("heavy") == pytest.approx(4800.0 / 0.9)
    assert cal.window_s("saturated") == pytest.approx(4800.0 / 1.024)


def test_load_calibration__rejects_a_utilisation_outside_0_1() -> None:
    with pytest.raises(ValueError, match="reference_utilisation must lie in"):
        calibration(reference_utilisation=1.5)
    with pytest.raises(ValueError, match="unknown task flow"):
        calibration(flow="steady")


def test_calibrate__measures_once_then_reads_the_cache(
    small_map: Warehouse, constant: float, tmp_path: Path
) -> None:
    fleet = LinearFleet(constant)
    first = calibrate(small_map, 5, 40, fleet, cache_dir=tmp_path, method="test")
    assert fleet.calls == 1 and first.episodes == 1
    assert first.constant_s == pytest.approx(constant)  # the stand-in follows the rule
    again = calibrate(small_map, 5, 40, fleet, cache_dir=tmp_path, method="test")
    assert fleet.calls == 1 and again == first
    # Another fleet, task count, flow or method is another measurement.
    calibrate(small_map, 6, 40, fleet, cache_dir=tmp_path, method="test")
    calibrate(small_map, 5, 40, fleet, cache_dir=tmp_path, method="test", flow="poisson")
    calibrate(small_map, 5, 40, fleet, cache_dir=tmp_path, method="other")
    assert fleet.calls == 4


def test_calibrate__rebuilds_a_corrupt_cache_file_never_trusting_it(
    small_map: Warehouse, constant: float, tmp_path: Path
) -> None:
    fleet = LinearFleet(constant)
    good = calibrate(small_map, 5, 40, fleet, cache_dir=tmp_path, method="test")
    path = cache_path(tmp_path, calibration_key(small_map, 5, 40, "wave", "test"))
    entry = json.loads(path.read_text())
    entry["calibration"]["reference_utilisation"] = 0.1  # a changed value, the old checksum
    path.write_text(json.dumps(entry))
    with pytest.warns(RuntimeWarning, match="checksum does not match"):
        rebuilt = calibrate(small_map, 5, 40, fleet, cache_dir=tmp_path, method="test")
    assert fleet.calls == 2 and rebuilt == good
    path.write_text('{"key": "trunc')  # cut short
    with pytest.warns(RuntimeWarning, match="unusable"):
        calibrate(small_map, 5, 40, fleet, cache_dir=tmp_path, method="test")
    assert fleet.calls == 3
    calibrate(small_map, 5, 40, fleet, cache_dir=tmp_path, method="test")  # rewritten whole
    assert fleet.calls == 3


def test_calibrate__a_far_off_first_estimate_is_re_aimed(small_map: Warehouse) -> None:
    estimate = first_estimate_window_s(small_map, 5, 40)
    fleet = LinearFleet(constant_s=0.95 * estimate)  # 95 % busy at the estimate: too busy
    cal = calibrate(small_map, 5, 40, fleet, cache_dir=False, method="test")
    assert cal.episodes == 2 and cal.reference_utilisation == pytest.approx(0.70)
    assert cal.constant_s == pytest.approx(0.95 * estimate)


def test_map_scenario__publishes_over_the_loads_window(
    small_map: Warehouse, constant: float
) -> None:
    fleet = LinearFleet(constant)
    scenario = map_scenario(small_map, 5, 40, fleet, load="light", cache_dir=False, seed=2)
    assert scenario.config.arrival_window_s == pytest.approx(constant / 0.6)
    assert scenario.config.robots == 5 and len(scenario.tasks) == 40 and scenario.seed == 2
