"""``warehouse-bench taskflow``: a synthetic task-flow data set, written as ``.npz`` or ``.csv``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from benchmarks.cli_args import add_flow_arg, print_json
from warehouse_env.flow.formats import save_csv, save_npz
from warehouse_env.flow.profiles import PROFILES, generate_dataset

__all__ = ["add_taskflow_parser", "cmd_taskflow"]


def add_taskflow_parser(sub: Any) -> None:
    """Adds the ``taskflow`` subcommand."""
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
        print_json(summary)
    else:
        for key, value in summary.items():
            print(f"{key:>22}: {value}")
    return 0
