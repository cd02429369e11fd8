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
import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.labels import policy_label
from benchmarks.tables.cells import cell_flow
from benchmarks.tables.disagreements import Disagreement, disagreements_section, kept_cell
from benchmarks.tables.formatting import Cell, fixed, mark_best, markdown_table
from benchmarks.tables.render import PRIVILEGED_PREDICTORS
from benchmarks.tables.store import ResultsStore, find_stores
from warehouse_env.world.layouts import DEFAULT_LOAD

__all__ = [
    "ABLATION_GROUP",
    "ABLATION_PREFIX",
    "DEFAULT_HORIZON",
    "Disagreement",
    "PolicyGroup",
    "add_leaderboard_parser",
    "collect_rows",
    "disagreements",
    "disagreements_section",
    "policy_groups",
    "rank_entries",
    "rank_policies",
    "rank_predictors",
    "render_leaderboard",
]

DEFAULT_HORIZON = 10
"""The horizon (frames) of ``simulate`` and the quickstart: a policy's default setting."""

ABLATION_PREFIX = "tdtgcn-no-"
"""The names of TDTGCN's ablation variants (``predictors.registry.TDTGCN_ABLATIONS``; a test
keeps them equal, read here by name so that the leaderboard needs no torch)."""
ABLATION_GROUP = ": TDTGCN ablation"
"""The suffix of the group that ranks a budget's ablation variants beside the full model."""


def collect_rows(results: Path) -> list[dict[str, Any]]:
    """Every readable row of every store under ``results`` (a file or a folder)."""
    rows: dict[str, dict[str, Any]] = {}
    for file in find_stores(results):
        store = ResultsStore(file)
        for row in store.rows():
            if isinstance(row.get("config"), dict) and isinstance(row.get("metrics"), dict):
                rows[row["key"]] = row
    return list(rows.values())


def _span(values: set[int]) -> str:
    ordered = sorted(values)
    if ordered == list(range(ordered[0], ordered[-1] + 1)) and len(ordered) > 1:
        return f"{ordered[0]}-{ordered[-1]}"
    return ",".join(map(str, ordered))


@dataclass
class PolicyGroup:
    """The policies run on exactly the same scenarios and runs of one map, load and flow.

    Attributes:
        title: ``small, moderate load, wave flow: scenarios 10-19 x runs 0``.
        map: The map (a preset or a map file's name).
        scenario: ``preset`` or the lifelong scenario's kind.
        load: The load's name, or None for cells stored without one.
        flow: ``wave`` or ``poisson``.
        runs: Per entry label (:func:`~benchmarks.labels.policy_label`, qualified), the rows of
            each ``(seed, run)`` pair.
        defaults: The labels at their default settings: no option, no ablation variant, the
            default horizon.
        traffic: The traffic model the episodes ran under, ``none`` or ``pibt``.
    """

    title: str
    map: str
    scenario: str
    load: str | None
    flow: str
    runs: dict[str, dict[tuple[int, int], dict[str, Any]]]
    defaults: set[str]
    traffic: str = "none"

    @property
    def is_default_setting(self) -> bool:
        """The default flow and load on a preset scenario, without traffic: the leaderboard's
        lead section."""
        return (
            self.flow == "wave"
            and self.load == DEFAULT_LOAD
            and self.scenario == "preset"
            and self.traffic == "none"
        )


def _is_default_entry(config: dict[str, Any]) -> bool:
    horizon = config.get("horizon")
    return not config.get("options") and horizon in (None, DEFAULT_HORIZON)


def policy_groups(rows: Sequence[dict[str, Any]]) -> list[PolicyGroup]:
    """The policy rows grouped by map, scenario kind, load, flow, traffic, fleet (of a map file)
    and set of (seed, run) pairs.

    Policies are only compared with policies run on exactly the same scenarios and runs, so a
    plug-in run on two scenarios is not compared with built-ins averaged over twenty-five.
    """
    by_policy: dict[tuple[Any, ...], dict[tuple[int, int], dict[str, Any]]] = {}
    defaults: set[tuple[Any, ...]] = set()
    for row in rows:
        config = row["config"]
        if config.get("kind") not in ("simulate", "lifelong") or "err" not in row["metrics"]:
            continue
        scenario = str(config.get("scenario", "preset"))
        where = (
            str(config["map"]),
            scenario,
            config.get("load"),
            cell_flow(config),
            str(config.get("traffic", "none")),
            config.get("robots"),  # a map file's fleet (presets store none: theirs is fixed)
        )
        label = policy_label(config, qualified=True)
        pair = (int(config.get("seed", 0)), int(config.get("run", 0)))
        runs_of = by_policy.setdefault((*where, label), {})
        runs_of[pair] = kept_cell(runs_of.get(pair), row, label, pair)
        if _is_default_entry(config):
            defaults.add((*where, label))
    groups: dict[tuple[Any, ...], PolicyGroup] = {}
    for key, runs in by_policy.items():
        map_name, scenario, load, flow, traffic, robots, label = key
        seeds = {p[0] for p in runs}
        run_ids = {p[1] for p in runs}
        full = len(runs) == len(seeds) * len(run_ids)
        sample = (
            f"scenarios {_span(seeds)} x runs {_span(run_ids)}"
            if full
            else ("runs " + ", ".join(f"{s}/{r}" for s, r in sorted(runs)))
        )
        place = map_name if scenario == "preset" else f"{map_name} ({scenario})"
        if robots is not None:
            place += f" ({robots} robots)"
        if load:
            place += f", {load} load"
        title = f"{place}, {flow} flow" + (f", traffic {traffic}" if traffic != "none" else "")
        title += f": {sample}"
        group = groups.setdefault(
            (title,), PolicyGroup(title, map_name, scenario, load, flow, {}, set(), traffic)
        )
        group.runs[label] = runs
        if key in defaults:
            group.defaults.add(label)
    return [groups[k] for k in sorted(groups)]


def disagreements(groups: Sequence[PolicyGroup]) -> list[Disagreement]:
    """Every pair of disagreeing cells the groups dropped one of
    (:func:`~benchmarks.tables.disagreements.kept_cell`)."""
    found: list[Disagreement] = []
    for group in groups:
        for runs in group.runs.values():
            for row in runs.values():
                found += row.get("_disagreements", [])
    return found


def rank_entries(group: PolicyGroup, labels: Sequence[str]) -> list[dict[str, Any]]:
    """These entries of a group by mean MPT, then ERR (pickup); ``oracle-km`` and
    ``clairvoyant-km`` (which read the true future) last, as references, not ranked."""
    entries = []
    for label in labels:
        metrics = [r["metrics"] for r in group.runs[label].values()]
        entry: dict[str, Any] = {"policy": label, "runs": len(metrics)}
        entry["reference"] = label.startswith(("oracle-km", "clairvoyant-km"))
        for metric in ("err", "err_pickup", "mpt_min", "mtr"):
            entry[metric] = _mean([m.get(metric) for m in metrics])
        entries.append(entry)
    entries.sort(key=lambda e: (e["reference"], e["mpt_min"], e["err_pickup"], e["policy"]))
    return entries


def rank_policies(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Per group (:func:`policy_groups`), every entry ranked (:func:`rank_entries`)."""
    return {g.title: rank_entries(g, list(g.runs)) for g in policy_groups(rows)}


def _mean(values: list[float | None]) -> float:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.fmean(finite) if finite else math.inf


def rank_predictors(
    rows: Sequence[dict[str, Any]], flow: str | None = None
) -> dict[str, list[dict[str, Any]]]:
    """Per data set, flow and budget, the predictors by mean WMAPE then mean MAE over horizons;
    ``flow-oracle`` (it reads the generator) is a reference, listed last and not ranked.

    A run's untrained rows (the baselines and the flow oracle, stored without the learned
    cells' patience or time budget) rank in its learned groups. TDTGCN's ablation variants
    (``tdtgcn-no-*``) are not models of their own: they rank in a
    group of their budget's (its title plus :data:`ABLATION_GROUP`) beside the full ``tdtgcn``,
    which also keeps its place among the models.

    Args:
        rows: The stored rows (others than ``predict`` cells are skipped).
        flow: Only the data sets of this task flow (all when None).
    """
    ranked: dict[str, list[dict[str, Any]]] = {}
    flows: dict[str, str] = {}
    # What a budget shares with the statistical rows of its run, which carry no training
    # settings (patience, time budget): data set, flow, days, epochs, windows, test windows.
    bases: dict[str, tuple[Any, ...]] = {}
    # A model's runs per training seed (a cell without one trained with the data set's seed):
    # the same training stored twice counts once.
    runs: dict[tuple[str, str], dict[int, dict[str, Any]]] = {}
    for row in rows:
        config = row["config"]
        if config.get("kind") != "predict":
            continue
        budget = (
            f"{config['dataset']} ({cell_flow(config)} flow, {config['days']:g} "
            f"days, {config['epochs']} epoch{'' if config['epochs'] == 1 else 's'}, "
            f"{config.get('max_windows') or 'all'} windows"
            + (f", patience {config['patience']}" if "patience" in config else "")
            + (f", time budget {config['time_budget_s']:g} s" if "time_budget_s" in config else "")
            + ")"
        )
        flows[budget] = cell_flow(config)
        bases[budget] = (
            config["dataset"],
            cell_flow(config),
            config["days"],
            config["epochs"],
            config.get("max_windows"),
            config.get("max_eval_windows"),
        )
        train_seed = int(config.get("train_seed", config.get("seed", 0)))
        runs.setdefault((budget, config["predictor"]), {})[train_seed] = row
    for (budget, predictor), by_seed in runs.items():
        members = list(by_seed.values())
        horizons = sorted(
            {k for r in members for k in r["metrics"] if k.startswith("h") and k[1:].isdigit()},
            key=lambda k: int(k[1:]),
        )
        # The mean over the training seeds, metric by metric.
        per = {
            k: {
                m: _mean([r["metrics"].get(k, {}).get(m) for r in members])
                for m in ("mae", "rmse", "wmape")
            }
            for k in horizons
        }
        ranked.setdefault(budget, []).append(
            {
                "predictor": predictor,
                "wmape": _mean([p.get("wmape") for p in per.values()]),
                "mae": _mean([p.get("mae") for p in per.values()]),
                "per_horizon": per,
                "num_parameters": members[0]["metrics"].get("num_parameters", 0),
                "reference": predictor in PRIVILEGED_PREDICTORS,
                "seeds": len(members),
            }
        )
    _join_untrained(ranked, bases)
    for budget in list(ranked):
        variants = [e for e in ranked[budget] if e["predictor"].startswith(ABLATION_PREFIX)]
        if variants:
            models = [e for e in ranked[budget] if not e["predictor"].startswith(ABLATION_PREFIX)]
            full = [dict(e) for e in models if e["predictor"] == "tdtgcn"]
            ranked[budget] = models
            ranked[budget + ABLATION_GROUP] = [*full, *variants]
            flows[budget + ABLATION_GROUP] = flows[budget]
    for entries in ranked.values():
        entries.sort(key=lambda e: (e["reference"], e["wmape"], e["mae"], e["predictor"]))
    return {k: v for k, v in sorted(ranked.items()) if flow is None or flows[k] == flow}


def _join_untrained(
    ranked: dict[str, list[dict[str, Any]]], bases: dict[str, tuple[Any, ...]]
) -> None:
    """Moves a group of untrained predictors only (the baselines and the flow oracle of a run
    whose learned cells carry a patience or a time budget) into the learned groups of the same
    run, so that every learned model is ranked against the references scored with it."""
    for budget in list(ranked):
        if any(e["num_parameters"] for e in ranked[budget]):
            continue
        hosts = [
            other
            for other in ranked
            if other != budget
            and bases[other] == bases[budget]
            and any(e["num_parameters"] for e in ranked[other])
        ]
        if not hosts:
            continue
        for host in hosts:
            present = {e["predictor"] for e in ranked[host]}
            ranked[host] += [dict(e) for e in ranked[budget] if e["predictor"] not in present]
        del ranked[budget]


def _policy_table(entries: Sequence[dict[str, Any]]) -> str:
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
    return markdown_table(header, body, left=2)


def _predictor_table(entries: Sequence[dict[str, Any]]) -> str:
    horizons = sorted({h for e in entries for h in e["per_horizon"]}, key=lambda k: int(k[1:]))
    seeds = any(e.get("seeds", 1) > 1 for e in entries)  # means over training seeds
    header = ["Rank", "Predictor", *(["Seeds"] if seeds else []), "mean WMAPE", "mean MAE"]
    header += [f"{h.upper()} MAE" for h in horizons] + ["Parameters"]
    marks = mark_best([None if e["reference"] else e["wmape"] for e in entries])
    body = []
    for i, e in enumerate(entries):
        line: list[Cell | str] = [
            "ref" if e["reference"] else str(i + 1),
            e["predictor"],
            *([str(e.get("seeds", 1))] if seeds else []),
            Cell(f"{e['wmape']:.4f}", e["wmape"], "reference" if e["reference"] else marks[i]),
            f"{e['mae']:.4f}",
        ]
        line += [fixed(e["per_horizon"].get(h, {}).get("mae"), 4) for h in horizons]
        line.append(f"{e['num_parameters']:,}")
        body.append(line)
    return markdown_table(header, body, left=2)


def _groups_part(groups: Sequence[PolicyGroup], defaults_only: bool) -> list[str]:
    parts = []
    for group in groups:
        labels = [lb for lb in group.runs if (lb in group.defaults) == defaults_only]
        if labels:
            parts.append(f"### {group.title}\n\n" + _policy_table(rank_entries(group, labels)))
    return parts


def _predictors_part(predictors: dict[str, list[dict[str, Any]]]) -> list[str]:
    return [f"### {group}\n\n" + _predictor_table(e) for group, e in predictors.items()]


def render_leaderboard(
    rows: Sequence[dict[str, Any]], groups: Sequence[PolicyGroup] | None = None
) -> str:
    """The Markdown of ``LEADERBOARD.md``: the default flow and load first, one row per policy at
    its default settings; then the variants, the other loads, lifelong scenarios and the legacy
    Poisson flow, each in a section of its own.

    Args:
        rows: The stored rows.
        groups: ``policy_groups(rows)`` when the caller has them already (they are the costly
            part on large stores); computed here when None.
    """
    groups = policy_groups(rows) if groups is None else list(groups)
    lead = [g for g in groups if g.is_default_setting]
    other_loads = [
        g for g in groups if g.flow == "wave" and g.scenario == "preset" and g not in lead
    ]
    lifelong = [g for g in groups if g.flow == "wave" and g.scenario != "preset"]
    legacy = [g for g in groups if g.flow != "wave"]
    parts = [
        "# Leaderboard\n",
        "Generated by `warehouse-bench leaderboard` from the results stores; lower is better "
        "everywhere. Policies are ranked by MPT, then ERR (pickup) (robot-time driving empty to "
        "published tasks; literal ERR moves only with the makespan), only against policies run "
        "on exactly the same scenarios and runs. Best **bold**, second <u>underlined</u>; "
        "oracle-km and clairvoyant-km, which read the true future, are *references* and not "
        "ranked. The first section is the default setting: the wave flow at the moderate load, "
        f"each policy at its defaults (no option, horizon {DEFAULT_HORIZON}); variants, other "
        "loads, lifelong scenarios and the legacy Poisson flow follow in sections of their "
        "own.\n",
        f"## Policies: wave flow, {DEFAULT_LOAD} load\n",
    ]
    lead_parts = _groups_part(lead, defaults_only=True)
    parts += lead_parts or [
        "No policy runs at the default setting in the stores yet "
        "(`warehouse-bench tables --table 3`).\n"
    ]
    wave_predictors = rank_predictors(rows, flow="wave")
    parts.append("## Predictors: wave flow\n")
    parts += _predictors_part(wave_predictors) or [
        "No predictor runs in the stores yet (`warehouse-bench tables --table 2`).\n"
    ]
    variants = _groups_part(lead + other_loads + lifelong, defaults_only=False)
    if variants:
        parts.append(
            "## Variants: other horizons, options and ablation variants\n\n"
            "Each ranked among the variants of its group; the defaults are in the tables "
            "above.\n"
        )
        parts += variants
    others = _groups_part(other_loads, defaults_only=True)
    if others:
        parts += ["## Other loads, fleets and traffic\n", *others]
    lifelong_parts = _groups_part(lifelong, defaults_only=True)
    if lifelong_parts:
        parts += ["## Lifelong scenarios\n", *lifelong_parts]
    legacy_predictors = rank_predictors(rows, flow="poisson")
    if legacy or legacy_predictors:
        parts.append(
            "## Legacy Poisson flow\n\n"
            "Runs on the legacy task flow (`--flow poisson`, the default before the wave flow), "
            "every entry of a group in one table.\n"
        )
        parts += [
            f"### {g.title}\n\n" + _policy_table(rank_entries(g, list(g.runs))) for g in legacy
        ]
        parts += _predictors_part(legacy_predictors)
    conflicts = disagreements(groups)
    if conflicts:
        parts.append(disagreements_section(conflicts))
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
    groups = policy_groups(rows)
    text = render_leaderboard(rows, groups)
    for conflict in disagreements(groups):
        print(f"warning: cells disagree: {conflict.describe()}", file=sys.stderr)
    folder = results if results.is_dir() else results.parent
    out = Path(args.out) if args.out else folder / "LEADERBOARD.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
    print(f"wrote {out} ({len(rows)} stored cells)")
    return 0
