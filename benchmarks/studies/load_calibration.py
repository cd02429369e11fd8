"""The load calibration of the presets: classic-km's utilisation, ERR and MPT over scenarios.

A preset's load is the window over which its tasks arrive. The ``saturated`` window was chosen so
that classic-km's ERR lands between 30 % and 40 %, as in the paper's classic column (36.6, 33.8,
32.0 %); the ``light``, ``moderate`` and ``heavy`` windows so that classic-km is about 60, 75 and
90 % busy (:data:`warehouse_env.world.layouts.LOADS`). This script re-measures them:
``python -m benchmarks.studies.load_calibration --loads [--seeds 5]`` prints, per preset and load,
the mean and standard deviation over scenario seeds of ERR, MPT and utilisation, as a Markdown
table; ``--window-h H ...`` tries other windows.

A map file has no hand-calibrated windows: :func:`map_load_scenario` builds its scenario at a
load through :mod:`warehouse_env.sim.mapscenario` (one classic-km episode measures the map's
constant, cached on disk), with :func:`classic_km_utilisation` as the measurement.
``python -m benchmarks.studies.load_calibration --map warehouse_small [--robots R --tasks N]``
prints the constant and the window of every load (the defaults: the tables' fleet of the map,
:func:`map_fleet`), and with ``--check`` the utilisation classic-km reaches at each.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import allocators
from warehouse_env.flow.common import FLOWS
from warehouse_env.sim.mapscenario import (
    DEFAULT_METHOD,
    LoadCalibration,
    calibrate,
    first_estimate_window_s,
    map_scenario,
)
from warehouse_env.sim.scenario import FlowName, Scenario, preset_scenario
from warehouse_env.world.layouts import LOADS, PRESETS
from warehouse_env.world.mapfile import BUNDLED_MAPS_DIR, resolve_map_path
from warehouse_env.world.warehouse import Warehouse

MEASURE_METHOD = DEFAULT_METHOD
"""What :func:`classic_km_utilisation` does (part of the calibration cache key)."""
MAP_FLEET_ROBOTS = 100
MAP_FLEETS: dict[str, tuple[int, int]] = {
    "warehouse_small": (MAP_FLEET_ROBOTS, 11_000),
    "warehouse_large": (MAP_FLEET_ROBOTS, 2_400),
}
"""The tables' fleet and tasks of each bundled map: 100 robots (a real-scale fleet, the same on
both maps so their rows differ by the map) and the tasks that make the moderate window about
2.5 h (many 10-45 min waves, and hundreds of 30 s frames for the forecasts, in a cell of a few
minutes): see README "Loads" and :func:`map_fleet`."""
MAP_TARGET_WINDOW_S = 2.5 * 3600.0


def classic_km_utilisation(scenario: Scenario) -> float:
    """classic-km's utilisation on the scenario's episode: the load calibration's measurement."""
    return float(scenario.simulator().run(allocators.make("classic-km")).metrics.utilisation)


def map_calibration(
    warehouse: Warehouse, robots: int, tasks: int, flow: FlowName = "wave"
) -> LoadCalibration:
    """The map's measured load constant (cached; one classic-km episode the first time)."""
    return calibrate(
        warehouse, robots, tasks, classic_km_utilisation, flow=flow, method=MEASURE_METHOD
    )


def map_load_scenario(
    warehouse: Warehouse,
    robots: int,
    tasks: int,
    load: str,
    *,
    seed: int = 0,
    run: int = 0,
    flow: FlowName = "wave",
) -> Scenario:
    """A map file's scenario at a named load, as the presets' (module docstring)."""
    return map_scenario(
        warehouse,
        robots,
        tasks,
        classic_km_utilisation,
        load=load,
        seed=seed,
        run=run,
        flow=flow,
        method=MEASURE_METHOD,
    )


def bundled_fleet(map_name: str) -> tuple[int, int] | None:
    """The tables' fleet of a bundled map, read without loading the map (a competition map's
    distance table is gigabytes).

    Args:
        map_name: A bundled map's name or any map file's path.

    Returns:
        :data:`MAP_FLEETS`' ``(robots, tasks)`` of a bundled map; None for another map file.
    """
    path = resolve_map_path(map_name).resolve()
    if path.parent == BUNDLED_MAPS_DIR.resolve() and path.stem in MAP_FLEETS:
        return MAP_FLEETS[path.stem]
    return None


def map_fleet(map_name: str, warehouse: Warehouse | None = None) -> tuple[int, int]:
    """The tables' ``(robots, tasks)`` of a map: :data:`MAP_FLEETS` for a bundled map; for
    another file, :data:`MAP_FLEET_ROBOTS` robots and the tasks whose first estimate puts the
    moderate window at :data:`MAP_TARGET_WINDOW_S` (rounded to 100; no simulation)."""
    bundled = bundled_fleet(map_name)
    if bundled is not None:
        return bundled
    return estimated_fleet(warehouse or Warehouse.from_file(map_name))


def estimated_fleet(warehouse: Warehouse) -> tuple[int, int]:
    """:func:`map_fleet` of a map file that is not bundled: :data:`MAP_FLEET_ROBOTS` robots and
    the tasks of a moderate window of :data:`MAP_TARGET_WINDOW_S` by the first estimate,
    rounded to 100 (at least 100)."""
    robots, probe = MAP_FLEET_ROBOTS, 1000
    # The estimate scales with tasks: the window of ``probe`` tasks at moderate, scaled.
    window = first_estimate_window_s(warehouse, robots, probe, utilisation=LOADS["moderate"])
    return robots, max(100, round(probe * MAP_TARGET_WINDOW_S / window / 100) * 100)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=list(PRESETS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--policies", nargs="+", default=["greedy", "classic-km"])
    parser.add_argument(
        "--window-h", type=float, nargs="*", help="windows to try (default: the preset's)"
    )
    parser.add_argument(
        "--loads", action="store_true", help="every load of the presets (light .. saturated)"
    )
    parser.add_argument("--map", help="a map file or bundled map: its measured constant instead")
    parser.add_argument("--robots", type=int, help="--map: fleet (default: the tables' fleet)")
    parser.add_argument("--tasks", type=int, help="--map: tasks (default: the tables' count)")
    parser.add_argument("--flow", choices=FLOWS, default="wave")
    parser.add_argument(
        "--check", action="store_true", help="--map: run classic-km at every load's window"
    )
    args = parser.parse_args()
    if args.map:
        map_report(args.map, args.robots, args.tasks, args.flow, args.check)
        return
    rows = []
    for name in args.presets:
        warehouse = Warehouse.from_preset(name)
        windows = args.window_h or [PRESETS[name].arrival_window_s / 3600.0]
        if args.loads:
            windows = [PRESETS[name].window_s(load) / 3600.0 for load in LOADS]
        for hours in windows:
            for policy in args.policies:
                runs = []
                for seed in range(args.seeds):
                    scenario = preset_scenario(
                        name, seed=seed, arrival_window_s=hours * 3600.0, warehouse=warehouse
                    )
                    runs.append(scenario.simulator().run(allocators.make(policy)).metrics)
                load = next((k for k in LOADS if PRESETS[name].window_s(k) == hours * 3600.0), "-")
                row = {"preset": name, "load": load, "window_h": hours, "policy": policy}
                row["seeds"] = args.seeds
                for key in ("err", "mpt_min", "utilisation", "throughput_per_h"):
                    values = [getattr(m, key) for m in runs]
                    row[key] = statistics.mean(values)
                    row[key + "_std"] = statistics.stdev(values) if len(values) > 1 else 0.0
                rows.append(row)
                print(json.dumps(row), flush=True)
    print("\n| preset | load | window h | policy | ERR % | MPT min | utilisation % | tasks/h |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        err = f"{100 * r['err']:.1f} ± {100 * r['err_std']:.1f}"
        mpt = f"{r['mpt_min']:.2f} ± {r['mpt_min_std']:.2f}"
        util = f"{100 * r['utilisation']:.1f} ± {100 * r['utilisation_std']:.1f}"
        print(
            f"| {r['preset']} | {r['load']} | {r['window_h']:.2f} | {r['policy']} | {err} | {mpt} "
            f"| {util} "
            f"| {r['throughput_per_h']:.0f} |"
        )


def map_report(
    map_name: str, robots: int | None, tasks: int | None, flow: FlowName, check: bool
) -> None:
    """Prints a map's load constant and windows (and, with ``check``, classic-km's utilisation
    at each window, scenario seed 0) as JSON lines."""
    warehouse = Warehouse.from_file(map_name)
    default_robots, default_tasks = map_fleet(map_name, warehouse)
    robots, tasks = robots or default_robots, tasks or default_tasks
    start = time.perf_counter()
    calibration = map_calibration(warehouse, robots, tasks, flow)
    row = {"map": warehouse.name, "robots": robots, "tasks": tasks, "flow": flow}
    row |= {
        "constant_h": calibration.constant_s / 3600.0,
        "reference_window_h": calibration.reference_window_s / 3600.0,
        "reference_utilisation": calibration.reference_utilisation,
        "episodes": calibration.episodes,
        "calibration_s": time.perf_counter() - start,
    }
    print(json.dumps(row), flush=True)
    for load in LOADS:
        out = {"load": load, "window_h": calibration.window_s(load) / 3600.0}
        if check:
            scenario = map_load_scenario(warehouse, robots, tasks, load, flow=flow)
            run = scenario.simulator().run(allocators.make("classic-km"))
            m = run.metrics
            out |= {"utilisation": m.utilisation, "err": m.err, "mpt_min": m.mpt_min}
            out["sim_wall_s"] = run.wall_s
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
