"""``warehouse-bench simulate``: one policy on one scenario, and its metrics."""

from __future__ import annotations

import argparse
from typing import Any

import allocators
from benchmarks.cli_args import (
    TRAIN_LOSSES,
    add_flow_arg,
    add_load_arg,
    add_map_args,
    add_traffic_arg,
    parse_options,
    positive_int,
    print_json,
    progress_wanted,
)
from benchmarks.plugins import RL_PREFIXES
from benchmarks.quickstart import print_table
from benchmarks.runs import MAP_FILE_ROBOTS, MAP_FILE_TASKS, run_policy
from warehouse_env.sim.simulator import SimConfig
from warehouse_env.world.layouts import check_load

__all__ = ["add_simulate_parser", "cmd_simulate", "parse_options"]


def add_simulate_parser(sub: Any) -> None:
    """Adds the ``simulate`` subcommand."""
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
    add_map_args(simulate)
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
    add_load_arg(simulate)
    add_flow_arg(simulate)
    add_traffic_arg(simulate)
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
        help="hybrid-km: a predictor name (fitted on the scenario's past first) or a checkpoint "
        "(default graph-wavenet)",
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
    simulate.add_argument(
        "--train-loss",
        choices=TRAIN_LOSSES,
        default="mse",
        help="loss of a learned predictor fitted here (default mse: its forecast is a mean, "
        "which pre-scheduling acts on; poisson: the Poisson NLL of the counts, a mean too; mae, "
        "the paper's, forecasts the median)",
    )
    simulate.add_argument("--decision-interval-s", type=float, default=5.0)
    simulate.add_argument(
        "--max-steps",
        type=positive_int,
        help="trained agents (ppo:, residual-ppo:, maskable-ppo:) only: cut the episode after "
        "this many steps",
    )
    simulate.add_argument(
        "--record", metavar="FILE", help="write the episode's recording (for 'replay') to FILE"
    )
    simulate.add_argument("--json", action="store_true", help="print one JSON object")
    simulate.set_defaults(func=cmd_simulate)


def cmd_simulate(args: argparse.Namespace) -> int:
    check_load(args.load)
    if args.max_steps is not None and not args.policy.startswith(RL_PREFIXES):
        raise ValueError(
            f"--max-steps cuts the episodes of trained agents ({', '.join(RL_PREFIXES)}); "
            f"{args.policy} always plays the whole episode"
        )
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
        sim_config=SimConfig(decision_interval_s=args.decision_interval_s, traffic=args.traffic),
        progress=progress_wanted(args),
        max_steps=args.max_steps,
        predictor=args.predictor,
        horizon=args.horizon,
        history_days=args.history_days,
        train_epochs=args.train_epochs,
        train_loss=args.train_loss,
        flow=args.flow,
        record=args.record,
    )
    if args.json:
        print_json(result)
    else:
        print_table([result])
    return 0
