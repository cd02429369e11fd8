"""Real-scale speed and memory: hundreds of robots on the competition maps (issue 14's targets).

``python -m benchmarks.perf.scale [--out DIR] [--quick] [--repeats N]`` measures, each in a fresh
subprocess so that its peak memory (max RSS) is its own:

1. **The target episode**: ``warehouse_large`` (38,586 nodes), 500 robots, 20,000 tasks over 4 h
   (wave flow, scenario seed 0): decision steps/s of ``classic-km``, ``null-km`` (Hybrid-KM's
   matcher, no forecast) and ``hybrid-km`` (historical average fitted on 7 days of the scenario's
   past, horizon 10 frames), the median and p95 time of one Hybrid-KM round (one call of the
   allocator that matched), and peak memory;
2. **the Gymnasium env** on the same scenario with random valid actions (steps/s after reset);
3. **the distance table**: built cold into an empty cache folder, then loaded from it;
4. **scaling**: steps/s and peak memory against robots (50 ... 1,000 on ``warehouse_large``, 40
   tasks a robot over 4 h, the target's load per robot) and against map size (200 robots, 8,000
   tasks: the three presets' layouts, ``warehouse_small``, ``warehouse_large``), with the growth
   rate: the least-squares slope of log(time a step) on log(robots), or on log(nodes).

This shared machine's timings vary by up to 40 % from one run to the next: ``--repeats N``
measures the target's episodes and env N times, in turn, and the report gives each one's median
and range. Every finished measurement is appended to ``DIR/results.jsonl`` at once; a rerun
skips those there, so an interrupted run resumes and loses no finished work. The report
(``DIR/report.md``) and the plot (``DIR/scaling.png``) are written at the end. Timings are
wall-clock on this machine: compare ratios across machines, not absolute values.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from warehouse_env.world.layouts import PRESETS

TARGET = {"map": "warehouse_large", "robots": 500, "tasks": 20_000, "window_h": 4.0}
ROBOTS = (50, 100, 200, 500, 1_000)
TASKS_PER_ROBOT = 40
MAP_SIZES = ("small", "middle", "large", "warehouse_small", "warehouse_large")
MAP_ROBOTS = 200

ENV_STEPS = 300
HORIZON = 10


# ------------------------------------------------------------------------- child measurements
def _warehouse(name: str, cache: str | None) -> Any:
    """A preset's layout (any fleet and task count go on it) or a map file by name or path."""
    from warehouse_env.world.warehouse import Warehouse

    if name in PRESETS:
        return Warehouse.from_preset(name, cache_dir=cache)
    return Warehouse.from_file(name, cache_dir=cache)


def _scenario(spec: dict[str, Any]) -> Any:
    from warehouse_env.sim.scenario import ScenarioConfig, build_scenario

    warehouse = _warehouse(spec["map"], spec.get("cache"))
    config = ScenarioConfig(
        robots=spec["robots"], tasks=spec["tasks"], arrival_window_s=spec["window_h"] * 3600.0
    )
    return build_scenario(warehouse, config, seed=0)


def _allocator(policy: str, scenario: Any) -> Any:
    import allocators
    from benchmarks.runs import prescheduling_policy

    if policy in ("null-km", "hybrid-km"):
        predictor = "historical-average" if policy == "hybrid-km" else None
        made, _ = prescheduling_policy(
            policy, scenario, predictor, HORIZON, 7.0, 0, False, options={}
        )
        return made
    return allocators.make(policy)


def _peak_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def child_episode(spec: dict[str, Any]) -> dict[str, Any]:
    """One episode of ``spec["policy"]``: steps/s, round times, delivered tasks, peak memory."""
    import time

    scenario = _scenario(spec)
    allocator = _allocator(spec["policy"], scenario)
    rounds: list[float] = []
    inner = allocator.__call__

    class Timed:  # times each decision; a round is a decision that matched (not skipped)
        name = allocator.name

        def reset(self, *args: Any, **kwargs: Any) -> Any:
            return allocator.reset(*args, **kwargs)

        def __call__(self, view: Any) -> Any:
            start = time.perf_counter()
            out = inner(view)
            rounds.append(time.perf_counter() - start)
            return out

    result = scenario.simulator().run(Timed())
    ms = np.asarray(rounds) * 1e3
    # A decision that skipped the matching (nothing changed) takes microseconds, a round
    # milliseconds: rounds are the decisions above 5 % of the median (at 500 robots nearly every
    # decision is a round, so the median is a round's).
    matched = ms[ms > 0.05 * np.median(ms)] if ms.size else ms
    return {
        "steps": result.steps,
        "episode_s": result.wall_s,
        "steps_per_s": result.steps / result.wall_s,
        "round_ms_median": float(np.median(matched)) if matched.size else 0.0,
        "round_ms_p95": float(np.percentile(matched, 95)) if matched.size else 0.0,
        "delivered": result.metrics.tasks_delivered,
        "tasks": result.metrics.tasks_total,
        "utilisation": result.metrics.utilisation,
        "nodes": scenario.warehouse.roadmap.num_nodes,
        "peak_rss_mb": _peak_mb(),
    }


def child_env(spec: dict[str, Any]) -> dict[str, Any]:
    """Gymnasium env steps/s with one random valid candidate per robot (after the reset)."""
    import time

    import gymnasium as gym

    import warehouse_env  # noqa: F401  (registers the environments)
    from benchmarks.perf.env import valid_random_action

    warehouse = _warehouse(spec["map"], spec.get("cache"))
    env = gym.make(
        "warehouse_env/PreSchedule-v0",
        map_file=spec["map"],
        robots=spec["robots"],
        tasks=spec["tasks"],
        arrival_window_s=spec["window_h"] * 3600.0,
        warehouse=warehouse,
    )
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    obs, _ = env.reset(seed=0)
    reset_s = time.perf_counter() - start
    start = time.perf_counter()
    steps = 0
    for _ in range(spec["steps"]):
        obs, _, term, trunc, _ = env.step(valid_random_action(obs["action_mask"], rng))
        steps += 1
        if term or trunc:
            break
    elapsed = time.perf_counter() - start
    env.close()
    return {
        "steps": steps,
        "steps_per_s": steps / elapsed,
        "reset_s": reset_s,
        "peak_rss_mb": _peak_mb(),
    }


def child_table(spec: dict[str, Any]) -> dict[str, Any]:
    """The distance table of ``spec["map"]`` built into (or loaded from) ``spec["cache"]``."""
    warehouse = _warehouse(spec["map"], spec["cache"])
    table = warehouse.distances
    return {
        "from_cache": table.built_from_cache,
        "table_s": table.build_seconds,
        "targets": table.num_targets,
        "nodes": warehouse.roadmap.num_nodes,
        "compact": table.unit is not None,
        "lazy": table.is_lazy,
        "peak_rss_mb": _peak_mb(),
    }


CHILDREN = {"episode": child_episode, "env": child_env, "table": child_table}


# ------------------------------------------------------------------------------- the driver
def plan(quick: bool, repeats: int = 1) -> list[dict[str, Any]]:
    """Every measurement of a run, each a spec with a unique ``key``; the target's episodes and
    env are measured ``repeats`` times, in turn (a repeat's key has its number; the first one's
    key is that of a run without repeats, so such a run's results count as the first)."""
    if repeats < 1:
        raise ValueError(f"--repeats must be >= 1; got {repeats}")
    specs: list[dict[str, Any]] = [{"kind": "table", "map": "warehouse_large"}]
    for repeat in range(repeats):
        again = {"repeat": repeat} if repeat else {}
        for policy in ("classic-km", "null-km", "hybrid-km"):
            specs.append(
                {"kind": "episode", "group": "target", "policy": policy, **TARGET, **again}
            )
        specs.append({"kind": "env", "group": "target", "steps": ENV_STEPS, **TARGET, **again})
    robots = ROBOTS[:3] if quick else ROBOTS
    for r in robots:
        for policy in ("classic-km", "null-km"):
            specs.append(
                {
                    "kind": "episode",
                    "group": "robots",
                    "policy": policy,
                    "map": "warehouse_large",
                    "robots": r,
                    "tasks": TASKS_PER_ROBOT * r,
                    "window_h": 4.0,
                }
            )
    for name in MAP_SIZES[:2] if quick else MAP_SIZES:
        for policy in ("classic-km", "null-km"):
            specs.append(
                {
                    "kind": "episode",
                    "group": "maps",
                    "policy": policy,
                    "map": name,
                    "robots": MAP_ROBOTS,
                    "tasks": TASKS_PER_ROBOT * MAP_ROBOTS,
                    "window_h": 4.0,
                }
            )
    for spec in specs:
        spec["key"] = json.dumps({k: v for k, v in spec.items() if k != "key"}, sort_keys=True)
    return specs


def run_child(spec: dict[str, Any], cache: Path) -> dict[str, Any]:
    """One measurement in a fresh process (a table: built cold, then loaded by a second one)."""
    spec = dict(spec)
    if spec["kind"] == "table":
        with tempfile.TemporaryDirectory(dir=cache) as empty:
            spec["cache"] = empty
            cold, warm = _child(spec), _child(spec)
        assert not cold["from_cache"] and warm["from_cache"]
        return {
            **cold,
            "cold_s": cold["table_s"],
            "warm_s": warm["table_s"],
            "peak_rss_mb": max(cold["peak_rss_mb"], warm["peak_rss_mb"]),
        }
    spec.setdefault("cache", str(cache / "shared"))
    return _child(spec)


def _child(spec: dict[str, Any]) -> dict[str, Any]:
    return measure_in_child("benchmarks.perf.scale", spec)


def measure_in_child(module: str, spec: dict[str, Any]) -> dict[str, Any]:
    """``python -m MODULE --child SPEC`` in a fresh process (its peak memory is its own): the
    JSON object it prints last. A failure raises with the spec's key and the child's stderr."""
    done = subprocess.run(
        [sys.executable, "-m", module, "--child", json.dumps(spec)],
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        raise RuntimeError(f"measurement {spec['key']} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def growth_rate(x: list[float], ms_per_step: list[float]) -> float:
    """Least-squares slope of log(ms a step) on log(x): time a step grows as x ** slope."""
    if len(x) < 2:
        return float("nan")
    slope, _ = np.polyfit(np.log(x), np.log(ms_per_step), 1)
    return float(slope)


def report(rows: list[dict[str, Any]]) -> str:
    """The markdown report of finished measurements."""
    lines = ["# Real-scale speed and memory (benchmarks.perf.scale)", ""]
    tables = [r for r in rows if r["kind"] == "table"]
    if tables:
        lines += [
            "| distance table | targets | nodes | storage | build s (cold) | load s (cached) "
            "| peak RSS MB |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in tables:
            form = "compact uint16" if r["compact"] else ("lazy" if r["lazy"] else "float32")
            lines.append(
                f"| {r['map']} | {r['targets']} | {r['nodes']} | {form} | "
                f"{r['cold_s']:.1f} | {r['warm_s']:.1f} | {r['peak_rss_mb']:.0f} |"
            )
        lines.append("")
    target = [r for r in rows if r.get("group") == "target"]
    if target:
        lines += [
            f"Target: {TARGET['map']}, {TARGET['robots']} robots, {TARGET['tasks']} tasks "
            f"over {TARGET['window_h']:g} h.",
            "",
            "| what | steps | steps/s | round ms (median / p95) | delivered | peak RSS MB |",
            "|---|---|---|---|---|---|",
        ]
        runs: dict[str, list[dict[str, Any]]] = {}
        for r in target:  # the repeats of one measurement together, in plan order
            runs.setdefault(r.get("policy", "gymnasium env, random valid actions"), []).append(r)
        for what, mine in runs.items():
            rounds = (
                f"{spread([r['round_ms_median'] for r in mine], '.1f')} / "
                f"{spread([r['round_ms_p95'] for r in mine], '.1f')}"
                if "round_ms_median" in mine[0]
                else ""
            )
            delivered = (
                f"{min(r['delivered'] for r in mine)} / {mine[0]['tasks']}"
                if "delivered" in mine[0]
                else ""
            )
            lines.append(
                f"| {what} | {mine[0]['steps']} | {spread([r['steps_per_s'] for r in mine])} | "
                f"{rounds} | {delivered} | {max(r['peak_rss_mb'] for r in mine):.0f} |"
            )
        lines.append("")
        if any(len(mine) > 1 for mine in runs.values()):
            lines += ["Repeated measurements: median (min-max, runs); delivered: the fewest.", ""]
    for group, axis in (("robots", "robots"), ("maps", "nodes")):
        part = [r for r in rows if r.get("group") == group]
        if not part:
            continue
        lines += [
            f"Scaling against {axis}:",
            "",
            "| map | nodes | robots | tasks | policy | steps/s | ms a step | peak RSS MB |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in sorted(part, key=lambda r: (r["policy"], r[axis])):
            lines.append(
                f"| {r['map']} | {r['nodes']} | {r['robots']} | {r['tasks']} | "
                f"{r['policy']} | {r['steps_per_s']:.0f} | "
                f"{1e3 / r['steps_per_s']:.2f} | {r['peak_rss_mb']:.0f} |"
            )
        for policy in sorted({r["policy"] for r in part}):
            mine = sorted((r for r in part if r["policy"] == policy), key=lambda r: r[axis])
            rate = growth_rate([r[axis] for r in mine], [1e3 / r["steps_per_s"] for r in mine])
            lines.append(f"\n{policy}: time a step grows as {axis}^{rate:.2f}.")
        lines.append("")
    return "\n".join(lines)


def spread(values: list[float], form: str = ".0f") -> str:
    """``median (min-max, n)`` of repeated measurements; the value alone for one."""
    if len(values) == 1:
        return format(values[0], form)
    low, mid, high = min(values), float(np.median(values)), max(values)
    return f"{mid:{form}} ({low:{form}}-{high:{form}}, {len(values)})"


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    from benchmarks.plots import pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for group, axis, ax in (("robots", "robots", axes[0]), ("maps", "nodes", axes[1])):
        part = [r for r in rows if r.get("group") == group]
        for policy in sorted({r["policy"] for r in part}):
            mine = sorted((r for r in part if r["policy"] == policy), key=lambda r: r[axis])
            ax.loglog([r[axis] for r in mine], [r["steps_per_s"] for r in mine], "o-", label=policy)
        ax.set_xlabel(axis + (" (warehouse_large)" if group == "robots" else " (200 robots)"))
        ax.set_ylabel("decision steps / s")
        ax.grid(True, which="both", alpha=0.3)
        ax.xaxis.set_minor_formatter(plt.NullFormatter())  # minor labels overlapped on nodes
        ax.legend()
    part = sorted((r for r in rows if r.get("group") == "robots"), key=lambda r: r["robots"])
    for policy in sorted({r["policy"] for r in part}):
        mine = [r for r in part if r["policy"] == policy]
        axes[2].plot(
            [r["robots"] for r in mine], [r["peak_rss_mb"] / 1024 for r in mine], "o-", label=policy
        )
    axes[2].set_xlabel("robots (warehouse_large)")
    axes[2].set_ylabel("peak memory GB")
    axes[2].set_ylim(0, max(1.0, max((r["peak_rss_mb"] for r in part), default=0) / 1024 * 1.3))
    axes[2].grid(True, alpha=0.3)
    axes[2].legend(loc="lower right")
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/perf_scale"),
        help="folder of results.jsonl, report.md and scaling.png",
    )
    parser.add_argument(
        "--quick", action="store_true", help="fewer scaling points (robots up to 200, two maps)"
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=1,
        metavar="N",
        help="measure the target's episodes and env N times, in turn (the report gives the "
        "median and range; default 1)",
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1; got {args.repeats}")
    if args.child:
        spec = json.loads(args.child)
        print(json.dumps(CHILDREN[spec["kind"]](spec)))
        return
    from tqdm.auto import tqdm

    args.out.mkdir(parents=True, exist_ok=True)
    results = args.out / "results.jsonl"
    rows = (
        [json.loads(line) for line in results.read_text().splitlines()] if results.exists() else []
    )
    done = {r["key"] for r in rows}
    todo = [s for s in plan(args.quick, args.repeats) if s["key"] not in done]
    with tempfile.TemporaryDirectory() as tmp:
        for spec in tqdm(todo, desc="perf_scale", unit="run"):
            row = {**spec, **run_child(spec, Path(tmp))}
            rows.append(row)
            with results.open("a") as handle:
                handle.write(json.dumps(row) + "\n")
    text = report(rows)
    (args.out / "report.md").write_text(text + "\n")
    plot(rows, args.out / "scaling.png")
    print(text)
    print(f"\nwrote {args.out / 'report.md'} and {args.out / 'scaling.png'}")


if __name__ == "__main__":
    main()
