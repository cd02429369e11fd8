"""The sweep around an operating point of Hybrid-KM: one knob, its MPT gain and its MTR.

``python -m benchmarks.studies.operating_point --knob misguide_weight --values 1 3 6 12
[--predictor historical-average] [--maps small middle large] [--seeds 10 11 12]
[--load moderate] [--out results/operating-point]`` runs ``null-km`` and ``hybrid-km`` (the
predictor fitted on each scenario's past) at every value of one
:class:`~allocators.hybrid_km.HybridKMConfig` field, on the same scenarios, and writes
``KNOB.md`` / ``KNOB.json``: per map and value, the mean MPT, its paired reduction against
null-km and the MTR. Cells go into a resumable results store (``OUT/results.jsonl``), like the
tables'. A default is an operating point on the trade-off this table shows (misguided trips
against pickup time), and the table is the reason written down.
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


def plan(
    knob: str, values: list[Any], maps: list[str], seeds: list[int], load: str, predictor: str
) -> list[dict[str, Any]]:
    """One null-km cell per scenario and one hybrid-km cell per scenario and value."""
    from benchmarks.tables.cells import simulate_cell

    cells = []
    for map_name in maps:
        for seed in seeds:
            base = simulate_cell("operating-point", map_name, seed, load)
            cells.append({**base, "policy": "null-km"})
            for value in values:
                cells.append(
                    {
                        **base,
                        "policy": "hybrid-km",
                        "predictor": predictor,
                        "horizon": 10,
                        "history_days": 7.0,
                        "options": {knob: value, "floor": "none"},  # the slot formulation
                    }
                )
    return cells


def render(
    rows: list[dict[str, Any]], knob: str, values: list[Any], maps: list[str]
) -> tuple[list[str], list[list[Cell | str]], list[dict[str, Any]]]:
    """Rows per value; per map MPT (min), its paired reduction against null-km (%), MTR (%)."""
    from benchmarks.tables.ablation import null_mpt, paired_map_stats

    null = null_mpt(rows)
    header = [knob]
    for m in maps:
        header += [f"{m} MPT (min)", f"{m} vs null-km (%)", f"{m} MTR (%)"]
    body: list[list[Cell | str]] = []
    records = []
    for value in values:
        line: list[Cell | str] = [str(value)]
        record: dict[str, Any] = {knob: value}
        for m in maps:
            mine = [
                r
                for r in rows
                if r["config"]["policy"] == "hybrid-km"
                and r["config"]["map"] == m
                and r["config"]["options"].get(knob) == value
            ]
            cells, record[m] = paired_map_stats(mine, null, m)
            line += cells
        body.append(line)
        records.append(record)
    return header, body, records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--knob", default="misguide_weight", help="a HybridKMConfig field")
    parser.add_argument("--values", nargs="+", required=True)
    parser.add_argument("--predictor", default="historical-average")
    parser.add_argument("--maps", nargs="+", default=["small", "middle", "large"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[10, 11, 12])
    parser.add_argument("--load", default="moderate")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="results/operating-point")
    args = parser.parse_args()
    from allocators.hybrid_config import HybridKMConfig

    if args.knob not in HybridKMConfig.__dataclass_fields__:
        raise SystemExit(f"--knob {args.knob!r} is not a HybridKMConfig field")
    from benchmarks.simulate import parse_options

    values = [parse_options([f"value={v}"])["value"] for v in args.values]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    store = ResultsStore(out / "results.jsonl")
    store.load()
    cells = plan(args.knob, values, args.maps, args.seeds, args.load, args.predictor)
    report = run_cells(cells, store, out, workers=args.workers, desc=args.knob)
    rows = rows_of(store, cells)
    header, body, records = render(rows, args.knob, values, args.maps)
    title = (
        f"## hybrid-km ({args.predictor}) against {args.knob} (load {args.load}, "
        f"seeds {', '.join(map(str, args.seeds))})\n\n"
    )
    note = (
        "\nMean ± 95 % interval over the scenarios; 'vs null-km' is the paired MPT reduction "
        "against null-km on the same scenario (higher is better).\n\n" + provenance_note(rows)
    )
    md = title + markdown_table(header, body, left=1) + note
    (out / f"{args.knob}.md").write_text(md)
    (out / f"{args.knob}.json").write_text(json.dumps(records, indent=2))
    print(md)
    if report.failed:
        raise SystemExit(f"{len(report.failed)} cell(s) failed; rerun to retry them")


if __name__ == "__main__":
    main()
