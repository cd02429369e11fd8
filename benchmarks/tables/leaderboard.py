"""``warehouse-bench leaderboard``: rank every policy and predictor in the results stores.

Reads every ``*.jsonl`` results store under ``--results`` (default ``results/``; see
:mod:`benchmarks.tables.store`) and writes ``LEADERBOARD.md`` there (or to ``--out``):

* **Policies**, per map (and per lifelong scenario): every policy run on it, a hybrid-km row per
  predictor and horizon, RL agents (``ppo:MODEL.zip``) and plug-ins (``module:callable``)
  included, ranked by mean MPT, ties broken by mean ERR (pickup) (literal ERR moves only with
  the makespan, so ranking by it ranks noise); with ERR, MTR and the number of runs. Each load
  is its own group; oracle-km and clairvoyant-km (which read the true future) are references.
* **Predictors**, per data set and training budget (days, epochs, windows): ranked by the mean
  WMAPE over the horizons scored, ties broken by MAE; with MAE and RMSE per horizon.

Only like is compared with like: a policy row averages the runs of one map and scenario kind,
so sweeps at different scales rank in separate groups when their scenarios differ.

To get your own policy or predictor ranked, run it through ``tables`` under a ``module:callable``
name or an entry point (:mod:`benchmarks.plugins`), then run ``leaderboard``.
"""

from __future__ import annotations

import argparse
import math
import re
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.tables.cells import cell_flow
from benchmarks.tables.formatting import Cell, mark_best, markdown_table
from benchmarks.tables.render import PRIVILEGED_PREDICTORS
from benchmarks.tables.store import ResultsStore

__all__ = ["add_leaderboard_parser", "collect_rows", "rank_policies", "rank_predictors"]


def collect_rows(results: Path) -> list[dict[str, Any]]:
    """Every readable row of every store under ``results`` (a file or a folder)."""
    files = [results] if results.is_file() else sorted(results.rglob("*.jsonl"))
    rows: dict[str, dict[str, Any]] = {}
    for file in files:
        store = ResultsStore(file)
        for row in store.rows():
            if isinstance(row.get("config"), dict) and isinstance(row.get("metrics"), dict):
                rows[row["key"]] = row
    return list(rows.values())


def _label(config: dict[str, Any]) -> str:
    """The policy's row name, with its predictor's training budget and its options: hybrid-km
    rows of different checkpoints, and a policy run with other settings (an ablation variant,
    ``--option KEY=VALUE``), are different entries."""
    label = str(config["policy"])
    kind, _, model = label.partition(":")
    if model and kind.endswith("ppo"):  # a trained agent: name it by its folder and file
        label = f"{kind}:{'/'.join(Path(model).parts[-2:])}"
    if label == "hybrid-km" and config.get("predictor"):
        budget = ""
        if config.get("checkpoint"):
            stem = Path(config["checkpoint"]).stem
            found = re.search(r"e\d+-w[^-]+-d[^-]+(-m[as]e)?$", stem)
            budget = ", " + (found.group(0) if found else stem)
        elif config.get("history_days") is not None:
            budget = f", {config['history_days']:g} days"
        label += f" ({config['predictor']}{budget})"
    if config.get("horizon") is not None:
        label += f" h={config['horizon']}"
    if config.get("variant") and config.get("options"):
        label += f" [{config['variant']}]"  # a Table VI ablation variant
    elif config.get("options"):
        label += " [" + ", ".join(f"{k}={v}" for k, v in sorted(config["options"].items())) + "]"
    return label


def _span(values: set[int]) -> str:
    ordered = sorted(values)
    if ordered == list(range(ordered[0], ordered[-1] + 1)) and len(ordered) > 1:
        return f"{ordered[0]}-{ordered[-1]}"
    return ",".join(map(str, ordered))


def rank_policies(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Per map, load, scenario kind and set of (seed, run) pairs, the policies by mean MPT then
    ERR (pickup).

    Policies are only ranked against policies run on exactly the same scenarios and runs, so a
    plug-in run on two scenarios is not compared with built-ins averaged over twenty-five.
    ``oracle-km`` and ``clairvoyant-km`` (which read the true future) are listed as references,
    not ranked.
    """
    by_policy: dict[tuple[str, str], dict[tuple[int, int], dict[str, Any]]] = {}
    for row in rows:
        config = row["config"]
        if config.get("kind") not in ("simulate", "lifelong") or "err" not in row["metrics"]:
            continue
        scenario = config.get("scenario", "preset")
        where = config["map"] if scenario == "preset" else f"{config['map']} ({scenario})"
        if config.get("load"):
            where += f", {config['load']} load"
        where += f", {cell_flow(config)} flow"
        pair = (int(config.get("seed", 0)), int(config.get("run", 0)))
        by_policy.setdefault((where, _label(config)), {})[pair] = row["metrics"]
    groups: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for (where, label), runs in by_policy.items():
        seeds = {p[0] for p in runs}
        run_ids = {p[1] for p in runs}
        full = len(runs) == len(seeds) * len(run_ids)
        sample = (
            f"scenarios {_span(seeds)} x runs {_span(run_ids)}"
            if full
            else ("runs " + ", ".join(f"{s}/{r}" for s, r in sorted(runs)))
        )
        groups.setdefault(f"{where}: {sample}", {})[label] = list(runs.values())
    ranked: dict[str, list[dict[str, Any]]] = {}
    for group, policies in groups.items():
        entries = []
        for label, metrics in policies.items():
            entry: dict[str, Any] = {"policy": label, "runs": len(metrics)}
            entry["reference"] = label.startswith(("oracle-km", "clairvoyant-km"))
            for metric in ("err", "err_pickup", "mpt_min", "mtr"):
                entry[metric] = _mean([m.get(metric) for m in metrics])
            entries.append(entry)
        entries.sort(key=lambda e: (e["reference"], e["mpt_min"], e["err_pickup"], e["policy"]))
        ranked[group] = entries
    return dict(sorted(ranked.items()))


def _mean(values: list[float | None]) -> float:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.fmean(finite) if finite else math.inf


def rank_predictors(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Per data set, flow and budget, the predictors by mean WMAPE then mean MAE over horizons;
    ``flow-oracle`` (it reads the generator) is a reference, listed last and not ranked."""
    ranked: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        config = row["config"]
        if config.get("kind") != "predict":
            continue
        budget = (
            f"{config['dataset']} ({cell_flow(config)} flow, {config['days']:g} "
            f"days, {config['epochs']} epochs, {config.get('max_windows') or 'all'} windows)"
        )
        horizons = [k for k in row["metrics"] if k.startswith("h") and k[1:].isdigit()]
        horizons.sort(key=lambda k: int(k[1:]))
        per = {k: row["metrics"][k] for k in horizons}
        ranked.setdefault(budget, []).append(
            {
                "predictor": config["predictor"],
                "wmape": _mean([p.get("wmape") for p in per.values()]),
                "mae": _mean([p.get("mae") for p in per.values()]),
                "per_horizon": per,
                "num_parameters": row["metrics"].get("num_parameters", 0),
                "reference": config["predictor"] in PRIVILEGED_PREDICTORS,
            }
        )
    for entries in ranked.values():
        entries.sort(key=lambda e: (e["reference"], e["wmape"], e["mae"], e["predictor"]))
    return dict(sorted(ranked.items()))


def render_leaderboard(rows: Sequence[dict[str, Any]]) -> str:
    """The Markdown of ``LEADERBOARD.md``."""
    parts = [
        "# Leaderboard\n",
        "Generated by `warehouse-bench leaderboard` from the results "
        "stores; lower is better everywhere. Policies are ranked by MPT, then ERR (pickup) "
        "(robot-time driving empty to published tasks; literal ERR moves only with the "
        "makespan). Best **bold**, second <u>underlined</u>; oracle-km and clairvoyant-km, "
        "which read the true future, are *references* and not ranked.\n",
    ]
    policies = rank_policies(rows)
    parts.append("## Policies\n")
    if not policies:
        parts.append("No policy runs in the stores yet (`warehouse-bench tables --table 3`).\n")
    for group, entries in policies.items():
        header = ["Rank", "Policy", "MPT (min)", "ERR (pickup) (%)", "ERR (%)", "MTR (%)", "Runs"]
        mpt_marks = mark_best([None if e["reference"] else e["mpt_min"] for e in entries])
        pickup_marks = mark_best([None if e["reference"] else e["err_pickup"] for e in entries])
        body = []
        for i, e in enumerate(entries):
            ref = "reference" if e["reference"] else ""
            pickup = e["err_pickup"]
            body.append(
                [
                    "ref" if ref else str(i + 1),
                    e["policy"],
                    Cell(f"{e['mpt_min']:.2f}", e["mpt_min"], ref or mpt_marks[i]),
                    Cell(
                        f"{100 * pickup:.2f}" if math.isfinite(pickup) else "-",
                        pickup if math.isfinite(pickup) else None,
                        ref or pickup_marks[i],
                    ),
                    f"{100 * e['err']:.2f}",
                    f"{100 * e['mtr']:.2f}",
                    str(e["runs"]),
                ]
            )
        parts.append(f"### {group}\n\n" + markdown_table(header, body, left=2))
    predictors = rank_predictors(rows)
    parts.append("## Predictors\n")
    if not predictors:
        parts.append("No predictor runs in the stores yet (`warehouse-bench tables --table 2`).\n")
    for group, entries in predictors.items():
        horizons = sorted({h for e in entries for h in e["per_horizon"]}, key=lambda k: int(k[1:]))
        header = ["Rank", "Predictor", "mean WMAPE", "mean MAE"]
        header += [f"{h.upper()} MAE" for h in horizons] + ["Parameters"]
        marks = mark_best([None if e["reference"] else e["wmape"] for e in entries])
        body = []
        for i, e in enumerate(entries):
            line: list[Cell | str] = [
                "ref" if e["reference"] else str(i + 1),
                e["predictor"],
                Cell(f"{e['wmape']:.4f}", e["wmape"], "reference" if e["reference"] else marks[i]),
                f"{e['mae']:.4f}",
            ]
            line += [
                f"{e['per_horizon'].get(h, {}).get('mae', float('nan')):.4f}" for h in horizons
            ]
            line.append(f"{e['num_parameters']:,}")
            body.append(line)
        parts.append(f"### {group}\n\n" + markdown_table(header, body, left=2))
    return "\n".join(parts)


def add_leaderboard_parser(sub: Any) -> None:
    """Adds the ``leaderboard`` subcommand."""
    parser = sub.add_parser(
        "leaderboard",
        help="rank every policy and predictor in the results stores",
        description=(
            "Ranks every policy (per map) and predictor (per data set and training budget) "
            "found in the results stores under --results and writes LEADERBOARD.md."
        ),
    )
    parser.add_argument(
        "--results", default="results", help="a results .jsonl or a folder searched for them"
    )
    parser.add_argument("--out", help="where to write (default RESULTS/LEADERBOARD.md)")
    parser.set_defaults(func=run_leaderboard)


def run_leaderboard(args: argparse.Namespace) -> int:
    """The ``leaderboard`` subcommand."""
    results = Path(args.results)
    if not results.exists():
        raise FileNotFoundError(
            f"no results at {results}: run `warehouse-bench tables` first, or pass --results"
        )
    rows = collect_rows(results)
    text = render_leaderboard(rows)
    folder = results if results.is_dir() else results.parent
    out = Path(args.out) if args.out else folder / "LEADERBOARD.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
    print(f"wrote {out} ({len(rows)} stored cells)")
    return 0
