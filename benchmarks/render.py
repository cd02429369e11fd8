"""``warehouse-bench render``: a GIF of a policy playing an episode in the environment."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any, cast

import numpy as np

import allocators
from benchmarks.cli_args import (
    add_load_arg,
    add_map_args,
    add_traffic_arg,
    positive_int,
    print_json,
    progress_wanted,
)
from benchmarks.runs import MAP_FILE_ROBOTS, MAP_FILE_TASKS
from warehouse_env.world.layouts import check_load
from warehouse_env.world.warehouse import Warehouse

__all__ = ["add_render_parser", "cmd_render"]


def add_render_parser(sub: Any) -> None:
    """Adds the ``render`` subcommand."""
    render = sub.add_parser(
        "render",
        help="write a GIF of an episode",
        description=(
            "Plays a policy in the environment and writes the rendered frames (map, sectors "
            "shaded by open tasks, robots by state) as an animated GIF."
        ),
    )
    add_map_args(render)
    render.add_argument("--policy", default="classic-km", help=f"one of {allocators.available()}")
    render.add_argument("--seed", type=int, default=0, help="scenario seed")
    render.add_argument("--steps", type=positive_int, default=200, help="decision steps to play")
    render.add_argument("--every", type=positive_int, default=2, help="one frame every N steps")
    render.add_argument("--fps", type=positive_int, default=8)
    render.add_argument("--robots", type=int)
    render.add_argument("--tasks", type=int)
    render.add_argument("--window-h", type=float)
    add_load_arg(render)
    add_traffic_arg(render)
    render.add_argument("--max-open-tasks", type=positive_int, default=256)
    render.add_argument("--out", required=True, metavar="FILE.gif")
    render.add_argument("--json", action="store_true", help="print one JSON object")
    render.set_defaults(func=cmd_render)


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
        traffic=args.traffic,
    )
    policy = cast(Callable[[dict[str, np.ndarray]], np.ndarray], allocators.make(args.policy))
    obs, _ = env.reset(options={"scenario_seed": args.seed})
    frames = [env.render()]
    for step in tqdm(range(args.steps), disable=not progress_wanted(args), desc="render"):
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
        print_json(summary)
    else:
        print(f"wrote {len(frames)} frames ({step + 1} steps of {args.policy}) to {path}")
    return 0
