"""Table V, the headroom sweep: how much foresight buys as the load grows (DESIGN 7).

For each preset and each load of :data:`~warehouse_env.world.layouts.LOADS` (classic-km about 60,
75, 90 and 95 % busy), the same scenarios run under ``classic-km`` (whose utilisation names the
load), ``null-km`` (the control: Hybrid-KM's matcher with no forecast), ``dwell-km`` (the best
policy without foresight: null-km plus home positions planned from the history), ``oracle-km`` and
``clairvoyant-km`` (the bounds) and ``hybrid-km`` with each predictor asked for (by default
historical-average and the sweep's learned predictor, fitted on each scenario's past at that
load). The table gives, per map and load, the measured utilisation of classic-km, null-km's MPT,
and each policy's **reduction against null-km** of MPT and of ERR (pickup), ``100 * (1 -
policy / null-km)``, paired: computed per scenario (its runs averaged first), then the mean and
95 % interval over the scenarios; beside it the MPT reduction against dwell-km, paired the same
way, which is what a forecast adds over dwelling. ``table5_headroom.png`` plots the MPT reduction
against utilisation, one panel per map.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.labels import policy_label
from benchmarks.tables.formatting import Cell, mean_ci, plus_minus
from benchmarks.tables.render import paired_reduction, scenario_means

HEADROOM_LOADS = ("light", "moderate", "heavy", "saturated")
HEADROOM_HORIZON = 10
FORESIGHT = ("oracle-km", "clairvoyant-km")
CONTROLS = ("classic-km", "null-km", "dwell-km")  # no horizon; dwell-km also a row of its own
REDUCED = (("mpt_min", "MPT"), ("err_pickup", "ERR (pickup)"))


def plan_table5(
    maps: Sequence[str],
    loads: Sequence[str],
    seeds: Sequence[int],
    predictors: Sequence[str],
    learned: dict[str, bool],
    train_cell: Any,
    history_days: float,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(train cells, simulate cells)`` of Table V.

    Args:
        train_cell: ``(map, seed, predictor, load) -> train cell`` of the sweep's scale.
    """
    from benchmarks.tables.cells import checkpoint_path, simulate_cell

    trains, sims = [], []
    for map_name in maps:
        for load in loads:
            for seed in seeds:
                base = simulate_cell("5", map_name, seed, load)
                sims += [{**base, "policy": p} for p in CONTROLS]
                sims += [{**base, "policy": p, "horizon": HEADROOM_HORIZON} for p in FORESIGHT]
                for name in predictors:
                    cell = {
                        **base,
                        "policy": "hybrid-km",
                        "predictor": name,
                        "horizon": HEADROOM_HORIZON,
                        "history_days": history_days,
                    }
                    if learned[name]:
                        train = train_cell(map_name, seed, name, load)
                        trains.append(train)
                        cell["checkpoint"] = str(checkpoint_path(Path("."), train))
                    sims.append(cell)
    return trains, sims


def reductions(
    rows: Sequence[dict[str, Any]],
) -> dict[tuple[str, str], dict[str, Any]]:
    """Per ``(map, load)``: classic-km's utilisation, null-km's MPT, and per policy label the
    paired reductions ``{metric: (mean, ci, n)}`` against null-km and ``vs_dwell`` (MPT against
    dwell-km; None for dwell-km itself or without its rows) (module docstring)."""
    groups: dict[tuple[str, str], dict[str, list[dict[str, Any]]]] = {}
    for row in rows:
        c = row["config"]
        groups.setdefault((c["map"], c.get("load", "moderate")), {}).setdefault(
            policy_label(c), []
        ).append(row)
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for key, by_label in groups.items():
        entry: dict[str, Any] = {"policies": {}}
        classic = by_label.get("classic-km", [])
        util = scenario_means(classic, "utilisation", 100.0)
        entry["utilisation"] = (*mean_ci(util), len(util)) if util else None
        null = by_label.get("null-km", [])
        dwell = by_label.get("dwell-km", [])
        null_mpt = scenario_means(null, "mpt_min", 1.0)
        entry["null_mpt"] = (*mean_ci(null_mpt), len(null_mpt)) if null_mpt else None
        for label, members in by_label.items():
            if label in ("classic-km", "null-km"):
                continue
            stats: dict[str, Any] = {
                metric: paired_reduction(members, null, metric) for metric, _ in REDUCED
            }
            stats["vs_dwell"] = (
                paired_reduction(members, dwell, "mpt_min") if label != "dwell-km" else None
            )
            mtr = scenario_means(members, "mtr", 100.0)
            stats["mtr"] = (*mean_ci(mtr), len(mtr)) if mtr else None
            entry["policies"][label] = stats
        out[key] = entry
    return out


def render_table5(
    rows: Sequence[dict[str, Any]], maps: Sequence[str], loads: Sequence[str]
) -> tuple[list[str], list[list[Cell | str]], list[dict[str, Any]]]:
    """Table V as header, rows and JSON records: a row per map, load and foresight policy."""
    data = reductions(rows)
    header = [
        "Map",
        "Load",
        "classic-km util (%)",
        "null-km MPT (min)",
        "Policy",
        "MPT reduction (%)",
        "MPT vs dwell-km (%)",
        "ERR (pickup) reduction (%)",
        "MTR (%)",
    ]
    body: list[list[Cell | str]] = []
    records: list[dict[str, Any]] = []
    for map_name in maps:
        for load in loads:
            entry = data.get((map_name, load))
            if entry is None:
                continue
            first = True
            for label in sorted(entry["policies"], key=_order):
                stats = entry["policies"][label]
                body.append(
                    [
                        map_name if first else "",
                        load if first else "",
                        Cell(plus_minus(entry["utilisation"], 1) if first else ""),
                        Cell(plus_minus(entry["null_mpt"], 2) if first else ""),
                        label,
                        Cell(plus_minus(stats["mpt_min"], 1)),
                        Cell(plus_minus(stats["vs_dwell"], 1)),
                        Cell(plus_minus(stats["err_pickup"], 1)),
                        Cell(plus_minus(stats["mtr"], 2)),
                    ]
                )
                first = False
                records.append(
                    {
                        "map": map_name,
                        "load": load,
                        "policy": label,
                        "classic_utilisation": _record(entry["utilisation"]),
                        "null_mpt_min": _record(entry["null_mpt"]),
                        "mpt_reduction_pct": _record(stats["mpt_min"]),
                        "mpt_vs_dwell_pct": _record(stats["vs_dwell"]),
                        "err_pickup_reduction_pct": _record(stats["err_pickup"]),
                        "mtr_pct": _record(stats["mtr"]),
                    }
                )
    return header, body, records


def _order(label: str) -> tuple[int, str]:
    for i, prefix in enumerate(("dwell-km", "hybrid-km", "oracle-km", "clairvoyant-km")):
        if label.startswith(prefix):
            return (i, label)
    return (4, label)


def _record(stat: tuple[float, float, int] | None) -> dict[str, float] | None:
    return None if stat is None else {"mean": stat[0], "ci95": stat[1], "n": stat[2]}


def plot_table5(rows: Sequence[dict[str, Any]], maps: Sequence[str], path: Path) -> None:
    """MPT reduction against null-km versus classic-km's utilisation, one panel per map."""
    from benchmarks.plots import pyplot, save_figure

    data = reductions(rows)
    plt = pyplot()
    fig, axes = plt.subplots(1, len(maps), figsize=(4.4 * len(maps), 3.8), squeeze=False)
    for j, map_name in enumerate(maps):
        ax = axes[0, j]
        points = {k[1]: v for k, v in data.items() if k[0] == map_name and v["utilisation"]}
        labels = sorted({lab for v in points.values() for lab in v["policies"]}, key=_order)
        for label in labels:
            xs, ys, es = [], [], []
            for entry in sorted(points.values(), key=lambda v: v["utilisation"][0]):
                stat = entry["policies"].get(label, {}).get("mpt_min")
                if stat is not None:
                    xs.append(entry["utilisation"][0])
                    ys.append(stat[0])
                    es.append(stat[1])
            style = "--" if label.startswith(FORESIGHT) else "-"
            ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, ls=style, label=label)
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.set_title(f"{map_name}: MPT reduction vs null-km")
        ax.set_xlabel("classic-km utilisation (%)")
        ax.set_ylabel("reduction (%)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    save_figure(fig, path)
