"""Table VI, the Hybrid-KM ablation: each change of the redesign measured on its own.

The paper's first version of Hybrid-KM (``v0``) held robots locked into their sector for the
forecast horizon, placed every predicted task at the sector centre and due at once, and sent a
robot whenever the paper's cost was below a fixed ``stay_cost``; it planned with robots free now
only. The redesign changes six things, each a :class:`~allocators.hybrid_km.HybridKMConfig`
flag (:data:`CHANGES`). The table runs, on the same scenarios (moderate load by default), ``v0``,
``v0`` plus each change alone, the full redesign, and the full redesign minus each change,
for ``hybrid-km`` with a predictor fitted on history (historical-average by default: no
training, so the table isolates the allocator) and for ``oracle-km``. These variants all plan
with the paper's slots (``floor=none``); the last row, :data:`DWELL_VARIANT`, is the package's
default Hybrid-KM, whose floor is dwell-km's plan. ``dwell-km`` runs once per scenario beside
``null-km``, and every MPT is also given as the reduction against each of them on the same
scenario (paired, as in Table V): against ``null-km`` a gain of dispersion and foresight
together, against ``dwell-km`` what the forecast adds over the best plan without one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from benchmarks.tables.formatting import Cell, mean_ci
from benchmarks.tables.render import scenario_means

ABLATION_HORIZON = 10
CONTROLS = ("null-km", "dwell-km")  # each runs once per scenario; every MPT is paired with both
DWELL_VARIANT = "default (dwell floor)"  # hybrid-km as it ships: no floor override
CHANGES: dict[str, dict[str, Any]] = {
    "no sector lock": {"sector_lock": False},
    "own hold (600 s)": {"hold_s": 600.0},
    "slots placed in time": {"slot_timing": True},
    "anchor nodes": {"placement": "anchors"},
    "expected-saving gate": {"saving_gate": True, "alpha": 0.1, "sigma": 0.05},
    "loaded robots planned": {"plan_loaded": True},
}
V0: dict[str, Any] = {
    "sector_lock": True,
    "hold_s": None,
    "slot_timing": False,
    "placement": "centre",
    "saving_gate": False,
    "alpha": 0.5,
    "sigma": 0.2,
    "plan_loaded": False,
}


def variants() -> dict[str, dict[str, Any]]:
    """Variant label -> HybridKMConfig overrides, in table order."""
    out: dict[str, dict[str, Any]] = {"v0 (paper's first version)": dict(V0)}
    for name, change in CHANGES.items():
        out[f"v0 + {name}"] = {**V0, **change}
    out["full redesign"] = {}
    for name, change in CHANGES.items():
        out[f"full - {name}"] = {key: V0[key] for key in change}
    return out


def variant_options(label: str, policy: str = "hybrid-km") -> dict[str, Any]:
    """The options of a variant's cells: the paper's slots (``floor=none``) with the variant's
    overrides; for :data:`DWELL_VARIANT` dwell-km's floor: hybrid-km's default (no option) and
    oracle-km on the same floor (``floor=dwell``; its default is the slots)."""
    if label == DWELL_VARIANT:
        return {} if policy == "hybrid-km" else {"floor": "dwell"}
    return {**variants()[label], "floor": "none"}


def table_variants() -> list[str]:
    """The variant labels in table order: :func:`variants`, then :data:`DWELL_VARIANT`."""
    return [*variants(), DWELL_VARIANT]


def plan_table6(
    maps: Sequence[str],
    seeds: Sequence[int],
    load: str,
    predictor: str,
    history_days: float,
) -> list[dict[str, Any]]:
    """The simulate cells of Table VI (the controls once per scenario, then every variant)."""
    from benchmarks.tables.cells import simulate_cell

    cells = []
    for map_name in maps:
        for seed in seeds:
            base = simulate_cell("6", map_name, seed, load)
            cells += [{**base, "policy": control} for control in CONTROLS]
            for label in table_variants():
                for policy in ("hybrid-km", "oracle-km"):
                    cell = {
                        **base,
                        "policy": policy,
                        "horizon": ABLATION_HORIZON,
                        "variant": label,
                        "options": variant_options(label, policy),
                    }
                    if policy == "hybrid-km":
                        cell.update(predictor=predictor, history_days=history_days)
                    cells.append(cell)
    return cells


def render_table6(
    rows: Sequence[dict[str, Any]], maps: Sequence[str]
) -> tuple[list[str], list[list[Cell | str]], list[dict[str, Any]]]:
    """Rows per variant and policy, after a row for dwell-km (the control variant ``-``); per
    map MPT (min), its paired reductions against null-km and against dwell-km (%) and MTR
    (%)."""
    null, dwell = null_mpt(rows), null_mpt(rows, "dwell-km")
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for row in rows:
        c = row["config"]
        if c["policy"] in CONTROLS:
            if c["policy"] == "dwell-km":
                groups.setdefault(("-", "dwell-km", c["map"]), []).append(row)
            continue
        name = c["policy"] if c["policy"] != "hybrid-km" else f"hybrid-km ({c['predictor']})"
        groups.setdefault((c["variant"], name, c["map"]), []).append(row)
    header = ["Variant", "Policy"]
    for m in maps:
        header += [f"{m} MPT (min)", f"{m} vs null-km (%)", f"{m} vs dwell-km (%)", f"{m} MTR (%)"]
    body: list[list[Cell | str]] = []
    records: list[dict[str, Any]] = []
    names = sorted({k[1] for k in groups if k[0] != "-"})
    lines = [("-", ["dwell-km"])] + [(label, names) for label in table_variants()]
    for label, policies in lines:
        for i, name in enumerate(policies):
            line: list[Cell | str] = [label if i == 0 else "", name]
            record: dict[str, Any] = {"variant": label, "policy": name}
            for m in maps:
                members = groups.get((label, name, m), [])
                cells, record[m] = paired_map_stats(members, null, m)
                vs_dwell = paired_map_stats(members, dwell, m)[1]["vs_null_pct"]
                record[m]["vs_dwell_pct"] = None if name == "dwell-km" else vs_dwell
                shown = "-" if record[m]["vs_dwell_pct"] is None else _fmt(vs_dwell, 1)
                line += [*cells[:2], Cell(shown), cells[2]]
            body.append(line)
            records.append(record)
    return header, body, records


def null_mpt(
    rows: Sequence[dict[str, Any]], control: str = "null-km"
) -> dict[tuple[str, int], float]:
    """``(map, seed) -> MPT`` of the ``control`` rows (null-km by default): what each paired
    reduction divides by."""
    return {
        (r["config"]["map"], int(r["config"]["seed"])): r["metrics"]["mpt_min"]
        for r in rows
        if r["config"]["policy"] == control and r["metrics"].get("mpt_min")
    }


def paired_map_stats(
    members: Sequence[dict[str, Any]], null: dict[tuple[str, int], float], map_name: str
) -> tuple[list[Cell | str], dict[str, Any]]:
    """One policy's rows on one map: the table cells MPT (min), its reduction against null-km
    on the same scenario (%) and MTR (%), and their record (each a mean and 95 % interval over
    the scenarios, None without rows)."""
    mpt = scenario_means(members, "mpt_min", 1.0)
    mtr = scenario_means(members, "mtr", 100.0)
    paired = [
        100.0 * (1.0 - r["metrics"]["mpt_min"] / null[(map_name, int(r["config"]["seed"]))])
        for r in members
        if (map_name, int(r["config"]["seed"])) in null and r["metrics"].get("mpt_min")
    ]
    stats = [mean_ci(v) if v else None for v in (mpt, paired, mtr)]
    cells: list[Cell | str] = [Cell(_fmt(s, d)) for s, d in zip(stats, (2, 1, 2), strict=True)]
    record = {"mpt_min": stats[0], "vs_null_pct": stats[1], "mtr_pct": stats[2], "n": len(mpt)}
    return cells, record


def _fmt(stat: tuple[float, float] | None, digits: int) -> str:
    if stat is None:
        return "-"
    mean, ci = stat
    return f"{mean:.{digits}f} ± {ci:.{digits}f}" if ci else f"{mean:.{digits}f}"
