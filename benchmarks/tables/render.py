"""Rendering the tables of a sweep: Markdown laid out like the paper's, CSV, JSON.

Table III / IV cells are aggregated per (map, policy label, horizon): each scenario's runs are
averaged first (runs share the scenario's tasks, so they are not independent samples), then the
mean and 95 % interval (Student t) are taken over the scenarios. Best **bold**, second
underlined, reference rows (greedy and the bounds) in italics.

Below the metrics, the paired MPT reductions: ``100 (1 - policy / control)`` per scenario seed
(each side's runs averaged first), then the mean and interval over the seeds, against
``null-km`` (the control: dispersion and foresight together) and against ``dwell-km`` (the best
policy without foresight: what the forecast adds). Higher is better there.

Both ERR readings are shown, named so that nobody confuses them: **ERR** is the paper's
equation taken literally (idle or empty robot-time over all robot-time; with a fixed task set it
moves only with the makespan), **ERR (pickup)** the robot-time driving empty toward published
tasks over the same denominator (the reading under which the paper's own Tables III/IV are
consistent; see :mod:`warehouse_env.sim.metrics`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.labels import policy_label
from benchmarks.tables.formatting import (
    Cell,
    csv_table,
    mark_best,
    markdown_table,
    mean_ci,
    plus_minus,
)
from benchmarks.tables.store import ResultsStore, cell_key
from benchmarks.tables.table2 import (  # noqa: F401  (Table II's, re-exported)
    PRIVILEGED_PREDICTORS,
    PROFILES,
    REFERENCE_PREDICTORS,
    TABLE2_HORIZONS,
    render_table2,
)

REFERENCE_POLICIES = ("greedy", "oracle-km", "clairvoyant-km")
METRICS = (
    ("err", "ERR (%)", 100.0),
    ("err_pickup", "ERR (pickup) (%)", 100.0),
    ("mpt_min", "MPT (min)", 1.0),
    ("mtr", "MTR (%)", 100.0),
)
# The paired MPT reductions of Tables III and IV: (control policy, row title).
PAIRED = (("null-km", "MPT vs null-km (%)"), ("dwell-km", "MPT vs dwell-km (%)"))
# Robot-time spent waiting for another robot: shown when a table's runs had traffic.
BLOCKED = ("blocked_share", "blocked (%)", 100.0)


def metrics_for(rows: Sequence[dict[str, Any]]) -> tuple[tuple[str, str, float], ...]:
    """The metric rows of Tables III and IV: :data:`METRICS`, and blocked time under traffic."""
    traffic = any(r["config"].get("traffic", "none") != "none" for r in rows)
    return (*METRICS, BLOCKED) if traffic else METRICS


POLICY_ORDER = (
    "classic-km",
    "null-km",
    "dwell-km",
    "hybrid-km",
    "greedy",
    "oracle-km",
    "clairvoyant-km",
)
POLICY_NOTE = (
    "Policies: classic-km is the paper's classic (Hungarian over idle robots and waiting tasks, "
    "no re-matching, no age term); null-km is Hybrid-KM's matcher with a zero forecast "
    "(re-matching, no foresight): the control, so a gain over it is foresight alone; "
    "dwell-km is null-km plus idle robots held at home positions planned from the history "
    "(the best policy without foresight: a gain over it is what the forecast adds); "
    "oracle-km (true future counts per sector) and clairvoyant-km (the true future tasks, node "
    "by node, h frames ahead) are the bounds. ERR is the paper's equation taken literally (it "
    "moves only with the makespan), ERR (pickup) the robot-time driving empty to published "
    "tasks.\n"
)

Key = tuple[str, str, int | None]


def rows_of(store: ResultsStore, cells: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The stored rows of exactly these cells (a store may hold other sweeps too)."""
    rows = (store.get(cell_key(c)) for c in cells)
    return [r for r in rows if r is not None]


def policy_order(label: str) -> tuple[int, str]:
    for i, prefix in enumerate(POLICY_ORDER):
        if label.startswith(prefix):
            return (i, label)
    return (len(POLICY_ORDER), label)


def scenario_means(members: Sequence[dict[str, Any]], metric: str, factor: float) -> list[float]:
    """One value per scenario seed (its runs averaged), or per run when there is one seed.

    A metric stored as ``None`` (NaN: e.g. no task delivered) is left out."""
    by_seed: dict[Any, list[float]] = {}
    for m in members:
        value = m["metrics"].get(metric)
        if value is not None:
            by_seed.setdefault(m["config"].get("seed", 0), []).append(factor * value)
    if len({m["config"].get("seed", 0) for m in members}) > 1:
        return [sum(v) / len(v) for v in by_seed.values()]
    return [x for v in by_seed.values() for x in v]


def seed_means(members: Sequence[dict[str, Any]], metric: str) -> dict[int, float]:
    """Per scenario seed, the metric averaged over its runs (runs without it left out)."""
    values: dict[int, list[float]] = {}
    for m in members:
        value = m["metrics"].get(metric)
        if value is not None:
            values.setdefault(int(m["config"].get("seed", 0)), []).append(value)
    return {s: sum(v) / len(v) for s, v in values.items()}


def paired_reduction(
    members: Sequence[dict[str, Any]], control: Sequence[dict[str, Any]], metric: str
) -> tuple[float, float, int] | None:
    """The reduction ``100 (1 - policy / control)`` of ``metric`` per scenario seed both ran
    (each side's runs averaged first), as ``(mean, 95 % half-width, scenarios)``; None without a
    shared scenario."""
    mine, base = seed_means(members, metric), seed_means(control, metric)
    values = [100.0 * (1.0 - mine[s] / base[s]) for s in sorted(mine) if base.get(s)]
    return (*mean_ci(values), len(values)) if values else None


def aggregate(rows: Sequence[dict[str, Any]]) -> dict[Key, dict[str, Any]]:
    """``(map, policy label, horizon) -> {metric: (mean, ci, n)}`` (module docstring)."""
    groups: dict[Key, list[dict[str, Any]]] = {}
    for row in rows:
        c = row["config"]
        groups.setdefault((c["map"], policy_label(c), c.get("horizon")), []).append(row)
    out: dict[Key, dict[str, Any]] = {}
    for key, members in groups.items():
        stats: dict[str, Any] = {}
        for metric, _, factor in (*METRICS, BLOCKED):
            values = scenario_means(members, metric, factor)
            stats[metric] = (*mean_ci(values), len(values)) if values else None
        out[key] = stats
    return out


def paired_mpt(rows: Sequence[dict[str, Any]]) -> dict[str, dict[Key, tuple[float, float, int]]]:
    """Per control of :data:`PAIRED`, ``(map, policy label, horizon) -> (mean, ci, n)``: each
    group's MPT reduction against the control on the same map, paired per scenario seed
    (:func:`paired_reduction`). The control itself and groups without a shared seed are left
    out, and so is a control without rows."""
    groups: dict[Key, list[dict[str, Any]]] = {}
    for row in rows:
        c = row["config"]
        groups.setdefault((c["map"], policy_label(c), c.get("horizon")), []).append(row)
    out: dict[str, dict[Key, tuple[float, float, int]]] = {}
    for control, _ in PAIRED:
        for key, members in groups.items():
            base = groups.get((key[0], control, None))
            if base is None or key[1] == control:
                continue
            stat = paired_reduction(members, base, "mpt_min")
            if stat is not None:
                out.setdefault(control, {})[key] = stat
    return out


def _paired_marks(
    stats: dict[Key, tuple[float, float, int]], keys: Sequence[Key]
) -> dict[Key, str]:
    """Best and second of the ranked (non-reference) keys by the highest reduction."""
    ranked = [k for k in keys if k in stats and not _is_reference(k[1])]
    return dict(zip(ranked, mark_best([-stats[k][0] for k in ranked]), strict=True))


TRUNCATED_MARK = " †"
TRUNCATED_NOTE = "† some runs of this cell were cut before every task was delivered.\n"


def truncated(rows: Sequence[dict[str, Any]]) -> set[Key]:
    """The ``(map, policy label, horizon)`` groups with a run that did not deliver every task."""
    cut = set()
    for row in rows:
        m, c = row["metrics"], row["config"]
        if m.get("truncated") or m.get("tasks_delivered", 0) < m.get("tasks_total", 0):
            cut.add((c["map"], policy_label(c), c.get("horizon")))
    return cut


def stat_cell(
    stat: tuple[float, float, int] | None, n_max: int, mark: str, cut: bool = False
) -> Cell:
    """``mean ± half-width`` (just the mean for one sample), ``(n=k)`` when samples are
    missing."""
    if stat is None:
        return Cell("-")
    mean, _, n = stat
    text = plus_minus(stat, 2)
    if n < n_max:
        text += f" (n={n})"
    if cut:
        text += TRUNCATED_MARK
    return Cell(text, mean, mark)


def n_max(agg: dict[Key, dict[str, Any]]) -> int:
    return max((st[2] for v in agg.values() for st in v.values() if st is not None), default=0)


def _is_reference(label: str) -> bool:
    return label.split(" ")[0] in REFERENCE_POLICIES


def render_table3(
    rows: Sequence[dict[str, Any]], maps: Sequence[str]
) -> tuple[list[str], list[list[Cell | str]]]:
    """Table III as the paper lays it out: a row per metric and policy, a column per map and
    horizon (``-`` for the policies without one); mean ± 95 % interval; per metric and map the
    best non-reference cell bold, the second underlined."""
    agg = aggregate(rows)
    most = n_max(agg)
    cut = truncated(rows)
    labels = sorted({k[1] for k in agg}, key=policy_order)
    header = ["Metric", "Policy"]
    columns: list[tuple[str, int | None]] = []
    for m in maps:
        hs = sorted({k[2] for k in agg if k[0] == m and k[2] is not None})
        columns += [(m, None)] + [(m, h) for h in hs]
        header += [f"{m} -"] + [f"{m} h={h}" for h in hs]
    body: list[list[Cell | str]] = []
    for metric, title, _ in metrics_for(rows):
        grid: dict[tuple[str, tuple[str, int | None]], tuple[float, float, int]] = {}
        for label in labels:
            for col in columns:
                stat = agg.get((col[0], label, col[1]), {}).get(metric)
                if stat is not None:
                    grid[(label, col)] = stat
        marks: dict[tuple[str, tuple[str, int | None]], str] = {}
        for m in maps:
            keys = [k for k in grid if k[1][0] == m and not _is_reference(k[0])]
            for k, mark in zip(keys, mark_best([grid[k][0] for k in keys]), strict=True):
                marks[k] = mark
        for i, label in enumerate(labels):
            line: list[Cell | str] = [title if i == 0 else "", label]
            for col in columns:
                stat = grid.get((label, col))
                if stat is None:
                    line.append(Cell(""))
                    continue
                mark = "reference" if _is_reference(label) else marks.get((label, col), "")
                line.append(stat_cell(stat, most, mark, (col[0], label, col[1]) in cut))
            body.append(line)
    paired = paired_mpt(rows)
    for control, title in PAIRED:
        stats = paired.get(control, {})
        if not stats:
            continue
        seeds = max(st[2] for st in stats.values())
        shown = [label for label in labels if any(k[1] == label for k in stats)]
        best: dict[Key, str] = {}
        for m in maps:
            best.update(_paired_marks(stats, [k for k in stats if k[0] == m]))
        for i, label in enumerate(shown):
            line = [title if i == 0 else "", label]
            for col in columns:
                key = (col[0], label, col[1])
                if key not in stats:
                    line.append(Cell(""))
                    continue
                mark = "reference" if _is_reference(label) else best.get(key, "")
                line.append(stat_cell(stats[key], seeds, mark))
            body.append(line)
    return header, body


def render_table4(rows: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[Cell | str]]]:
    """Table IV: a row per policy, ERR, ERR (pickup), MPT and MTR; the bounds and greedy are
    reference rows, the others ranked."""
    agg = aggregate(rows)
    most = n_max(agg)
    cut = truncated(rows)
    keys = sorted(agg, key=lambda k: (policy_order(k[1]), k[2] or 0))
    shown = metrics_for(rows)
    paired = paired_mpt(rows)
    controls = [(c, title) for c, title in PAIRED if paired.get(c)]
    header = ["Policy"] + [title for _, title, _ in shown] + [title for _, title in controls]
    ranked = [k for k in keys if not _is_reference(k[1])]
    marks: dict[str, dict[Key, str]] = {}
    for metric, _, _ in shown:
        scored = [k for k in ranked if agg[k][metric] is not None]
        marks[metric] = dict(
            zip(scored, mark_best([agg[k][metric][0] for k in scored]), strict=True)
        )
    body: list[list[Cell | str]] = []
    for k in keys:
        line: list[Cell | str] = [k[1] + (f" h={k[2]}" if k[2] else "")]
        for metric, _, _ in shown:
            mark = "reference" if _is_reference(k[1]) else marks[metric].get(k, "")
            line.append(stat_cell(agg[k][metric], most, mark, k in cut))
        for control, _ in controls:
            stats = paired[control]
            seeds = max(st[2] for st in stats.values())
            mark = "reference" if _is_reference(k[1]) else _paired_marks(stats, keys).get(k, "")
            line.append(stat_cell(stats[k], seeds, mark) if k in stats else Cell("-"))
        body.append(line)
    return header, body


def table_records(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The aggregated numbers of Tables III / IV for the JSON file (not rounded)."""
    records = []
    paired = paired_mpt(rows)
    for (map_name, label, horizon), stats in sorted(
        aggregate(rows).items(), key=lambda kv: (kv[0][0], policy_order(kv[0][1]), kv[0][2] or 0)
    ):
        record: dict[str, Any] = {"map": map_name, "policy": label, "horizon": horizon}
        for metric, _, factor in metrics_for(rows):
            stat = stats[metric]
            unit = "percent" if factor == 100.0 else "min"
            record[metric] = (
                None
                if stat is None
                else {"mean": stat[0], "ci95": stat[1], "n": stat[2], "unit": unit}
            )
        for control, _ in PAIRED:
            pair = paired.get(control, {}).get((map_name, label, horizon))
            record[f"mpt_vs_{control.split('-')[0]}_pct"] = (
                None
                if pair is None
                else {"mean": pair[0], "ci95": pair[1], "n": pair[2], "unit": "percent"}
            )
        records.append(record)
    return records


def provenance_note(rows: Sequence[dict[str, Any]]) -> str:
    """Which code made these rows; a warning when the rows come from several commits."""
    commits = sorted({str(r.get("git_commit", "unknown")) for r in rows})
    versions = sorted({str(r.get("version", "unknown")) for r in rows})
    note = f"{len(rows)} cells; version {', '.join(versions)}; commit {', '.join(commits)}"
    if len(commits) > 1:
        note += (
            " (**warning: cells from several commits**: the table mixes their results; check "
            "that no change between them alters a cell, or remove the store to recompute)"
        )
    return note + "\n"


def write_table(
    out: Path,
    stem: str,
    title: str,
    table: tuple[list[str], list[list[Any]]],
    rows: Sequence[dict[str, Any]],
    records: list[dict[str, Any]],
    left: int = 2,
    note: str | None = None,
) -> str:
    """Writes ``stem``.md (Markdown), .csv (the same table, every row complete) and .json (the
    numbers unrounded, with the provenance); returns the Markdown."""
    header, body = table
    if note is None:
        note = (
            "Mean ± 95 % interval (Student t) over the scenarios of each cell (each scenario's "
            "runs averaged first); lower is better; best **bold**, second <u>underlined</u>, "
            "reference rows in *italics*.\n"
            if stem != "table2"
            else "Lower is better; best **bold**, second <u>underlined</u> per data set, "
            "statistical reference rows in *italics*.\n"
        )
    md = f"## {title}\n\n" + markdown_table(header, body, left=left)
    if any(isinstance(c, Cell) and c.text.endswith(TRUNCATED_MARK) for row in body for c in row):
        note += TRUNCATED_NOTE
    md += "\n" + note + "\n" + provenance_note(rows)
    (out / f"{stem}.md").write_text(md)
    plain = []
    carried = [""] * left
    for row in body:
        texts = [c.text if isinstance(c, Cell) else c for c in row]
        carried = [t or carried[i] for i, t in enumerate(texts[:left])]
        plain.append(carried + texts[left:])
    (out / f"{stem}.csv").write_text(csv_table(header, plain))
    payload = {
        "title": title,
        "results": records,
        "cells": len(rows),
        "commits": sorted({str(r.get("git_commit")) for r in rows}),
    }
    (out / f"{stem}.json").write_text(json.dumps(payload, indent=2))
    return md
