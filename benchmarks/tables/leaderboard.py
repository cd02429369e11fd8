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
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.labels import policy_label
from benchmarks.tables.cells import cell_flow
from benchmarks.tables.disagreements import Disagreement, disagreements_section, kept_cell
from benchmarks.tables.formatting import Cell, finite_mean, mark_best, markdown_table, natural_key
from benchmarks.tables.predictor_ranks import (
    ABLATION_GROUP,
    ABLATION_PREFIX,
    predictor_table,
    rank_predictors,
)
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
    groups: dict[str, PolicyGroup] = {}  # by title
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
            title, PolicyGroup(title, map_name, scenario, load, flow, {}, set(), traffic)
        )
        group.runs[label] = runs
        if key in defaults:
            group.defaults.add(label)
    return [groups[k] for k in sorted(groups, key=natural_key)]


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
            entry[metric] = finite_mean([m.get(metric) for m in metrics])
        entries.append(entry)
    entries.sort(key=lambda e: (e["reference"], e["mpt_min"], e["err_pickup"], e["policy"]))
    return entries


def rank_policies(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Per group (:func:`policy_groups`), every entry ranked (:func:`rank_entries`)."""
    return {g.title: rank_entries(g, list(g.runs)) for g in policy_groups(rows)}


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


def _groups_part(groups: Sequence[PolicyGroup], defaults_only: bool) -> list[str]:
    parts = []
    for group in groups:
        labels = [lb for lb in group.runs if (lb in group.defaults) == defaults_only]
        if labels:
            parts.append(f"### {group.title}\n\n" + _policy_table(rank_entries(group, labels)))
    return parts


def _predictors_part(predictors: dict[str, list[dict[str, Any]]]) -> list[str]:
    return [f"### {group}\n\n" + predictor_table(e) for group, e in predictors.items()]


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
    if not rows:  # an empty board would read as "nothing ranks", not "wrong folder"
        raise ValueError(
            f"no stored cells at {results}: it holds no results store (*.jsonl) with cells; "
            "`warehouse-bench tables --out DIR` writes DIR/results.jsonl"
        )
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
