"""``warehouse-bench tables``: the paper's Tables II-IV and the foresight Tables V-VI, resumable.

* **Table II** (prediction): every predictor of ``--predictors`` (default: TDTGCN and every
  learned backbone registered, each also behind the Gaussian-kernel embedding, with the
  statistical baselines as reference rows) on ``synthetic-tg``, ``synthetic-ja`` and
  ``synthetic-bb``; MAE, RMSE and WMAPE at horizons 3, 5, 10 and 15 on each test part.
* **Table III** (large-scale validation, at ``--load``, moderate by default): maps small, middle
  and large (``--maps`` may add competition maps, e.g. ``warehouse_large``: 100 robots at the
  load's window calibrated for the map, :func:`benchmarks.studies.load_calibration.map_fleet`);
  classic-km (the paper's classic: idle robots, no re-matching, no age term) and null-km (the
  control: Hybrid-KM's matcher with no forecast) against hybrid-km (its predictor trained on the
  scenario's own past) at horizons 5, 10 and 15, with greedy and the bounds oracle-km and
  clairvoyant-km as reference rows; ERR, ERR (pickup), MPT and MTR as the mean and 95 %
  interval over scenarios.
* **Table IV** (lifelong): days of task flow on one map (daily and weekly periods; the busiest
  hour at the saturated load; the scenario seed is ``--first-seed``) with greedy, classic-km,
  null-km, dwell-km, hybrid-km and the bounds.
* **Table V** (headroom sweep, :mod:`benchmarks.tables.headroom`): MPT and ERR (pickup) reduction
  against null-km of dwell-km, oracle-km, clairvoyant-km and hybrid-km (historical-average and
  the learned predictor), and the MPT reduction against dwell-km, at each load (classic-km about
  60, 75, 90 and 95 % busy) on each map, with a plot.
* **Table VI** (Hybrid-KM ablation, :mod:`benchmarks.tables.ablation`): the paper's first
  version, each change of the redesign alone and the redesign without each, and the default
  Hybrid-KM (dwell-km's floor), each against null-km and dwell-km on the same scenarios.

Tables III and IV end with the paired MPT reductions against null-km and against dwell-km.

Every finished cell goes at once into ``OUT/results.jsonl`` (:mod:`benchmarks.tables.store`); a
rerun skips it, so an interrupted sweep resumes where it stopped; ``--render-only`` writes the
tables from the stored cells alone (a long sweep's so far) and runs none; ``--status`` writes
nothing under ``--out`` and lists the cells a rerun would run, a Table II fit's progress from its
last checkpoint (:mod:`benchmarks.tables.status`). Each table is written
as Markdown (laid out like the paper's, best bold, second underlined), CSV and JSON, with PNG plots:
``table3_horizon.png`` (ERR and MPT against horizon per map), ``table5_headroom.png``,
``table2_flow_<data set>.png`` (predicted against true flow), ``maps.png`` (the maps); with
TDTGCN's ablation variants among Table II's predictors, ``table2_ablation.md`` (each variant
paired with the full model seed by seed, :mod:`benchmarks.tables.table2_ablation`).

``--backend local`` runs cells on a process pool of ``--workers``; ``--backend ray`` submits the
same cells as Ray tasks (to the cluster at ``RAY_ADDRESS`` when set, a local Ray otherwise; the
output folder must then be on a file system every node sees, for the predictor checkpoints).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.cli_args import TRAIN_LOSSES, add_traffic_arg, positive_int, positive_seconds
from benchmarks.tables.ablation import render_table6
from benchmarks.tables.cells import prepare_maps
from benchmarks.tables.headroom import plot_table5, render_table5
from benchmarks.tables.plans import (
    BUILTIN_POLICIES,
    SCALES,
    TABLE3_HORIZONS,
    TABLES,
    Scale,
    plan_sweeps,
)
from benchmarks.tables.render import (
    POLICY_NOTE,
    PROFILES,
    render_table3,
    render_table4,
    rows_of,
    table_records,
    write_table,
)
from benchmarks.tables.status import sweep_status
from benchmarks.tables.store import ResultsStore, cell_key
from benchmarks.tables.sweep import pending_cells, run_cells
from benchmarks.tables.table2_files import write_table2_files
from warehouse_env.flow.common import FLOWS
from warehouse_env.world.layouts import LOADS

__all__ = ["add_tables_parser", "run_tables"]


def add_tables_parser(sub: Any) -> None:
    """Adds the ``tables`` subcommand to the ``warehouse-bench`` parser."""
    loads = ", ".join(f"{k} (~{100 * v:.0f}%%)" for k, v in LOADS.items())  # %% for argparse
    parser = sub.add_parser(
        "tables",
        help="regenerate the paper's Tables II-IV and the foresight Tables V-VI (resumable)",
        description=(
            "Regenerates the paper's Tables II (prediction), III (classic against "
            "prediction-enhanced allocation on three maps, at the moderate load), IV (lifelong), "
            "and Tables V (the headroom sweep: foresight's gain against null-km at every load) "
            "and VI (the Hybrid-KM ablation), as Markdown, CSV, JSON and PNG plots under --out, "
            "appending every finished cell to OUT/results.jsonl."
        ),
        epilog=(
            "Cells already in OUT/results.jsonl are skipped: rerun the same command to resume. "
            "Smoke scale: 10-day data sets and 1 epoch (Table II), 2 scenarios x 1 run per map "
            "(Tables III, V, VI), 2 days (Table IV); paper scale: 60 days / 20 epochs, 5 x 5, "
            "7 days."
        ),
    )
    parser.add_argument(
        "--table",
        nargs="+",
        choices=(*TABLES, "all"),
        default=["all"],
        help="tables to make (default all: 2 3 4 5 6)",
    )
    parser.add_argument("--scale", choices=sorted(SCALES), default="smoke")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=min(2, os.cpu_count() or 1),
        help="parallel processes",
    )
    parser.add_argument("--out", default="results/tables", help="output folder and its store")
    parser.add_argument(
        "--predictors",
        nargs="+",
        metavar="NAME",
        help="Table II rows (default: baselines, every backbone plain and +embed, tdtgcn); "
        "module:callable names are plug-ins",
    )
    parser.add_argument(
        "--predictor",
        default="graph-wavenet",
        help="hybrid-km's predictor in Tables III-V (default graph-wavenet, trained with "
        "--train-loss; Table V adds "
        "historical-average)",
    )
    parser.add_argument(
        "--ablation-predictor",
        default="historical-average",
        help="hybrid-km's predictor in Table VI (default historical-average: no training)",
    )
    parser.add_argument(
        "--policies",
        nargs="*",
        default=[],
        metavar="NAME",
        help="extra policies for Tables III/IV: registered names, ppo:MODEL.zip, module:callable",
    )
    parser.add_argument(
        "--maps",
        nargs="+",
        type=map_choice,
        metavar="MAP",
        help="maps of Tables III, V, VI (default small middle large): presets, and competition "
        "maps by name (warehouse_small, warehouse_large) or a .map file, each with 100 robots "
        "and its tables' task count at the load's calibrated window "
        "(benchmarks.studies.load_calibration)",
    )
    parser.add_argument(
        "--load", metavar="NAME", help=f"the load of Tables III and VI: {loads}; default moderate"
    )
    parser.add_argument("--loads", nargs="+", metavar="NAME", help="the loads of Table V")
    parser.add_argument(
        "--map-robots",
        type=int,
        metavar="N",
        help="fleet of the map files in --maps (default 100), with their tasks in proportion "
        "(the same load); presets keep theirs",
    )
    parser.add_argument("--scenarios", type=int, help="override the scale's scenarios per map")
    parser.add_argument("--runs", type=int, help="override the scale's runs per scenario")
    parser.add_argument(
        "--first-seed",
        type=int,
        help="first scenario seed of Tables III, V, VI (default 0): e.g. seeds held out from "
        "tuning",
    )
    parser.add_argument("--horizons", type=int, nargs="+", help="Table III horizons, frames")
    parser.add_argument(
        "--train-loss",
        choices=TRAIN_LOSSES,
        help="loss of the hybrid-km predictor trained on each scenario's past (default mse: the "
        "mean, which pre-scheduling acts on; poisson, the Poisson NLL of the counts, a mean too; "
        "mae, the paper's, fits the median; Table II keeps mae)",
    )
    parser.add_argument(
        "--flow",
        choices=FLOWS,
        help="task flow of every scenario and synthetic data set: wave (the default: orders "
        "released by the WMS in paced waves) or poisson (the legacy flow of earlier results)",
    )
    add_traffic_arg(parser)
    parser.add_argument("--lifelong-days", type=float, help="override Table IV's days")
    parser.add_argument("--dataset-days", type=float, help="override Table II's data set days")
    parser.add_argument("--epochs", type=int, help="override Table II's training epochs")
    parser.add_argument(
        "--windows", type=int, help="override Table II's training windows per epoch"
    )
    parser.add_argument(
        "--patience",
        type=positive_int,
        help="Table II's early-stopping patience in epochs (default: the trainer's 5); with a "
        "high --epochs, training to convergence",
    )
    parser.add_argument(
        "--train-seeds",
        type=int,
        nargs="+",
        metavar="SEED",
        help="train each learned Table II model once per seed on the same data set and give "
        "the mean ± 95 %% interval (default: one run, seeded like the data set)",
    )
    parser.add_argument(
        "--time-budget",
        type=positive_seconds,
        metavar="SECONDS",
        help="Table II: no model starts a new epoch after this many seconds of training "
        "(the table says which runs it ended)",
    )
    parser.add_argument(
        "--profiles",
        nargs="+",
        choices=PROFILES,
        metavar="PROFILE",
        help=f"Table II's data sets, some of {', '.join(PROFILES)} (default: all three)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument(
        "--render-only",
        action="store_true",
        help="write the tables from the cells already in --out's store and run none (the "
        "missing ones are counted): a long sweep's tables so far, or a committed store's",
    )
    parser.add_argument(
        "--status",
        action="store_true",
        help="run no cell and write nothing under --out: count the stored cells of each sweep "
        "and list those a rerun would run with their state, a Table II model's training "
        "progress from its last checkpoint (epochs, the best one, patience used, minutes "
        "trained, when the last epoch ended) or 'not started' (give the sweep's own options)",
    )
    parser.set_defaults(func=run_tables)


def map_choice(text: str) -> str:
    """A ``--maps`` entry: a preset, a bundled map's name or an existing ``.map`` / ``.json``
    file, as given; an argparse error listing the valid names otherwise."""
    from warehouse_env.world.layouts import PRESETS
    from warehouse_env.world.mapfile import bundled_maps

    if text in PRESETS or text in bundled_maps():
        return text
    path = Path(text)
    if path.suffix.lower() in (".map", ".json") and path.is_file():
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r} is neither a preset ({', '.join(PRESETS)}), a bundled map "
        f"({', '.join(bundled_maps())}) nor an existing .map or .json file"
    )


def _scale_of(args: argparse.Namespace) -> Scale:
    import dataclasses

    scale = SCALES[args.scale]
    changes: dict[str, Any] = {}
    if args.maps:
        changes["maps"] = tuple(args.maps)
    if args.loads:
        changes["loads"] = tuple(args.loads)
    if args.train_seeds:
        changes["predict_train_seeds"] = tuple(args.train_seeds)
    if args.profiles:
        changes["profiles"] = tuple(args.profiles)
    for name, field_name in (
        ("scenarios", "scenarios"),
        ("runs", "runs"),
        ("lifelong_days", "lifelong_days"),
        ("dataset_days", "dataset_days"),
        ("epochs", "predict_epochs"),
        ("windows", "predict_windows"),
        ("load", "load"),
        ("first_seed", "first_seed"),
        ("train_loss", "train_loss"),
        ("flow", "flow"),
        ("patience", "predict_patience"),
        ("time_budget", "predict_time_budget_s"),
    ):
        if getattr(args, name) is not None:
            changes[field_name] = getattr(args, name)
    return dataclasses.replace(scale, **changes) if changes else scale


def run_tables(args: argparse.Namespace) -> int:
    """The ``tables`` subcommand; returns the exit status (2 when a cell failed)."""
    from benchmarks.plugins import ensure_policy

    scale = _scale_of(args)
    out = Path(args.out)
    for policy in args.policies:
        if policy in BUILTIN_POLICIES:
            raise ValueError(
                f"--policies {policy}: already in Tables III and IV (hybrid-km takes its "
                "predictor from --predictor)"
            )
        ensure_policy(policy)
    tables = TABLES if "all" in args.table else tuple(t for t in TABLES if t in args.table)
    planned = plan_sweeps(
        scale,
        tables,
        predictors=args.predictors,
        predictor=args.predictor,
        policies=args.policies,
        horizons=tuple(args.horizons) if args.horizons else TABLE3_HORIZONS,
        ablation_predictor=args.ablation_predictor,
        traffic=args.traffic,
        map_robots=args.map_robots,
    )
    if args.status:  # nothing under --out, not even the folder
        print("\n".join(sweep_status(out, planned)))
        return 0
    out.mkdir(parents=True, exist_ok=True)
    store = ResultsStore(out / "results.jsonl")
    store.load()
    store.pin_provenance()  # the commit this run starts from, for every cell it adds
    if store.skipped_lines:
        print(
            f"{store.path}: ignored {len(store.skipped_lines)} unreadable line(s) "
            f"{store.skipped_lines[:5]} (cut short by an interrupted run); a cell whose row is "
            "missing runs again",
            file=sys.stderr,
        )
    progress = not args.no_progress
    failed: list[tuple[dict[str, Any], str]] = []
    markdown = []

    def sweep(cells: Sequence[dict[str, Any]], desc: str) -> None:
        if not cells:
            return
        if args.render_only:
            todo = pending_cells(cells, store, out)  # what a run would do: the same count
            total = len({cell_key(c) for c in cells})
            print(
                f"{desc}: {len(todo)} of {total} cells still to run; --render-only runs none "
                "(--status lists them)",
                file=sys.stderr,
            )
            return
        prepare_maps(list(cells))  # map files' loads measured once, here, not in each worker
        report = run_cells(
            cells,
            store,
            out,
            backend=args.backend,
            workers=args.workers,
            desc=desc,
            progress=progress,
        )
        failed.extend(report.failed)
        print(
            f"{desc}: {report.ran} cells run, {report.skipped} already stored, "
            f"{len(report.failed)} failed",
            file=sys.stderr,
        )

    if "2" in tables:
        ((name2, cells2),) = planned["2"]
        sweep(cells2, name2)
        rows2 = rows_of(store, cells2)
        markdown += write_table2_files(out, rows2)
        if not args.no_plots:
            from benchmarks.tables.figures import plot_flow_samples

            for profile in scale.profiles:
                cells = [c for c in cells2 if c["dataset"] == profile]
                plot_flow_samples(out, cells, out / f"table2_flow_{profile}.png")
    if "3" in tables:
        (train_name3, trains), (name3, cells3) = planned["3"]
        sweep(trains, train_name3)
        sweep(cells3, name3)
        rows3 = rows_of(store, cells3)
        title3 = (
            "Table III: classic against prediction-enhanced allocation "
            f"(load {scale.load}: classic-km ~{100 * LOADS[scale.load]:.0f} % busy)"
        )
        note3 = _default_note() + POLICY_NOTE
        table3 = render_table3(rows3, scale.maps)
        markdown.append(
            write_table(out, "table3", title3, table3, rows3, table_records(rows3), note=note3)
        )
        if not args.no_plots:
            from benchmarks.plots import plot_maps
            from benchmarks.tables.figures import plot_horizon

            plot_horizon(rows3, scale.maps, out / "table3_horizon.png")
            plot_maps(scale.maps, out / "maps.png")
    if "4" in tables:
        (train_name4, trains4), (name4, cells4) = planned["4"]
        sweep(trains4, train_name4)
        sweep(cells4, name4)
        rows4 = rows_of(store, cells4)
        title4 = f"Table IV: lifelong, {scale.lifelong_days:g} days on {scale.lifelong_map}"
        markdown.append(
            write_table(
                out,
                "table4",
                title4,
                render_table4(rows4),
                rows4,
                table_records(rows4),
                left=1,
                note=_default_note() + POLICY_NOTE,
            )
        )
    if "5" in tables:
        (train_name5, trains5), (name5, cells5) = planned["5"]
        sweep(trains5, train_name5)
        sweep(cells5, name5)
        rows5 = rows_of(store, cells5)
        header5, body5, records5 = render_table5(rows5, scale.maps, scale.loads)
        note5 = (
            "Reduction against null-km on the same scenario, 100 * (1 - policy / null-km), "
            "computed per scenario, then mean ± 95 % interval over the scenarios; higher is a "
            "larger gain. 'MPT vs dwell-km' is the same against dwell-km: what the forecast adds "
            f"over dwelling. Horizon {10} frames (clairvoyant-km: 300 s lookahead).\n" + POLICY_NOTE
        )
        markdown.append(
            write_table(
                out,
                "table5",
                "Table V: headroom of foresight against the load",
                (header5, body5),
                rows5,
                records5,
                note=note5,
            )
        )
        if not args.no_plots:
            plot_table5(rows5, scale.maps, out / "table5_headroom.png")
    if "6" in tables:
        ((name6, cells6),) = planned["6"]
        sweep(cells6, name6)
        rows6 = rows_of(store, cells6)
        header6, body6, records6 = render_table6(rows6, scale.maps)
        note6 = (
            "Mean ± 95 % interval over the scenarios; 'vs null-km' and 'vs dwell-km' are the "
            "paired MPT reductions against null-km and dwell-km (higher is better). The variants "
            "plan with the paper's slots (floor=none); 'default (dwell floor)' is hybrid-km as "
            "it ships. v0 = sector lock, hold = forecast horizon, "
            "slots due at once at the sector centre, sent when the paper's cost is below "
            "stay_cost, robots free now only (see benchmarks/tables/ablation.py).\n"
        )
        title6 = f"Table VI: Hybrid-KM ablation (load {scale.load})"
        markdown.append(
            write_table(out, "table6", title6, (header6, body6), rows6, records6, note=note6)
        )
    print("\n".join(markdown))
    print(f"results: {store.path} ({len(store)} cells); tables and plots in {out}/")
    if failed:
        for cell, error in failed:
            print(f"failed cell {cell_key(cell)}: {error}", file=sys.stderr)
        print(
            f"{len(failed)} cell(s) failed; the others are stored. Fix the cause and rerun the "
            "same command: only the missing cells run.",
            file=sys.stderr,
        )
        return 2
    return 0


def _default_note() -> str:
    return (
        "Mean ± 95 % interval (Student t) over the scenarios of each cell (each scenario's runs "
        "averaged first); lower is better; best **bold**, second <u>underlined</u>, reference "
        "rows in *italics*.\n"
    )
