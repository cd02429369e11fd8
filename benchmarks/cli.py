"""``warehouse-bench``: the command-line entry point of the package.

Subcommands (each has ``--help``):

* ``quickstart``: the main job. Trains a predictor on a scenario's past, runs the allocation
  policies on the small preset and prints their metrics side by side, writing
  ``results/quickstart/`` (metrics.json, PNG plots and replay.html).
* ``map-info``: nodes, edges, sectors, stations, storage of a preset or a map file.
* ``simulate``: one policy on one scenario; the metrics (``--record FILE``: its recording).
* ``replay``: one self-contained HTML page that plays recordings side by side.
* ``taskflow``: a synthetic task-flow data set, written as ``.npz`` (or long ``.csv``).
* ``predict``: train and evaluate task-flow predictors on a data set.
* ``render``: a GIF of an episode in the environment.
* ``tables``: the paper's Tables II, III and IV (resumable, local processes or Ray).
* ``leaderboard``: every policy and predictor in the results stores, ranked.

Long runs show progress on a terminal; ``--json`` prints one JSON object and nothing else on
stdout (progress bars are off then).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np

import allocators
from benchmarks.quickstart import (
    QUICKSTART_POLICIES,
    QUICKSTART_PREDICTOR,
    cmd_quickstart,
    print_table,
)
from benchmarks.runs import MAP_FILE_ROBOTS, MAP_FILE_TASKS, run_policy
from warehouse_env.flow.formats import save_csv, save_npz
from warehouse_env.flow.profiles import FLOWS, PROFILES, generate_dataset
from warehouse_env.sim.simulator import SimConfig
from warehouse_env.world.layouts import DEFAULT_LOAD, LOADS, PRESETS, check_load
from warehouse_env.world.roadmap import RoadmapError
from warehouse_env.world.warehouse import Warehouse


def _progress_wanted(args: argparse.Namespace) -> bool:
    return not getattr(args, "json", False) and sys.stderr.isatty()


def _print_json(payload: dict[str, Any]) -> None:
    print(json.dumps(payload, indent=2, sort_keys=False))


def _load_warehouse(args: argparse.Namespace, progress: bool) -> Warehouse:
    if args.map:
        return Warehouse.from_file(
            args.map, sectors=args.sectors, connectivity=args.connectivity, progress=progress
        )
    if args.sectors is not None:
        raise SystemExit("--sectors applies to --map files; presets have their own sector count")
    return Warehouse.from_preset(args.preset, progress=progress)


# ---------------------------------------------------------------------- map-info
def cmd_map_info(args: argparse.Namespace) -> int:
    warehouse = _load_warehouse(args, _progress_wanted(args))
    info: dict[str, Any] = {"name": warehouse.name, **warehouse.roadmap.counts()}
    graph = warehouse.sectors
    info.update(
        {
            "sector_sizes": graph.size.tolist(),
            "sector_centres": graph.centre.tolist(),
            "adjacency_sigma_m": graph.sigma,
            "adjacency_epsilon": graph.epsilon,
            "adjacency_edges": int((graph.adjacency > 0).sum()),
            "hyperedges": graph.num_hyperedges,
            "relation_pairs": {
                name: int(graph.relations[k].sum() // 2)
                for k, name in enumerate(graph.relation_names)
            },
            "source": warehouse.roadmap.source,
        }
    )
    if args.preset and not args.map:
        spec = PRESETS[args.preset]
        info["paper_table_1"] = {
            "nodes": spec.paper_nodes,
            "edges": spec.paper_edges,
            "sectors": spec.sectors,
        }
    if args.json:
        _print_json(info)
    else:
        for key, value in info.items():
            print(f"{key:>20}: {value}")
    return 0


# ---------------------------------------------------------------------- simulate
def parse_options(pairs: list[str] | None) -> dict[str, Any]:
    """``["rematch=true", "age_weight=0.5"]`` -> ``{"rematch": True, "age_weight": 0.5}``."""
    out: dict[str, Any] = {}
    for pair in pairs or []:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--option expects KEY=VALUE; got {pair!r}")
        lowered = text.strip().lower()
        value: Any
        if lowered in ("true", "yes", "on"):
            value = True
        elif lowered in ("false", "no", "off"):
            value = False
        elif lowered in ("none", "null"):
            value = None
        else:
            try:
                value = int(text)
            except ValueError:
                try:
                    value = float(text)
                except ValueError:
                    value = text
        out[key.strip().replace("-", "_")] = value
    return out


def cmd_simulate(args: argparse.Namespace) -> int:
    check_load(args.load)
    result = run_policy(
        None if args.map else args.preset,
        args.policy,
        args.seed,
        run=args.run,
        robots=args.robots,
        tasks=args.tasks,
        window_h=args.window_h,
        load=args.load,
        options=parse_options(args.option),
        map_file=args.map,
        sectors=args.sectors,
        connectivity=args.connectivity,
        sim_config=SimConfig(decision_interval_s=args.decision_interval_s),
        progress=_progress_wanted(args),
        max_steps=args.max_steps,
        predictor=args.predictor,
        horizon=args.horizon,
        history_days=args.history_days,
        train_epochs=args.train_epochs,
        flow=args.flow,
        record=args.record,
    )
    if args.json:
        _print_json(result)
    else:
        print_table([result])
    return 0


# ---------------------------------------------------------------------- taskflow
def cmd_taskflow(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    dataset = generate_dataset(args.profile, days=args.days, seed=args.seed, flow=args.flow)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".csv":
        save_csv(dataset, out)
    else:
        save_npz(dataset, out)
    counts = dataset.counts
    summary = {
        "profile": args.profile,
        "flow": args.flow,
        "seed": args.seed,
        "days": args.days,
        "frames": dataset.num_frames,
        "sectors": dataset.num_sectors,
        "interval_s": dataset.interval_s,
        "tasks": int(counts.sum()),
        "mean_per_sector_frame": float(counts.mean()),
        "zero_share": float((counts == 0).mean()),
        "max_per_sector_frame": float(counts.max()),
        "out": str(out),
        "wall_s": time.perf_counter() - start,
    }
    if args.json:
        _print_json(summary)
    else:
        for key, value in summary.items():
            print(f"{key:>22}: {value}")
    return 0


# ---------------------------------------------------------------------- render
def cmd_render(args: argparse.Namespace) -> int:
    from tqdm.auto import tqdm

    from warehouse_env.envs import PreScheduleEnv
    from warehouse_env.envs.viewer import save_animation

    if not str(args.out).lower().endswith(".gif"):
        raise ValueError(f"--out must name a .gif file; got {args.out!r}")
    window_s = None if args.window_h is None else args.window_h * 3600.0
    warehouse = None
    if args.map:
        warehouse = Warehouse.from_file(
            args.map, sectors=args.sectors, connectivity=args.connectivity
        )
    if warehouse is not None and window_s is None:  # a named load: measured once, as simulate
        from benchmarks.studies.load_calibration import map_calibration

        robots, tasks = args.robots or MAP_FILE_ROBOTS, args.tasks or MAP_FILE_TASKS
        window_s = map_calibration(warehouse, robots, tasks).window_s(check_load(args.load))
    env = PreScheduleEnv(
        preset=args.preset,
        map_file=args.map,
        sectors=args.sectors,
        robots=args.robots,
        tasks=args.tasks,
        arrival_window_s=window_s,
        load=check_load(args.load),
        max_open_tasks=args.max_open_tasks,
        render_mode="rgb_array",
        warehouse=warehouse,
    )
    policy = cast(Callable[[dict[str, np.ndarray]], np.ndarray], allocators.make(args.policy))
    obs, _ = env.reset(options={"scenario_seed": args.seed})
    frames = [env.render()]
    for step in tqdm(range(args.steps), disable=not _progress_wanted(args), desc="render"):
        obs, _, terminated, _, _ = env.step(policy(obs))
        if (step + 1) % args.every == 0:
            frames.append(env.render())
        if terminated:
            break
    path = save_animation([f for f in frames if f is not None], args.out, fps=args.fps)
    summary = {
        "out": str(path),
        "frames": len(frames),
        "steps": step + 1,
        "policy": args.policy,
        "arrival_window_s": env.core.scenario_config.arrival_window_s,
    }
    if args.json:
        _print_json(summary)
    else:
        print(f"wrote {len(frames)} frames ({step + 1} steps of {args.policy}) to {path}")
    return 0


# ---------------------------------------------------------------------- parser
def _add_map_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default="small",
        help="generated layout (default small)",
    )
    parser.add_argument(
        "--map",
        metavar="FILE",
        help="an octile .map file, a roadmap .json, or a bundled map by name "
        "(warehouse_small, warehouse_large)",
    )
    parser.add_argument(
        "--sectors",
        type=int,
        metavar="K",
        help="number of sectors for --map (default about sqrt(storage/10))",
    )
    parser.add_argument(
        "--connectivity", type=int, choices=(4, 8), default=4, help="grid moves for --map files"
    )


def _add_load_arg(parser: argparse.ArgumentParser) -> None:
    names = ", ".join(f"{k} (~{100 * v:.0f}%%)" for k, v in LOADS.items())  # %% for argparse
    parser.add_argument(
        "--load",
        default=DEFAULT_LOAD,
        metavar="NAME",
        help=f"the preset's load, named by classic-km's utilisation: {names}; "
        f"default {DEFAULT_LOAD}",
    )


def add_flow_arg(parser: argparse.ArgumentParser) -> None:
    """``--flow``: the task flow behind scenarios and synthetic profiles."""
    parser.add_argument(
        "--flow",
        choices=FLOWS,
        default="wave",
        help="task flow: wave (the default: orders released by the WMS in paced waves) or "
        "poisson (the legacy non-homogeneous Poisson flow, to reproduce earlier results)",
    )


def build_parser(with_predict: bool = True) -> argparse.ArgumentParser:
    """The ``warehouse-bench`` parser.

    Args:
        with_predict: Build the full ``predict`` subcommand, which imports torch (about 3 s);
            without it, ``predict`` is only listed, for the commands that never need torch.
    """
    parser = argparse.ArgumentParser(
        prog="warehouse-bench",
        description="Pre-scheduling robotic-warehouse benchmarks: maps, task flow, simulation.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    quick = sub.add_parser(
        "quickstart",
        help="the main job: compare the allocation policies on the small preset",
        description=(
            "Generates the task history of a scenario of the small preset (moderate load), "
            "trains a predictor on it briefly, runs greedy, classic-km, null-km (the control: "
            "the same matcher with no forecast), hybrid-km (with that predictor), oracle-km and "
            "clairvoyant-km (the bounds) on the scenario and prints their metrics side by side; "
            "writes metrics.json, metrics.png, map.png and forecast.png to --out."
        ),
    )
    quick.add_argument("--preset", choices=sorted(PRESETS), default="small")
    quick.add_argument("--seed", type=int, default=0)
    _add_load_arg(quick)
    quick.add_argument(
        "--policies",
        nargs="+",
        default=list(QUICKSTART_POLICIES),
        metavar="NAME",
        help=f"policies to compare (default: {' '.join(QUICKSTART_POLICIES)})",
    )
    quick.add_argument(
        "--predictor",
        default=QUICKSTART_PREDICTOR,
        metavar="NAME_OR_CHECKPOINT",
        help=f"predictor of hybrid-km, trained on the scenario's past (default "
        f"{QUICKSTART_PREDICTOR}), or a saved checkpoint",
    )
    quick.add_argument(
        "--train-epochs", type=int, default=2, help="epochs of a learned predictor (default 2)"
    )
    quick.add_argument(
        "--history-days", type=float, default=7.0, help="days of past task flow to train on"
    )
    quick.add_argument("--horizon", type=int, default=10, help="prediction horizon, frames")
    quick.add_argument("--out", default="results/quickstart", help="output folder")
    quick.add_argument("--json", action="store_true", help="print one JSON object only")
    quick.set_defaults(func=cmd_quickstart)

    info = sub.add_parser(
        "map-info",
        help="counts of a preset or map file",
        description="Prints nodes, edges, sectors, stations, storage and the G_H summary.",
    )
    _add_map_args(info)
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=cmd_map_info)

    simulate = sub.add_parser(
        "simulate",
        help="run one policy on one scenario",
        description=(
            "Simulates one episode and prints its metrics (ERR, MPT, MTR, throughput, ...). "
            "Presets use their calibrated fleet, tasks and load unless overridden; map files "
            f"default to {MAP_FILE_ROBOTS} robots and {MAP_FILE_TASKS} tasks, published over "
            "the --load's window calibrated for that map, fleet and task count (one classic-km "
            "episode measures it the first time; it is cached) unless --window-h is given."
        ),
    )
    _add_map_args(simulate)
    simulate.add_argument(
        "--policy",
        default="classic-km",
        help=f"one of {allocators.available()}, or a trained agent: ppo:MODEL.zip, "
        "residual-ppo:MODEL.zip or maskable-ppo:MODEL.zip",
    )
    simulate.add_argument("--seed", type=int, default=0, help="scenario seed (tasks, flow)")
    simulate.add_argument("--run", type=int, default=0, help="run index (robot starts)")
    simulate.add_argument("--robots", type=int)
    simulate.add_argument("--tasks", type=int)
    simulate.add_argument(
        "--window-h",
        type=float,
        help="hours over which the tasks are published (overrides --load)",
    )
    _add_load_arg(simulate)
    add_flow_arg(simulate)
    simulate.add_argument(
        "--option",
        action="append",
        metavar="KEY=VALUE",
        help="a policy option, repeatable: e.g. --option rematch=true --option age_weight=0.5 "
        "for classic-km, --option hold_s=300 for hybrid-km",
    )
    simulate.add_argument(
        "--predictor",
        metavar="NAME_OR_CHECKPOINT",
        help="hybrid-km: a predictor name (fitted on the scenario's past first) or a checkpoint",
    )
    simulate.add_argument(
        "--horizon",
        type=int,
        default=10,
        help="hybrid-km/oracle-km: forecast horizon; clairvoyant-km: lookahead (frames)",
    )
    simulate.add_argument(
        "--history-days", type=float, default=7.0, help="days of past task flow to fit on"
    )
    simulate.add_argument(
        "--train-epochs", type=int, default=2, help="epochs for learned predictors"
    )
    simulate.add_argument("--decision-interval-s", type=float, default=5.0)
    simulate.add_argument(
        "--max-steps",
        type=int,
        help="trained agents (ppo:, residual-ppo:, maskable-ppo:) only: cut the episode after "
        "this many steps",
    )
    simulate.add_argument(
        "--record", metavar="FILE", help="write the episode's recording (for 'replay') to FILE"
    )
    simulate.add_argument("--json", action="store_true", help="print one JSON object")
    simulate.set_defaults(func=cmd_simulate)

    if with_predict:
        from benchmarks.predict import add_predict_parser

        add_predict_parser(sub)
    else:
        sub.add_parser("predict", help="train and evaluate task-flow predictors on a data set")

    from benchmarks.tables.command import add_tables_parser
    from benchmarks.tables.leaderboard import add_leaderboard_parser

    add_tables_parser(sub)
    add_leaderboard_parser(sub)
    from benchmarks.cache import add_cache_parser
    from benchmarks.replay.command import add_replay_parser

    add_replay_parser(sub)
    add_cache_parser(sub)

    render = sub.add_parser(
        "render",
        help="write a GIF of an episode",
        description=(
            "Plays a policy in the environment and writes the rendered frames (map, sectors "
            "shaded by open tasks, robots by state) as an animated GIF."
        ),
    )
    _add_map_args(render)
    render.add_argument("--policy", default="classic-km", help=f"one of {allocators.available()}")
    render.add_argument("--seed", type=int, default=0, help="scenario seed")
    render.add_argument("--steps", type=int, default=200, help="decision steps to play")
    render.add_argument("--every", type=int, default=2, help="keep one frame every N steps")
    render.add_argument("--fps", type=int, default=8)
    render.add_argument("--robots", type=int)
    render.add_argument("--tasks", type=int)
    render.add_argument("--window-h", type=float)
    _add_load_arg(render)
    render.add_argument("--max-open-tasks", type=int, default=256)
    render.add_argument("--out", required=True, metavar="FILE.gif")
    render.add_argument("--json", action="store_true", help="print one JSON object")
    render.set_defaults(func=cmd_render)

    flow = sub.add_parser(
        "taskflow",
        help="generate a synthetic task-flow data set",
        description=(
            "Writes a synthetic stand-in for the paper's factory data sets (counts per sector and "
            "30 s frame) as .npz, or as long CSV when --out ends in .csv."
        ),
    )
    flow.add_argument("--profile", choices=sorted(PROFILES), required=True)
    flow.add_argument("--days", type=float, default=60.0)
    flow.add_argument("--seed", type=int, default=0)
    add_flow_arg(flow)
    flow.add_argument("--out", required=True, metavar="FILE.npz")
    flow.add_argument("--json", action="store_true", help="print one JSON object")
    flow.set_defaults(func=cmd_taskflow)
    return parser


def main(argv: list[str] | None = None) -> int:
    words = sys.argv[1:] if argv is None else argv
    command = next((w for w in words if not w.startswith("-")), None)
    parser = build_parser(with_predict=command == "predict")
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (RoadmapError, ValueError, FileNotFoundError) as exc:
        print(f"warehouse-bench {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
