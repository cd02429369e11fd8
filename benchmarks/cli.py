"""``warehouse-bench``: the command-line entry point of the package.

Subcommands (each has ``--help``; each lives in its own module, beside what it runs):

* ``quickstart`` (:mod:`benchmarks.quickstart`): the main job. Trains a predictor on a
  scenario's past, runs the allocation policies on the small preset and prints their metrics
  side by side, writing ``results/quickstart/`` (metrics.json, PNG plots and replay.html).
* ``map-info`` (:mod:`benchmarks.map_info`): nodes, edges, sectors, stations, storage of a
  preset or a map file.
* ``simulate`` (:mod:`benchmarks.simulate`): one policy on one scenario; the metrics
  (``--record FILE``: its recording).
* ``replay`` (:mod:`benchmarks.replay.command`): one self-contained HTML page that plays
  recordings side by side.
* ``taskflow`` (:mod:`benchmarks.taskflow`): a synthetic task-flow data set, written as
  ``.npz`` (or long ``.csv``).
* ``predict`` (:mod:`benchmarks.predict`): train and evaluate task-flow predictors on a data set.
* ``render`` (:mod:`benchmarks.render`): a GIF of an episode in the environment.
* ``tables`` (:mod:`benchmarks.tables.command`): the paper's Tables II-IV and the foresight
  Tables V-VI (resumable, local processes or Ray).
* ``leaderboard`` (:mod:`benchmarks.tables.leaderboard`): every policy and predictor in the
  results stores, ranked.
* ``report`` (:mod:`benchmarks.tables.report`): the results page, generated from results stores.
* ``cache`` (:mod:`benchmarks.cache`): what the distance-table cache holds.

Long runs show progress on a terminal; ``--json`` prints one JSON object and nothing else on
stdout (progress bars are off then).
"""

from __future__ import annotations

import argparse
import sys

from benchmarks.cache import add_cache_parser
from benchmarks.map_info import add_map_info_parser
from benchmarks.quickstart import add_quickstart_parser
from benchmarks.render import add_render_parser
from benchmarks.replay.command import add_replay_parser
from benchmarks.simulate import add_simulate_parser
from benchmarks.tables.command import add_tables_parser
from benchmarks.tables.leaderboard import add_leaderboard_parser
from benchmarks.tables.report import add_report_parser
from benchmarks.taskflow import add_taskflow_parser
from warehouse_env.world.roadmap import RoadmapError

__all__ = ["build_parser", "main"]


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

    add_quickstart_parser(sub)
    add_map_info_parser(sub)
    add_simulate_parser(sub)
    if with_predict:
        from benchmarks.predict import add_predict_parser

        add_predict_parser(sub)
    else:
        sub.add_parser("predict", help="train and evaluate task-flow predictors on a data set")

    add_tables_parser(sub)
    add_leaderboard_parser(sub)
    add_report_parser(sub)

    add_replay_parser(sub)
    add_cache_parser(sub)

    add_render_parser(sub)
    add_taskflow_parser(sub)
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
