"""Table VI, the Hybrid-KM ablation: each change of the redesign measured on its own.

The paper's first version of Hybrid-KM (``v0``) held robots locked into their sector for the
forecast horizon, placed every predicted task at the sector centre and due at once, and sent a
robot whenever the paper's cost was below a fixed ``stay_cost``; it planned with robots free now
only. The redesign changes six things, each a :class:`~allocators.hybrid_km.HybridKMConfig`
flag (:data:`CHANGES`). The table runs, on the same scenarios (moderate load by default), ``v0``,
``v0`` plus each change alone, the full redesign, and the full redesign minus each change,
for ``hybrid-km`` with a predictor fitted on history (historical-average by default: no
training, so the table isolates the allocator) and for ``oracle-km``; every MPT is also given as
the reduction against ``null-km`` on the same scenario (paired, as in Table V).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from benchmarks.tables.formatting import Cell, mean_ci
from benchmarks.tables.render import scenario_means

ABLATION_HORIZON = 10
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


def plan_table6(
    maps: Sequence[str],
    seeds: Sequence[int],
    load: str,
    predictor: str,
    history_days: float,
) -> list[dict[str, Any]]:
    """The simulate cells of Table VI (null-km once per scenario, then every variant)."""
    from benchmarks.tables.cells import simulate_cell

    cells = []
    for map_name in maps:
        for seed in seeds:
            base = simulate_cell("6", map_name, seed, load)
            cells.append({**base, "policy": "null-km"})
            for label, options in variants().items():
                for policy in ("hybrid-km", "oracle-km"):
                    cell = {
                        **base,
                        "policy": policy,
                        "horizon": ABLATION_HORIZON,
                        "variant": label,
                        # The paper's slot formulation, whose changes the table measures.
                        "options": {**options, "floor": "none"},
                    }
                    if policy == "hybrid-km":
                        cell.update(predictor=predictor, history_days=history_days)
                    cells.append(cell)
    return cells


def render_table6(
    rows: Sequence[dict[str, Any]], maps: Sequence[str]
) -> tuple[list[str], list[list[Cell | str]], list[dict[str, Any]]]:
    """Rows per variant and policy; per map MPT (min), its paired reduction against null-km
    (%) and MTR (%)."""
    null = null_mpt(rows)
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for row in rows:
        c = row["config"]
        if c["policy"] != "null-km":
            name = c["policy"] if c["policy"] != "hybrid-km" else f"hybrid-km ({c['predictor']})"
            groups.setdefault((c["variant"], name, c["map"]), []).append(row)
    header = ["Variant", "Policy"]
    for m in maps:
        header += [f"{m} MPT (min)", f"{m} vs null-km (%)", f"{m} MTR (%)"]
    body: list[list[Cell | str]] = []
    records: list[dict[str, Any]] = []
    names = sorted({k[1] for k in groups})
    for label in variants():
        for i, name in enumerate(names):
            line: list[Cell | str] = [label if i == 0 else "", name]
            record: dict[str, Any] = {"variant": label, "policy": name}
            for m in maps:
                cells, record[m] = paired_map_stats(groups.get((label, name, m), []), null, m)
                line += cells
            body.append(line)
            records.append(record)
    return header, body, records


def null_mpt(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, int], float]:
    """``(map, seed) -> MPT`` of the null-km rows: the control each paired reduction divides by."""
    return {
        (r["config"]["map"], int(r["config"]["seed"])): r["metrics"]["mpt_min"]
        for r in rows
        if r["config"]["policy"] == "null-km"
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
