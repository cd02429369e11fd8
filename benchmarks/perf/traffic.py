"""Traffic at scale: PIBT's speed, memory and plan legality (issue 27's targets).

``python -m benchmarks.perf.traffic [--out DIR] [--repeats N] [--quick]`` measures, each in a fresh
subprocess so that its peak memory (max RSS) is its own:

1. **The target episode**: ``warehouse_large`` (38,586 nodes), 500 robots, 20,000 tasks over 4 h
   (wave flow, scenario seed 0), ``classic-km`` with ``traffic="pibt"``: decision steps/s (each
   step is 5 ticks of one cell move), robot-moves planned per second, peak memory, tasks
   delivered, ``blocked_share``, ``stuck_events``, and the whole plan (every robot's node at every
   tick) checked by :func:`warehouse_env.traffic.check_plan`;
2. **the cost of traffic on a preset**: the ``small`` preset's episode (scenario seed 0,
   ``classic-km``) with ``none`` and with ``pibt``, and their wall-time ratio.

``--repeats N`` measures each N times in turn; the report gives medians and ranges. Every
finished measurement is appended to ``DIR/results.jsonl`` at once and a rerun skips it, so an
interrupted run resumes and loses no finished work; ``DIR/report.md`` is written at the end.
``--quick`` cuts the target to 100 robots and 4,000 tasks (a smoke run).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from benchmarks.perf.scale import measure_in_child, spread

TARGET = {"map": "warehouse_large", "robots": 500, "tasks": 20_000, "window_h": 4.0}
QUICK_TARGET = {"map": "warehouse_large", "robots": 100, "tasks": 4_000, "window_h": 4.0}


def child_episode(spec: dict[str, Any]) -> dict[str, Any]:
    """One episode: steps/s, what traffic cost, the plan checked, peak memory."""
    import resource
    import time

    import allocators
    from warehouse_env.sim.config import SimConfig
    from warehouse_env.sim.scenario import ScenarioConfig, build_scenario, preset_scenario
    from warehouse_env.sim.traffic import TrafficSimulator
    from warehouse_env.traffic import check_plan
    from warehouse_env.world.warehouse import Warehouse

    if spec["map"] in ("small", "middle", "large"):
        scenario = preset_scenario(spec["map"], seed=0)
    else:
        warehouse = Warehouse.from_file(spec["map"])
        config = ScenarioConfig(
            robots=spec["robots"],
            tasks=spec["tasks"],
            arrival_window_s=spec["window_h"] * 3600.0,
        )
        scenario = build_scenario(warehouse, config, seed=0)
    sim = scenario.simulator(SimConfig(traffic=spec["traffic"]))
    start = time.perf_counter()
    result = sim.run(allocators.make(spec["policy"]))
    wall = time.perf_counter() - start
    out: dict[str, Any] = {
        "steps": result.steps,
        "episode_s": wall,
        "steps_per_s": result.steps / wall,
        "delivered": result.metrics.tasks_delivered,
        "tasks": result.metrics.tasks_total,
        "mpt_min": result.metrics.mpt_min,
        "blocked_share": result.metrics.blocked_share,
        "stuck_events": result.metrics.stuck_events,
        "robots": scenario.config.robots,
        "nodes": scenario.warehouse.roadmap.num_nodes,
    }
    out["peak_rss_sim_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if isinstance(sim, TrafficSimulator):
        plan = sim.tick_nodes()
        summary = check_plan(scenario.warehouse.roadmap, plan)  # raises on any conflict
        out["plan_checked"] = True
        out["ticks"] = summary.ticks - 1
        out["moves_per_s"] = summary.moves / wall
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def plan(quick: bool, repeats: int) -> list[dict[str, Any]]:
    """Every measurement, each with a unique ``key``; repeats in turn."""
    if repeats < 1:
        raise ValueError(f"--repeats must be >= 1; got {repeats}")
    target = QUICK_TARGET if quick else TARGET
    specs: list[dict[str, Any]] = []
    for repeat in range(repeats):
        again = {"repeat": repeat} if repeat else {}
        specs.append(
            {"group": "target", "policy": "classic-km", "traffic": "pibt", **target, **again}
        )
        for traffic in ("none", "pibt"):
            specs.append(
                {
                    "group": "preset",
                    "policy": "classic-km",
                    "traffic": traffic,
                    "map": "small",
                    **again,
                }
            )
    for spec in specs:
        spec["key"] = json.dumps({k: v for k, v in spec.items() if k != "key"}, sort_keys=True)
    return specs


def report(rows: list[dict[str, Any]]) -> str:
    """The markdown report of finished measurements."""
    lines = ["# Traffic at scale (benchmarks.perf.traffic)", ""]
    target = [r for r in rows if r["group"] == "target"]
    if target:
        first = target[0]
        lines += [
            f"Target: {first['map']}, {first['robots']} robots, {first['tasks']} tasks over "
            f"{first['window_h']:g} h, {first['policy']}, traffic pibt (5 ticks a step).",
            "",
            "| steps | steps/s | robot-moves/s | delivered | blocked share | stuck events "
            "| plan checked | peak RSS MB (episode / with the check) |",
            "|---|---|---|---|---|---|---|---|",
            f"| {first['steps']} | {spread([r['steps_per_s'] for r in target], '.1f')} | "
            f"{spread([r['moves_per_s'] for r in target], '.0f')} | "
            f"{min(r['delivered'] for r in target)} / {first['tasks']} | "
            f"{first['blocked_share']:.3f} | {first['stuck_events']} | "
            f"{all(r.get('plan_checked') for r in target)} | "
            f"{max(r['peak_rss_sim_mb'] for r in target):.0f} / "
            f"{max(r['peak_rss_mb'] for r in target):.0f} |",
            "",
        ]
    preset = [r for r in rows if r["group"] == "preset"]
    none = [r["episode_s"] for r in preset if r["traffic"] == "none"]
    pibt = [r["episode_s"] for r in preset if r["traffic"] == "pibt"]
    if none and pibt:
        ratios = [p / n for p, n in zip(pibt, none, strict=False)]
        mpt = {r["traffic"]: r["mpt_min"] for r in preset}
        lines += [
            "The small preset's episode (seed 0, classic-km):",
            "",
            "| traffic | episode s | MPT min | blocked share |",
            "|---|---|---|---|",
            f"| none | {spread(none, '.1f')} | {mpt['none']:.3f} | 0 |",
            f"| pibt | {spread(pibt, '.1f')} | {mpt['pibt']:.3f} | "
            f"{next(r['blocked_share'] for r in preset if r['traffic'] == 'pibt'):.3f} |",
            "",
            f"pibt / none wall time: {spread(ratios, '.2f')}.",
            "",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.perf.traffic", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--out", default="results/perf-traffic", help="results folder")
    parser.add_argument("--repeats", type=int, default=1, help="measure each N times")
    parser.add_argument("--quick", action="store_true", help="a 100-robot target (smoke run)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child_episode(json.loads(args.child))))
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    store = out / "results.jsonl"
    rows = [json.loads(line) for line in store.read_text().splitlines()] if store.exists() else []
    done = {r["key"] for r in rows}
    for spec in plan(args.quick, args.repeats):
        if spec["key"] in done:
            continue
        print(f"measuring {spec['key']}", flush=True)
        row = {**spec, **measure_in_child("benchmarks.perf.traffic", spec)}
        with store.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        rows.append(row)
    keys = {s["key"] for s in plan(args.quick, args.repeats)}
    text = report([r for r in rows if r["key"] in keys])
    (out / "report.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
