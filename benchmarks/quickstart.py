"""``warehouse-bench quickstart``: the main job, and the metrics table both it and ``simulate``
print.

The quickstart builds a scenario of a preset at a load (``small``, ``moderate`` by default),
fits the chosen predictor on ``--history-days`` of the scenario's past (never the episode),
runs greedy, classic-km, null-km (the control: the same matcher with no forecast), hybrid-km
(with that predictor), oracle-km and clairvoyant-km (the bounds) on the scenario, prints their
metrics side by side with a short reading, and writes ``metrics.json``, ``metrics.png``,
``map.png`` and ``forecast.png`` under ``--out``, with the recordings of the classic-km and
hybrid-km episodes (``classic-km.rec``, ``hybrid-km.rec``) and ``replay.html``, a page that plays
them side by side (``warehouse-bench replay``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.cli_args import TRAIN_LOSSES, add_load_arg, add_traffic_arg, progress_wanted
from benchmarks.runs import DEFAULT_PREDICTOR, run_policy, training_options
from warehouse_env.sim.config import SimConfig
from warehouse_env.sim.scenario import preset_scenario
from warehouse_env.world.layouts import LOADS, PRESETS, check_load
from warehouse_env.world.warehouse import Warehouse

QUICKSTART_POLICIES = (
    "greedy",
    "classic-km",
    "null-km",
    "dwell-km",
    "hybrid-km",
    "oracle-km",
    "clairvoyant-km",
)
QUICKSTART_PREDICTOR = DEFAULT_PREDICTOR
REPLAYED = ("classic-km", "hybrid-km")  # recorded (<policy>.rec) and played in replay.html


TABLE_COLUMNS = (
    ("policy_label", "policy", "{}"),
    ("err", "ERR %", "{:.1f}"),
    ("err_pickup", "ERR(pickup) %", "{:.1f}"),
    ("mpt_min", "MPT min", "{:.2f}"),
    ("mtr", "MTR %", "{:.2f}"),
    ("throughput_per_h", "tasks/h", "{:.0f}"),
    ("utilisation", "util %", "{:.1f}"),
    ("tasks_delivered", "delivered", "{}"),
    ("makespan_s", "makespan h", "{:.2f}"),
    ("sim_wall_s", "wall s", "{:.1f}"),
)
# Under traffic: robot-time spent waiting for another robot, and robots that got stuck.
TRAFFIC_COLUMNS = (("blocked_share", "blocked %", "{:.1f}"), ("stuck_events", "stuck", "{}"))


def _cell(key: str, fmt: str, row: dict[str, Any]) -> str:
    value = row.get(key)
    if value is None:
        return "-"
    if key in ("err", "err_pickup", "mtr", "utilisation", "blocked_share"):
        value = 100.0 * value
    if key == "makespan_s":
        value = value / 3600.0
    return fmt.format(value)


def print_table(rows: list[dict[str, Any]]) -> None:
    columns: tuple[tuple[str, str, str], ...] = TABLE_COLUMNS
    if any(row.get("traffic", "none") != "none" for row in rows):
        columns = (*TABLE_COLUMNS[:-1], *TRAFFIC_COLUMNS, TABLE_COLUMNS[-1])
    headers = [title for _, title, _ in columns]
    cells = [[_cell(key, fmt, row) for key, _, fmt in columns] for row in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(headers)]
    print("  ".join(h.rjust(w) for h, w in zip(headers, widths, strict=False)))
    for c in cells:
        print("  ".join(v.rjust(w) for v, w in zip(c, widths, strict=False)))


def _reading(rows: list[dict[str, Any]]) -> str:
    """A short reading of the quickstart table: foresight's gain against its control."""
    by_policy = {row["policy"]: row for row in rows}
    null = by_policy.get("null-km")
    if null is None:
        return ""

    def change(name: str) -> str:
        row = by_policy[name]
        pct = 100.0 * (row["mpt_min"] - null["mpt_min"]) / null["mpt_min"]
        return f"{row.get('policy_label', name)} {pct:+.0f}%"

    found = [p for p in ("dwell-km", "hybrid-km", "oracle-km", "clairvoyant-km") if p in by_policy]
    if not found:
        return ""
    lines = [
        "\nreading: mean pickup time against null-km (the same matcher without pre-positioning): "
        + ", ".join(change(p) for p in found)
        + "."
    ]
    if "dwell-km" in by_policy and "hybrid-km" in by_policy:
        dwell, hybrid = by_policy["dwell-km"], by_policy["hybrid-km"]
        pct = 100.0 * (hybrid["mpt_min"] - dwell["mpt_min"]) / dwell["mpt_min"]
        lines.append(
            f"dwell-km holds idle robots at home positions planned from the history, without a "
            f"forecast: hybrid-km {pct:+.0f}% against it is what the forecast adds."
        )
    if "classic-km" in by_policy:
        lines.append(
            "classic-km matches idle robots only, without re-matching: "
            + change("classic-km")
            + " against null-km is the matcher, not foresight."
        )
    if "hybrid-km" in by_policy:
        h = by_policy["hybrid-km"]
        lines.append(
            f"hybrid-km pays {100 * h['mtr']:.2f}% misguided trips (MTR); literal ERR moves only "
            f"with the makespan ({100 * null['err']:.1f}% -> {100 * h['err']:.1f}%), ERR (pickup) "
            f"with the pickup distance ({100 * null['err_pickup']:.1f}% -> "
            f"{100 * h['err_pickup']:.1f}%)."
        )
    return "\n".join(lines)


def _quickstart_predictor(
    args: argparse.Namespace, scenario: Any, out_dir: Path, progress: bool
) -> tuple[str, dict[str, Any]]:
    """Fits the quickstart's predictor on the scenario's past; returns its checkpoint and scores.

    The past is ``--history-days`` of task flow before the episode (never the episode). The
    predictor is trained briefly (``--train-epochs``) on the chronological split of that past and
    scored on its last tenth; a plot of predicted against true flow goes to ``forecast.png``.
    """
    import predictors
    from benchmarks.plots import plot_forecast
    from predictors.base import forecast_split
    from predictors.metrics import horizon_metrics

    if Path(args.predictor).exists():
        return args.predictor, {"predictor_source": "checkpoint"}
    past = scenario.history(args.history_days)
    print(
        f"  task history: {args.history_days:g} days before the episode, "
        f"{past.num_frames} frames x {past.num_sectors} sectors, "
        f"{int(past.counts.sum())} tasks",
        file=sys.stderr,
    )
    import torch

    # One thread: small models train fastest so, and a shared machine does not stall them.
    torch.set_num_threads(1)
    options = {
        "epochs": args.train_epochs,
        "max_windows": 1000,
        "max_val_windows": 500,
        "progress": progress,
        "loss": args.train_loss,
    }
    model = predictors.make(args.predictor, **training_options(args.predictor, options))
    start = time.perf_counter()
    print(f"  training {args.predictor} ({args.train_epochs} epochs) ...", file=sys.stderr)
    report = model.fit(past)
    path = out_dir / "predictor.pt"
    model.save(path)
    frames, y_true, y_pred = forecast_split(model, past, "test")
    scores = horizon_metrics(y_true, y_pred, (args.horizon,))[args.horizon]
    plot_forecast(
        past.name, frames, y_true, {args.predictor: y_pred}, args.horizon, out_dir / "forecast.png"
    )
    print(
        f"  {args.predictor}: {report.num_parameters:,} parameters, "
        f"fit {time.perf_counter() - start:.1f} s; on the last tenth of the history at "
        f"horizon {args.horizon}: MAE {scores['mae']:.3f}, WMAPE {scores['wmape']:.3f}",
        file=sys.stderr,
    )
    info = {
        "predictor_fit_s": time.perf_counter() - start,
        "predictor_parameters": report.num_parameters,
        "predictor_test": scores,
    }
    return str(path), info


def cmd_quickstart(args: argparse.Namespace) -> int:
    from benchmarks.plots import plot_maps, plot_policy_bars

    progress = progress_wanted(args)
    check_load(args.load)
    print(
        f"warehouse-bench quickstart: preset '{args.preset}', seed {args.seed}, load {args.load}"
        + (f", traffic {args.traffic}" if args.traffic != "none" else ""),
        file=sys.stderr,
    )
    warehouse = Warehouse.from_preset(args.preset, progress=progress)
    counts = warehouse.roadmap.counts()
    spec = PRESETS[args.preset]
    print(
        f"  map: {counts['nodes']} nodes, {counts['edges']} edges, {counts['sectors']} sectors, "
        f"{counts['stations']} stations; {spec.robots} robots, {spec.tasks} tasks over "
        f"{spec.window_s(args.load) / 3600:.2f} h (load {args.load}: classic-km about "
        f"{100 * LOADS[args.load]:.0f}% busy)",
        file=sys.stderr,
    )
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    predictor_info: dict[str, Any] = {}
    source = args.predictor
    if "hybrid-km" in args.policies:
        scenario = preset_scenario(args.preset, seed=args.seed, load=args.load, warehouse=warehouse)
        source, predictor_info = _quickstart_predictor(args, scenario, out_dir, progress)
    rows = []
    for policy in args.policies:
        label = f"{policy} ({args.predictor})" if policy == "hybrid-km" else policy
        print(f"  running {label} ...", file=sys.stderr)
        row = run_policy(
            args.preset,
            policy,
            args.seed,
            load=args.load,
            warehouse=warehouse,
            progress=progress,
            predictor=source if policy == "hybrid-km" else None,
            horizon=args.horizon,
            history_days=args.history_days,
            record=out_dir / f"{policy}.rec" if policy in REPLAYED else None,
            sim_config=SimConfig(traffic=args.traffic),
        )
        if policy == "hybrid-km":
            row["policy_label"] = label
            row["predictor"] = args.predictor
            row.update(predictor_info)
        rows.append(row)
    (out_dir / "metrics.json").write_text(json.dumps(rows, indent=2))
    plot_policy_bars(rows, out_dir / "metrics.png")
    plot_maps([args.preset], out_dir / "map.png")
    replayed = [p for p in REPLAYED if p in args.policies]
    if replayed:
        from benchmarks.replay.command import build_replay_page

        page = build_replay_page(
            [out_dir / f"{p}.rec" for p in replayed],
            out_dir / "replay.html",
            labels=[next(r["policy_label"] for r in rows if r["policy"] == p) for p in replayed],
        )
        print(f"  replay of {' and '.join(replayed)}: {page}", file=sys.stderr)
    if args.json:
        payload = {"preset": args.preset, "seed": args.seed, "load": args.load, "results": rows}
        print(json.dumps(payload, indent=2))
        return 0
    print()
    print_table(rows)
    print(_reading(rows))
    pngs = ", ".join(p.name for p in sorted(out_dir.glob("*.png")))
    print(f"results written to {out_dir / 'metrics.json'}; plots: {pngs}")
    return 0


def add_quickstart_parser(sub: Any) -> None:
    """Adds the ``quickstart`` subcommand."""
    quick = sub.add_parser(
        "quickstart",
        help="the main job: compare the allocation policies on the small preset",
        description=(
            "Generates the task history of a scenario of the small preset (moderate load), "
            "trains a predictor on it briefly, runs greedy, classic-km, null-km (the control: "
            "the same matcher with no forecast), dwell-km (idle robots held at home positions "
            "planned from the history: the best policy without foresight), hybrid-km (dwell-km's "
            "plan made from that predictor's forecast), oracle-km and "
            "clairvoyant-km (the bounds) on the scenario and prints their metrics side by side; "
            "writes metrics.json, metrics.png, map.png and forecast.png to --out."
        ),
    )
    quick.add_argument("--preset", choices=sorted(PRESETS), default="small")
    quick.add_argument("--seed", type=int, default=0)
    add_load_arg(quick)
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
        "--train-loss",
        choices=TRAIN_LOSSES,
        default="mse",
        help="loss of a learned predictor (default mse: a mean, which pre-scheduling acts on; "
        "poisson: the Poisson NLL of the counts, a mean too; mae: the median)",
    )
    quick.add_argument(
        "--history-days", type=float, default=7.0, help="days of past task flow to train on"
    )
    quick.add_argument("--horizon", type=int, default=10, help="prediction horizon, frames")
    add_traffic_arg(quick)
    quick.add_argument("--out", default="results/quickstart", help="output folder")
    quick.add_argument("--json", action="store_true", help="print one JSON object only")
    quick.set_defaults(func=cmd_quickstart)
