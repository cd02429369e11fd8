"""The arguments and output helpers the ``warehouse-bench`` commands share.

Each command lives in a module of its own beside what it runs (``map_info``, ``simulate``,
``taskflow``, ``render``, ``quickstart``, ``predict``, ``cache``, ``tables.command``,
``tables.leaderboard``, ``tables.report``, ``replay.command``); :mod:`benchmarks.cli` puts their
parsers together. What more than one of them needs is here: the map, load and flow arguments,
``--json`` output, and whether to show progress bars.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from warehouse_env.flow.profiles import FLOWS
from warehouse_env.sim.config import TRAFFIC_MODELS
from warehouse_env.world.layouts import DEFAULT_LOAD, LOADS, PRESETS
from warehouse_env.world.warehouse import Warehouse

# The losses a learned predictor fitted by a command can train with: those of
# predictors.train_config.POINT_LOSSES (a test keeps them equal), named here so that a command's
# parser does not import torch.
TRAIN_LOSSES = ("mae", "mse", "poisson")

__all__ = [
    "TRAIN_LOSSES",
    "add_flow_arg",
    "add_load_arg",
    "add_map_args",
    "load_warehouse",
    "non_negative_int",
    "parse_options",
    "positive_int",
    "positive_seconds",
    "print_json",
    "progress_wanted",
]


def _whole_number_at_least(text: str, minimum: int) -> int:
    """``text`` as an int of at least ``minimum``, or the argparse error that says so."""
    try:
        value: int | None = int(text)
    except ValueError:
        value = None
    if value is None or value < minimum:
        raise argparse.ArgumentTypeError(f"expected a whole number >= {minimum}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    return _whole_number_at_least(text, 1)


def non_negative_int(text: str) -> int:
    """An argparse type: a whole number >= 0 (a seed)."""
    return _whole_number_at_least(text, 0)


def positive_seconds(text: str) -> float:
    """An argparse type: finite seconds > 0 (``inf`` and ``nan`` refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


def progress_wanted(args: argparse.Namespace) -> bool:
    """Progress bars only on a terminal, and never with ``--json``."""
    return not getattr(args, "json", False) and sys.stderr.isatty()


def print_json(payload: dict[str, Any]) -> None:
    """The one JSON object a ``--json`` command prints."""
    print(json.dumps(payload, indent=2, sort_keys=False))


def load_warehouse(args: argparse.Namespace, progress: bool) -> Warehouse:
    """The ``--map`` file, or else the ``--preset``."""
    if args.map:
        return Warehouse.from_file(
            args.map, sectors=args.sectors, connectivity=args.connectivity, progress=progress
        )
    if args.sectors is not None:
        raise SystemExit("--sectors applies to --map files; presets have their own sector count")
    return Warehouse.from_preset(args.preset, progress=progress)


def add_map_args(parser: argparse.ArgumentParser) -> None:
    """``--preset``, ``--map``, ``--sectors`` and ``--connectivity``."""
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


def add_load_arg(parser: argparse.ArgumentParser) -> None:
    """``--load``: a preset's load, named by classic-km's utilisation."""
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


def add_traffic_arg(parser: argparse.ArgumentParser) -> None:
    """``--traffic``: the simulator's traffic model."""
    parser.add_argument(
        "--traffic",
        choices=TRAFFIC_MODELS,
        default="none",
        help="traffic model: none (the default: robots pass through each other) or pibt (one "
        "robot per cell, moves planned collision-free by PIBT; blocked_share says what "
        "waiting for each other cost)",
    )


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
