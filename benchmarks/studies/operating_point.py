"""The sweep around an operating point of Hybrid-KM: one knob, its MPT gain and its MTR.

``python -m benchmarks.studies.operating_point --knob misguide_weight --values 1 3 6 12
[--predictor historical-average] [--maps small middle large] [--seeds 10 11 12] [--load
moderate] [--floor none] [--flow wave] [--epochs 1] [--out results/operating-point]`` runs
``null-km``, ``dwell-km`` and ``hybrid-km`` (the predictor fitted on each scenario's past for
``--epochs``; ``flow-oracle``: the scenario's own wave flow, a bound) at every value of one
knob, on the same scenarios, and writes ``KNOB.md`` / ``KNOB.json``: per map and value, the
mean MPT, its paired reduction against null-km and dwell-km, and the MTR. With ``--floor
none`` (the default) hybrid-km plans with the paper's slots and the knob is a
:class:`~allocators.hybrid_config.HybridKMConfig` field; with ``--floor dwell`` it is hybrid-km
as it ships (dwell-km's plan from the forecast), the knob a
:class:`~warehouse_env.sim.dwell_plan.DwellConfig` field. ``dwell-km`` runs on every scenario
whatever the floor. Cells go into a resumable results store (``OUT/results.jsonl``), like the
tables'. A default is an operating point on the trade-off this table shows (misguided trips
against pickup time), and the table is the reason written down.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from benchmarks.cli_args import TRAIN_LOSSES, positive_int
from benchmarks.tables.formatting import Cell, markdown_table
from benchmarks.tables.render import provenance_note, rows_of
from benchmarks.tables.store import ResultsStore
from benchmarks.tables.sweep import run_cells
from warehouse_env.flow.common import FLOWS


def plan(
    knob: str,
    values: list[Any],
    maps: list[str],
    seeds: list[int],
    load: str,
    predictor: str,
    floor: str = "none",
    flow: str = "wave",
    epochs: int = 1,
    train_loss: str | None = None,
) -> list[dict[str, Any]]:
    """The cells of the sweep.

    One null-km and one dwell-km cell per scenario (the controls: a gain of foresight is what
    hybrid-km adds over dwell-km, whatever its floor), and one hybrid-km cell per scenario and
    value, on the task flow ``flow`` (a cell without a flow field is a Poisson one: the sweeps
    stored before this option ran the legacy flow). A learned predictor is fitted in place for
    ``epochs`` epochs (a cell says ``train_epochs`` only when it is not 1, the budget of every
    sweep stored before the option), with ``train_loss``: by default MSE on the dwell floor (as
    it ships) and MAE with the slots (the cells stored before the option say no loss, and were
    MAE fits).
    """
    if train_loss is not None and train_loss not in TRAIN_LOSSES:
        raise ValueError(f"train_loss must be one of {', '.join(TRAIN_LOSSES)}; got {train_loss!r}")
    loss = train_loss or ("mse" if floor == "dwell" else "mae")
    from benchmarks.tables.cells import flow_fields, simulate_cell

    if floor not in ("none", "dwell"):
        raise ValueError(f"floor must be 'none' or 'dwell'; got {floor!r}")
    cells = []
    for map_name in maps:
        for seed in seeds:
            base = simulate_cell("operating-point", map_name, seed, load, **flow_fields(flow))
            cells.append({**base, "policy": "null-km"})
            cells.append({**base, "policy": "dwell-km"})  # the control without foresight
            for value in values:
                cells.append(
                    {
                        **base,
                        "policy": "hybrid-km",
                        "predictor": predictor,
                        "horizon": 10,
                        "history_days": 7.0,
                        # floor none: the slot formulation; no key: the default, dwell-km's floor
                        "options": {knob: value, **({"floor": "none"} if floor == "none" else {})},
                        # on the dwell floor a learned predictor fits the mean, as it ships
                        **({"train_loss": loss} if floor == "dwell" or loss != "mae" else {}),
                        **({"train_epochs": epochs} if epochs != 1 else {}),
                    }
                )
    return cells


def render(
    rows: list[dict[str, Any]], knob: str, values: list[Any], maps: list[str]
) -> tuple[list[str], list[list[Cell | str]], list[dict[str, Any]]]:
    """Rows per value; per map MPT (min), its paired reduction against null-km (%), against
    dwell-km (%) when dwell-km's rows are there, MTR (%)."""
    from benchmarks.tables.ablation import null_mpt, paired_map_stats

    null, dwell = null_mpt(rows), null_mpt(rows, "dwell-km")
    header = [knob]
    for m in maps:
        versus = [f"{m} vs dwell-km (%)"] if dwell else []
        header += [f"{m} MPT (min)", f"{m} vs null-km (%)", *versus, f"{m} MTR (%)"]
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
            if dwell:
                dwell_cells, against = paired_map_stats(mine, dwell, m)
                record[m]["vs_dwell_pct"] = against["vs_null_pct"]
                cells = [*cells[:2], dwell_cells[1], cells[2]]
            line += cells
        body.append(line)
        records.append(record)
    return header, body, records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--knob",
        default="misguide_weight",
        help="a HybridKMConfig field (--floor none) or a DwellConfig field (--floor dwell)",
    )
    parser.add_argument(
        "--floor",
        choices=("none", "dwell"),
        default="none",
        help="none: the paper's slots (default); dwell: hybrid-km as it ships, with dwell-km",
    )
    parser.add_argument("--values", nargs="+", required=True)
    parser.add_argument("--predictor", default="historical-average")
    parser.add_argument("--maps", nargs="+", default=["small", "middle", "large"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[10, 11, 12])
    parser.add_argument("--load", default="moderate")
    parser.add_argument(
        "--flow",
        choices=FLOWS,
        default="wave",
        help="the task flow (default wave; poisson: the legacy flow of the stores made before "
        "this option, which ran it without saying so)",
    )
    parser.add_argument(
        "--epochs",
        type=positive_int,
        default=1,
        help="epochs a learned predictor is fitted for on each scenario's past (default 1)",
    )
    parser.add_argument(
        "--train-loss",
        choices=TRAIN_LOSSES,
        default=None,
        help="a learned predictor's loss (default: mse on the dwell floor, mae with the slots)",
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="results/operating-point")
    args = parser.parse_args()
    from allocators.hybrid_config import HybridKMConfig
    from warehouse_env.sim.dwell_plan import DwellConfig

    config = HybridKMConfig if args.floor == "none" else DwellConfig
    if args.knob not in config.__dataclass_fields__:
        raise SystemExit(f"--knob {args.knob!r} is not a {config.__name__} field")
    from benchmarks.cli_args import parse_options

    values = [parse_options([f"value={v}"])["value"] for v in args.values]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    store = ResultsStore(out / "results.jsonl")
    store.load()
    store.pin_provenance()  # the commit this run starts from, for every cell it adds
    cells = plan(
        args.knob,
        values,
        args.maps,
        args.seeds,
        args.load,
        args.predictor,
        args.floor,
        args.flow,
        args.epochs,
        args.train_loss,
    )
    report = run_cells(cells, store, out, workers=args.workers, desc=args.knob)
    rows = rows_of(store, cells)
    header, body, records = render(rows, args.knob, values, args.maps)
    title = (
        f"## hybrid-km ({args.predictor}"
        + (f", {args.epochs} epochs" if args.epochs != 1 else "")
        + f", floor {args.floor}) against {args.knob} (load "
        f"{args.load}, {args.flow} flow, seeds {', '.join(map(str, args.seeds))})\n\n"
    )
    note = (
        "\nMean ± 95 % interval over the scenarios; 'vs null-km' ('vs dwell-km') is the paired "
        "MPT reduction against null-km (dwell-km) on the same scenario (higher is better).\n\n"
        + provenance_note(rows)
    )
    md = title + markdown_table(header, body, left=1) + note
    (out / f"{args.knob}.md").write_text(md)
    (out / f"{args.knob}.json").write_text(json.dumps(records, indent=2))
    print(md)
    if report.failed:
        raise SystemExit(f"{len(report.failed)} cell(s) failed; rerun to retry them")


if __name__ == "__main__":
    main()
