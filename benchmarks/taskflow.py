"""``warehouse-bench taskflow``: a task-flow data set, written as ``.npz`` or ``.csv``.

Two sources: a synthetic profile (``--profile``), the stand-in for one of the paper's factory
data sets, which has no sector adjacency; or a generated layout (``--preset``), whose data set is
the task flow of the days before its episodes with the layout's sector adjacency (Eq. 1), so a
graph model gets a real graph.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from benchmarks.cli_args import add_flow_arg, add_load_arg, non_negative_int, print_json
from warehouse_env.flow.common import FlowName
from warehouse_env.flow.dataset import TaskFlowDataset
from warehouse_env.flow.formats import save_csv, save_npz
from warehouse_env.flow.profiles import PROFILES, generate_dataset
from warehouse_env.world.layouts import DEFAULT_LOAD, PRESETS

__all__ = ["add_taskflow_parser", "cmd_taskflow", "preset_history"]


def add_taskflow_parser(sub: Any) -> None:
    """Adds the ``taskflow`` subcommand."""
    flow = sub.add_parser(
        "taskflow",
        help="generate a task-flow data set (a synthetic profile or a layout's history)",
        description=(
            "Writes a task-flow data set (counts per sector and 30 s frame) as .npz, or as long "
            "CSV when --out ends in .csv (counts only). --profile: a synthetic stand-in for one "
            "of the paper's factory data sets, with no sector adjacency. --preset: a generated "
            "layout's task flow over the days before its episodes, at the preset's lifelong "
            "scale (the week's busiest hour at --load), with the layout's sector adjacency "
            "(Eq. 1) in the .npz."
        ),
    )
    source = flow.add_mutually_exclusive_group(required=True)
    source.add_argument("--profile", choices=sorted(PROFILES))
    source.add_argument("--preset", choices=sorted(PRESETS))
    flow.add_argument("--days", type=float, default=60.0)
    flow.add_argument("--seed", type=non_negative_int, default=0)
    add_flow_arg(flow)
    add_load_arg(flow)
    flow.add_argument(
        "--no-adjacency",
        action="store_true",
        help="write the counts without the sector graph: the control of a study of what the "
        "graph adds (a --profile has none anyway)",
    )
    flow.add_argument("--out", required=True, metavar="FILE.npz")
    flow.add_argument("--json", action="store_true", help="print one JSON object")
    flow.set_defaults(func=cmd_taskflow)


def preset_history(
    preset: str, days: float, seed: int = 0, *, load: str = DEFAULT_LOAD, flow: FlowName = "wave"
) -> TaskFlowDataset:
    """The ``days`` days of task flow before a lifelong episode of ``preset``, with its
    sector adjacency.

    The episode starts on the first midnight that leaves ``days`` days before it, so the history
    is the flow model of the preset scenario of ``seed`` (its merchants, waves and periods) at
    the lifelong scale of :func:`~warehouse_env.sim.scenario.lifelong_scenario`.

    Raises:
        ValueError: ``days`` is not positive, or an unknown preset or load.
    """
    from warehouse_env.sim.scenario import lifelong_scenario

    if not days > 0:  # before the start day is derived from it
        raise ValueError(f"a preset's history needs days > 0; got {days}")
    scenario = lifelong_scenario(
        preset, days=1.0, seed=seed, start_day=math.ceil(days), load=load, flow=flow
    )
    return scenario.history(days)


def cmd_taskflow(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    if args.preset is not None:
        try:
            dataset = preset_history(
                args.preset, args.days, seed=args.seed, load=args.load, flow=args.flow
            )
        except ValueError as error:
            raise SystemExit(f"taskflow: {error}") from None
    else:
        dataset = generate_dataset(args.profile, days=args.days, seed=args.seed, flow=args.flow)
    if args.no_adjacency:
        dataset = replace(dataset, adjacency=None)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".csv":
        save_csv(dataset, out)
    else:
        save_npz(dataset, out)
    counts = dataset.counts
    adjacency = dataset.adjacency
    summary = {
        "profile": args.profile,
        "preset": args.preset,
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
        "adjacency_links": None if adjacency is None else int((adjacency > 0).sum()),
        "out": str(out),
        "wall_s": time.perf_counter() - start,
    }
    if args.json:
        print_json(summary)
    else:
        for key, value in summary.items():
            print(f"{key:>22}: {value}")
    return 0
