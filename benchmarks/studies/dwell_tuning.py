"""Choosing dwell-km's settings: a grid of home-position plans on the tuning seeds.

``python -m benchmarks.studies.dwell_tuning [--maps small middle large] [--seeds 0 1 ... 9]
[--load moderate] [--grid rule=sqrt,per_sector=2 ...] [--workers 2]
[--out results/dwell-tuning]`` runs ``null-km`` and ``dwell-km`` at every setting of the grid
(:class:`~warehouse_env.sim.dwell_plan.DwellConfig` fields, ``key=value`` joined by commas; the
default grid is :data:`DEFAULT_GRID`) on the same scenarios, through a resumable results store
(``OUT/results.jsonl``), and writes ``dwell-tuning.md`` / ``.json``: per map and setting, the
mean MPT, its paired reduction against null-km and the MTR, best first by the mean reduction
over the maps. The tuning seeds are 0-9: every figure reported for dwell-km is on seeds 10 and
up, which this study never reads.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from benchmarks.tables.formatting import Cell, markdown_table
from benchmarks.tables.render import provenance_note, rows_of
from benchmarks.tables.store import ResultsStore
from benchmarks.tables.sweep import run_cells

_CALENDAR_GRID = [
    f"rule={rule},per_sector={k},fleet_share=none,calendar={calendar}"
    for rule in ("proportional", "sqrt", "poisson")
    for k in (1, 2, 3)
    for calendar in ("static", "hour_of_day")
]
DEFAULT_GRID: list[str] = [
    "rule=constant,per_sector=1,placement=uniform",
    "rule=constant,per_sector=2,placement=uniform",
    "rule=constant,per_sector=1",
    "rule=constant,per_sector=2",
    *_CALENDAR_GRID,
    *(
        f"rule={rule},per_sector=2,fleet_share=none,calendar=hour_of_week"
        for rule in ("sqrt", "poisson")
    ),
    *(f"rule=proportional,fleet_share={share}" for share in (0.3, 0.4, 0.5, 0.6)),
]
"""The constant holds (the residual env's, at uniform homes, and at the p-median of past
pickups), the three quota rules at 1, 2 and 3 robots per sector on the static and the hourly
calendar, the hour-of-week calendar at 2 per sector, and the proportional rule at a share of
the fleet (0.3 to 0.6)."""


def parse_setting(text: str) -> dict[str, Any]:
    """``"rule=sqrt,per_sector=2"`` -> ``{"rule": "sqrt", "per_sector": 2}``: the comma-joined
    form of ``simulate --option`` (:func:`benchmarks.cli_args.parse_options`: numbers cast,
    ``none`` is None).

    Raises:
        ValueError: A part without ``=``.
    """
    from benchmarks.cli_args import parse_options

    return parse_options([part for part in text.split(",") if part])


def plan(
    settings: list[dict[str, Any]], maps: list[str], seeds: list[int], load: str
) -> list[dict[str, Any]]:
    """One null-km cell per scenario and one dwell-km cell per scenario and setting."""
    from benchmarks.tables.cells import flow_fields, simulate_cell

    cells = []
    for map_name in maps:
        for seed in seeds:
            base = simulate_cell("dwell-tuning", map_name, seed, load, **flow_fields("wave"))
            cells.append({**base, "policy": "null-km"})
            for options in settings:
                cells.append(
                    {**base, "policy": "dwell-km", "horizon": 10, "options": dict(options)}
                )
    return cells


def render(
    rows: list[dict[str, Any]], settings: list[dict[str, Any]], maps: list[str]
) -> tuple[list[str], list[list[Cell | str]], list[dict[str, Any]]]:
    """Rows per setting, best first by the mean paired reduction over the maps; per map MPT
    (min), its paired reduction against null-km (%) and MTR (%)."""
    from benchmarks.tables.ablation import null_mpt, paired_map_stats

    null = null_mpt(rows)
    header = ["setting"]
    for m in maps:
        header += [f"{m} MPT (min)", f"{m} vs null-km (%)", f"{m} MTR (%)"]
    lines: list[tuple[float, list[Cell | str], dict[str, Any]]] = []
    for options in settings:
        line: list[Cell | str] = [_label(options)]
        record: dict[str, Any] = {"setting": options}
        gains = []
        for m in maps:
            mine = [
                r
                for r in rows
                if r["config"]["policy"] == "dwell-km"
                and r["config"]["map"] == m
                and r["config"].get("options") == options
            ]
            cells, record[m] = paired_map_stats(mine, null, m)
            line += cells
            reduction = (record[m] or {}).get("vs_null_pct")
            gains.append(reduction[0] if reduction else float("-inf"))
        record["mean_vs_null_pct"] = sum(gains) / len(gains) if gains else float("-inf")
        lines.append((record["mean_vs_null_pct"], line, record))
    lines.sort(key=lambda item: -item[0])
    return header, [line for _, line, _ in lines], [record for _, _, record in lines]


def _label(options: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in options.items())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", nargs="+", default=["small", "middle", "large"])
    parser.add_argument("--seeds", nargs="+", type=int, default=list(range(10)))
    parser.add_argument("--load", default="moderate")
    parser.add_argument(
        "--grid",
        nargs="+",
        default=DEFAULT_GRID,
        metavar="KEY=VALUE,...",
        help="dwell-km settings (DwellConfig fields); default: the module's DEFAULT_GRID",
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="results/dwell-tuning")
    args = parser.parse_args(argv)
    from warehouse_env.sim.dwell_plan import DwellConfig

    settings = [parse_setting(text) for text in args.grid]
    for options in settings:
        DwellConfig(**options)  # fails here, with the field named, before any episode runs
    if any(seed >= 10 for seed in args.seeds):
        print("note: seeds 10 and up are the reporting seeds; tune on 0-9")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    store = ResultsStore(out / "results.jsonl")
    store.load()
    store.pin_provenance()  # the commit this run starts from, for every cell it adds
    cells = plan(settings, args.maps, args.seeds, args.load)
    report = run_cells(cells, store, out, workers=args.workers, desc="dwell-km settings")
    rows = rows_of(store, cells)
    header, body, records = render(rows, settings, args.maps)
    title = (
        f"## dwell-km settings (load {args.load}, wave flow, horizon 10, tuning seeds "
        f"{', '.join(map(str, args.seeds))})\n\n"
    )
    note = (
        "\nMean ± 95 % interval over the scenarios; 'vs null-km' is the paired MPT reduction "
        "against null-km on the same scenario (higher is better). Best first by the mean "
        "reduction over the maps.\n\n" + provenance_note(rows)
    )
    md = title + markdown_table(header, body, left=1) + note
    (out / "dwell-tuning.md").write_text(md)
    (out / "dwell-tuning.json").write_text(json.dumps(records, indent=2))
    print(md)
    if report.failed:
        raise SystemExit(f"{len(report.failed)} cell(s) failed; rerun to retry them")


if __name__ == "__main__":
    main()
