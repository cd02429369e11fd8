"""Calibrated scenarios for any map file and fleet: the presets' load rule, measured once.

A load is named by the utilisation classic-km reaches on it
(:data:`~warehouse_env.world.layouts.LOADS`: light 0.60, moderate 0.75, heavy 0.90, saturated 0.95).
The presets found that away from saturation utilisation x arrival window is constant for a map,
fleet and task count (within 1 %), so each load's window is that constant over its target. A map
file has no hand-calibrated windows, so its constant is **measured**, once, for each map, fleet,
task count and flow:

1. a first estimate of the window that keeps the fleet about :data:`REFERENCE_UTILISATION` busy,
   from the mean distances of the scenario's own tasks (:func:`first_estimate_window_s`);
2. one classic-km episode (scenario seed 0, run 0) at that reference window; the constant is its
   utilisation x the window. When the estimate was far off (utilisation outside
   :data:`LINEAR_RANGE`, where the rule bends or the episode says little), the window is re-aimed
   at the reference utilisation and measured again, at most :data:`MAX_EPISODES` episodes in all;
3. ``window(load) = constant / target(load)`` (:func:`rule_window_s`), with the targets of
   :data:`RULE_TARGETS`: those of :data:`~warehouse_env.world.layouts.LOADS`, except saturated.

**Saturated.** Near saturation utilisation bends below the straight line (robots queue, the
makespan stretches past the window), so ``constant / 0.95`` would be too long a window. The
presets' saturated windows were found by a measured search (classic-km about 95 % busy) and sit
at their constant over 1.031, 1.021 and 1.020 (small, middle, large: 4.64 h / 4.50 h, 5.87 h /
5.75 h, 9.69 h / 9.50 h); a map file takes their mean, :data:`SATURATED_RULE_TARGET` (1.024):
the presets' measured bend extrapolated, not a search of its own.

**What the rule gives** (classic-km, scenario seed 0, the tables' fleets of
:data:`benchmarks.studies.load_calibration.MAP_FLEETS`): light and moderate land on target within a
point (warehouse_small 60.5 / 75.0 %, warehouse_large 60.4 / 75.4 %); heavy and saturated land lower
than on the presets (86 / 90 % and 84 / 88 %): the bend comes earlier on these maps, whose
episodes hold fewer tasks per robot (110 and 24, against 200-250 on the presets), so the drain
after the last publish weighs more. A measured search per map was tried and dropped: on
warehouse_large utilisation stays below about 92 % at any window of that task count, and one
seed's utilisation is not monotone in the window there (the wave flow's realisation changes with
it), so the search cost minutes and found no better window. Name heavy and saturated on a map
file by the rule, and read their utilisation in the results.

**Cache.** The measurement (not the windows, which follow from it) is kept under
``$WAREHOUSE_ENV_CACHE`` (else ``~/.cache/warehouse_env``) in ``scenarios/``, one JSON file per
key: the SHA-256 of the map's content (graph, roles, sectors), the fleet, task count, flow, the
simulation and scenario settings and the method. Each file holds a CRC-32 of its payload; a
corrupt or stale file is reported with a warning and measured again, never trusted.

The measuring itself (a classic-km run) lives in :mod:`benchmarks.studies.load_calibration`, since
this package never imports the allocators: :func:`calibrate` and :func:`map_scenario` take it as a
callable ``measure(scenario) -> utilisation``.
"""

from __future__ import annotations

import hashlib
import json
import warnings
import zlib
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from warehouse_env.files import write_text_atomically
from warehouse_env.flow.common import FlowName, check_flow
from warehouse_env.sim.scenario import Scenario, ScenarioConfig, build_scenario
from warehouse_env.sim.simulator import SimConfig
from warehouse_env.world.distances import default_cache_dir, resolve_cache_dir
from warehouse_env.world.layouts import LOADS, check_load
from warehouse_env.world.warehouse import Warehouse

CALIBRATION_VERSION = 1
SATURATED_RULE_TARGET = 1.024
"""The presets' saturated windows over their constant, inverted: 1.031, 1.021, 1.020 (4.64 /
4.50 h, 5.87 / 5.75 h, 9.69 / 9.50 h), their mean (module docstring)."""
RULE_TARGETS: dict[str, float] = {**LOADS, "saturated": SATURATED_RULE_TARGET}
"""Load name -> the divisor of the constant that gives its window."""
REFERENCE_UTILISATION = 0.70
"""Aim of the reference window: moderately busy, well inside the linear range."""
LINEAR_RANGE = (0.50, 0.85)
"""Measured utilisations accepted for the constant; outside it the window is re-aimed."""
MAX_EPISODES = 3
MAP_FILE_ROBOTS, MAP_FILE_TASKS = 20, 2000
"""A map file's fleet and tasks when none are given (the envs, ``warehouse-bench simulate``)."""
DEFAULT_METHOD = "classic-km seed 0 run 0"
"""How :func:`benchmarks.studies.load_calibration.classic_km_utilisation` measures (part of the
key)."""
EMPTY_LEG_SHARE = 0.5
"""classic-km's empty leg over a random pairing's (first estimate only; 0.47 measured on
warehouse_large with 100 robots)."""

Measure = Callable[[Scenario], float]
"""Runs classic-km on a scenario's episode and returns its utilisation (0..1)."""


@dataclass(frozen=True)
class LoadCalibration:
    """The measured load constant of one map, fleet, task count and flow.

    Attributes:
        map_name: The map's name (for messages; the key is ``map_hash``).
        map_hash: SHA-256 of the map's content (graph, roles, sectors).
        robots: Fleet size.
        tasks: Tasks in an episode.
        flow: ``"wave"`` or ``"poisson"``.
        reference_window_s: The window of the episode the constant was measured on.
        reference_utilisation: classic-km's utilisation on that episode.
        method: How it was measured (e.g. ``"classic-km seed 0 run 0"``), part of the key.
        episodes: Episodes run to find the reference window (1 when the estimate held).
    """

    map_name: str
    map_hash: str
    robots: int
    tasks: int
    flow: str
    reference_window_s: float
    reference_utilisation: float
    method: str
    episodes: int = 1

    def __post_init__(self) -> None:
        if self.robots < 1 or self.tasks < 1:
            raise ValueError(
                f"LoadCalibration needs robots and tasks >= 1; got {self.robots}, {self.tasks}"
            )
        check_flow(self.flow)
        if not (np.isfinite(self.reference_window_s) and self.reference_window_s > 0):
            raise ValueError(
                f"LoadCalibration.reference_window_s must be > 0; got {self.reference_window_s}"
            )
        if not 0 < self.reference_utilisation <= 1:
            raise ValueError(
                "LoadCalibration.reference_utilisation must lie in (0, 1]; "
                f"got {self.reference_utilisation}"
            )

    @property
    def constant_s(self) -> float:
        """Utilisation x window, seconds: the same for every load away from saturation."""
        return self.reference_utilisation * self.reference_window_s

    def window_s(self, load: str) -> float:
        """The arrival window of ``load`` (:func:`rule_window_s`)."""
        return rule_window_s(self.constant_s, load)


def rule_window_s(constant_s: float, load: str) -> float:
    """``constant_s / RULE_TARGETS[load]``: the window that puts classic-km at ``load``.

    Raises:
        ValueError: An unknown load (the message lists the valid ones) or a constant <= 0.
    """
    check_load(load)
    if not (np.isfinite(constant_s) and constant_s > 0):
        raise ValueError(
            f"the load constant must be a positive number of seconds; got {constant_s}"
        )
    return constant_s / RULE_TARGETS[load]


def first_estimate_window_s(
    warehouse: Warehouse,
    robots: int,
    tasks: int,
    *,
    flow: FlowName = "wave",
    seed: int = 0,
    utilisation: float = REFERENCE_UTILISATION,
    sim_config: SimConfig | None = None,
) -> float:
    """The window that would keep ``robots`` about ``utilisation`` busy, without simulating.

    A task keeps a robot busy for its loaded leg, its empty leg and the two services; the legs
    are the mean distances of the scenario's own tasks (pickup to drop-off; for the empty leg,
    a drop-off to the next task's pickup, times :data:`EMPTY_LEG_SHARE` since classic-km sends a
    nearby robot). Then ``window = tasks * busy / (robots * utilisation)``.
    """
    sim = sim_config or SimConfig()
    probe = build_scenario(warehouse, ScenarioConfig(robots, tasks, 3600.0), seed=seed, flow=flow)
    t = probe.tasks
    loaded = warehouse.distances.between(t.pickup, t.dropoff)
    empty = warehouse.distances.between(t.dropoff[:-1], t.pickup[1:]) if len(t) > 1 else loaded
    metres = float(np.mean(loaded)) + EMPTY_LEG_SHARE * float(np.mean(empty))
    busy_s = metres / sim.speed_mps + sim.load_s + sim.unload_s
    return tasks * busy_s / (robots * utilisation)


def calibration_key(
    warehouse: Warehouse,
    robots: int,
    tasks: int,
    flow: str,
    method: str,
    sim_config: SimConfig | None = None,
) -> str:
    """SHA-256 of everything the measured constant depends on (module docstring)."""
    fields = {
        "version": CALIBRATION_VERSION,
        "map": warehouse.roadmap.content_hash,
        "robots": int(robots),
        "tasks": int(tasks),
        "flow": flow,
        "method": method,
        "sim": asdict(sim_config or SimConfig()),
        "scenario": asdict(ScenarioConfig(robots, tasks, 1.0)) | {"arrival_window_s": None},
    }
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()


def calibration_cache_dir() -> Path:
    """``scenarios/`` beside the distance tables' ``distances/`` (same environment variable)."""
    return default_cache_dir().parent / "scenarios"


def calibrate(
    warehouse: Warehouse,
    robots: int,
    tasks: int,
    measure: Measure,
    *,
    flow: FlowName = "wave",
    method: str = DEFAULT_METHOD,
    cache_dir: str | Path | bool | None = None,
) -> LoadCalibration:
    """The load constant of a map, fleet and task count: from the cache, or measured and cached.

    Args:
        warehouse: The map.
        robots: Fleet size.
        tasks: Tasks in an episode.
        measure: Runs classic-km on a scenario and returns its utilisation
            (:func:`benchmarks.studies.load_calibration.classic_km_utilisation`).
        flow: The task flow of the scenarios.
        method: What ``measure`` does, in words; part of the cache key, so another measuring
            method never reads this one's constant.
        cache_dir: Cache folder; None = :func:`calibration_cache_dir`, False = no disk cache.

    Raises:
        ValueError: An unknown flow, or ``measure`` returned no utilisation in (0, 1].
    """
    cached = cached_calibration(
        warehouse, robots, tasks, flow=flow, method=method, cache_dir=cache_dir
    )
    if cached is not None:
        return cached
    window = first_estimate_window_s(warehouse, robots, tasks, flow=flow)
    for episode in range(1, MAX_EPISODES + 1):
        config = ScenarioConfig(robots=robots, tasks=tasks, arrival_window_s=window)
        utilisation = float(measure(build_scenario(warehouse, config, seed=0, run=0, flow=flow)))
        if not 0 < utilisation <= 1:
            raise ValueError(
                f"calibrating {warehouse.name} ({robots} robots, {tasks} tasks): the measuring "
                f"episode returned utilisation {utilisation}; expected a share in (0, 1]"
            )
        low, high = LINEAR_RANGE
        if low <= utilisation <= high or episode == MAX_EPISODES:
            break
        window = utilisation * window / REFERENCE_UTILISATION  # re-aimed with the rule itself
    result = LoadCalibration(
        map_name=warehouse.name,
        map_hash=warehouse.roadmap.content_hash,
        robots=int(robots),
        tasks=int(tasks),
        flow=flow,
        reference_window_s=float(window),
        reference_utilisation=utilisation,
        method=method,
        episodes=episode,
    )
    directory = resolve_cache_dir(cache_dir, calibration_cache_dir)
    if directory is not None:
        _store(directory, calibration_key(warehouse, robots, tasks, flow, method), result)
    return result


def cached_calibration(
    warehouse: Warehouse,
    robots: int,
    tasks: int,
    *,
    flow: FlowName = "wave",
    method: str = DEFAULT_METHOD,
    cache_dir: str | Path | bool | None = None,
) -> LoadCalibration | None:
    """The cached calibration of a map, fleet and task count, or None: nothing is measured
    (for :mod:`warehouse_env.envs`, which cannot run classic-km; see :func:`calibrate`)."""
    check_flow(flow)
    directory = resolve_cache_dir(cache_dir, calibration_cache_dir)
    if directory is None:
        return None
    return _load(directory, calibration_key(warehouse, robots, tasks, flow, method))


def estimated_window_s(
    warehouse: Warehouse, robots: int, tasks: int, load: str, *, flow: FlowName = "wave"
) -> float:
    """The window of ``load`` from the first estimate alone (:func:`first_estimate_window_s`
    taken as the reference window at :data:`REFERENCE_UTILISATION`): what a map file gets when
    its calibration has not been measured. Uncalibrated: classic-km may be some points off."""
    reference = first_estimate_window_s(warehouse, robots, tasks, flow=flow)
    return rule_window_s(REFERENCE_UTILISATION * reference, load)


def map_scenario(
    warehouse: Warehouse,
    robots: int,
    tasks: int,
    measure: Measure,
    *,
    load: str = "moderate",
    seed: int = 0,
    run: int = 0,
    flow: FlowName = "wave",
    method: str = DEFAULT_METHOD,
    cache_dir: str | Path | bool | None = None,
) -> Scenario:
    """A scenario of any map at a named load: ``tasks`` tasks for ``robots`` robots over the
    calibrated window of ``load`` (:func:`calibrate`, then :meth:`LoadCalibration.window_s`);
    ``method`` names what ``measure`` does (the cache key, see :func:`calibrate`).

    Raises:
        ValueError: An unknown load or flow (the message lists the valid ones).
    """
    check_load(load)
    calibration = calibrate(
        warehouse, robots, tasks, measure, flow=flow, method=method, cache_dir=cache_dir
    )
    config = ScenarioConfig(robots=robots, tasks=tasks, arrival_window_s=calibration.window_s(load))
    return build_scenario(warehouse, config, seed=seed, run=run, flow=flow)


# ------------------------------------------------------------------------------- cache files
def cache_path(directory: Path, key: str) -> Path:
    return directory / f"load-{key[:32]}.json"


def _checksum(payload: dict[str, object]) -> int:
    return zlib.crc32(json.dumps(payload, sort_keys=True).encode())


def _load(directory: Path, key: str) -> LoadCalibration | None:
    path = cache_path(directory, key)
    if not path.exists():
        return None
    try:
        entry = json.loads(path.read_text())
        if entry.get("key") != key:
            raise ValueError("it belongs to another map, fleet or flow")
        payload = entry["calibration"]
        if _checksum(payload) != entry.get("crc32"):
            raise ValueError("its checksum does not match (the file is corrupted)")
        return LoadCalibration(**payload)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        warnings.warn(
            f"load calibration cache {path} is unusable ({exc}); it is not used",
            RuntimeWarning,
            stacklevel=3,
        )
        return None


def _store(directory: Path, key: str, calibration: LoadCalibration) -> None:
    path = cache_path(directory, key)
    payload = asdict(calibration)
    entry = {"key": key, "calibration": payload, "crc32": _checksum(payload)}
    try:
        # Whole or absent, also with several workers at once.
        write_text_atomically(path, json.dumps(entry, indent=1))
    except OSError as exc:
        warnings.warn(
            f"cannot write the load calibration cache in {directory} ({exc}); continuing "
            "without it",
            RuntimeWarning,
            stacklevel=3,
        )
