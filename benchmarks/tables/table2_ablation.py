"""TDTGCN's ablation among Table II's cells: each variant paired with the full model, seed by seed.

A variant (``tdtgcn-no-*``, one component off) creates its parameters in another order, so its
initial weights differ as another seed's would: the variants' means alone cannot tell what a
component adds from seed noise. Trained on the same data with the same training seed (the same
data order), the full model and a variant make a pair; the difference ``variant - full`` per
seed, its mean ± 95 % interval (Student t) and the seeds on which the variant is worse say what
the component adds: a positive difference means the model is better with the component.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from benchmarks.tables.formatting import Cell, mean_ci, plus_minus
from benchmarks.tables.predictor_ranks import ABLATION_PREFIX, FULL_MODEL, train_seed
from benchmarks.tables.table2 import PROFILES, fit_end_cells, merge_train_seeds

__all__ = [
    "ABLATION_HORIZONS",
    "ABLATION_NOTE",
    "FULL_MODEL",
    "paired_ablation",
    "render_table2_ablation",
]

ABLATION_HORIZONS = (3, 15)
"""The horizons shown: Table II's nearest and farthest."""
ABLATION_NOTE = (
    "WMAPE: mean ± 95 % interval (Student t) over the training seeds listed. 'vs full': the "
    "difference variant - full model on each seed both were trained with (the same data and data "
    "order), mean ± 95 % interval over those pairs; above 0, the model forecasts better with the "
    "component. A variant's seeds that the full model lacks, in brackets ('0,1 (+5)'), count in "
    "its WMAPE but not in 'vs full'. 'worse at H3': on how many of the paired seeds the "
    "variant's WMAPE is higher. An interval excludes 0 one time in 20 with no effect at all, so "
    "among many variants and horizons a few will by chance.\n"
)


def paired_ablation(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per data set, the full model then each ablation variant (by name) with its pairs.

    Args:
        rows: Table II cells of one training budget (others than ``predict`` cells, and other
            predictors than TDTGCN and its variants, are skipped); a training seed stored twice
            counts once (the later row, as in the leaderboard's ranking).

    Returns:
        One entry per (data set, predictor): ``dataset``, ``predictor``, ``seeds`` (its training
        seeds, sorted), ``paired`` (those the full model has too; empty for the full model), and
        per horizon ``h{h}``: ``wmape`` (mean, 95 % half-width, n) over its seeds, ``delta`` (the
        same of ``variant - full`` over the paired seeds; None for the full model or without a
        pair) and ``worse`` (on how many paired seeds the variant's WMAPE is higher); ``epochs``
        (min, max) and ``stopped`` (the distinct reasons) as Table II's rows give them, None
        where not every run recorded them. Data sets come in Table II's order; those without
        the full model are left out (nothing to pair with).
    """
    by_model: dict[tuple[str, str], dict[int, dict[str, Any]]] = {}
    for row in rows:
        config = row["config"]
        name = config.get("predictor", "")
        if config.get("kind") != "predict" or not (
            name == FULL_MODEL or name.startswith(ABLATION_PREFIX)
        ):
            continue
        by_model.setdefault((config["dataset"], name), {})[train_seed(config)] = row
    with_full = {d for d, name in by_model if name == FULL_MODEL}
    datasets = [d for d in PROFILES if d in with_full] + sorted(with_full - set(PROFILES))
    entries = []
    for dataset in datasets:
        full = by_model[(dataset, FULL_MODEL)]
        names = sorted(n for d, n in by_model if d == dataset and n != FULL_MODEL)
        for name in [FULL_MODEL, *names]:
            runs = by_model[(dataset, name)]
            paired = sorted(set(runs) & set(full)) if name != FULL_MODEL else []
            entry: dict[str, Any] = {
                "dataset": dataset,
                "predictor": name,
                "seeds": sorted(runs),
                "paired": paired,
            }
            for h in ABLATION_HORIZONS:
                values = [v for r in runs.values() if (v := _wmape(r, h)) is not None]
                diffs = [
                    a - b
                    for s in paired
                    if (a := _wmape(runs[s], h)) is not None
                    and (b := _wmape(full[s], h)) is not None
                ]
                entry[f"h{h}"] = {
                    "wmape": (*mean_ci(values), len(values)) if values else None,
                    "delta": (*mean_ci(diffs), len(diffs)) if diffs else None,
                    "worse": sum(d > 0 for d in diffs),
                }
            # What ended the fits, summarised as Table II's rows are (one key per seed).
            (merged,) = merge_train_seeds([{**r, "key": str(s)} for s, r in runs.items()])
            fit = merged["fit"]
            entry["epochs"] = None if fit is None else fit["epochs"]
            entry["stopped"] = None if fit is None else fit["stopped"]
            entries.append(entry)
    return entries


def _wmape(row: dict[str, Any], h: int) -> float | None:
    value = row["metrics"].get(f"h{h}", {}).get("wmape")
    return None if value is None else float(value)


def _seeds_text(entry: dict[str, Any]) -> str:
    """``0,1,2``; a variant's seeds without a pair follow in brackets: ``0,1 (+5)``."""
    if entry["predictor"] == FULL_MODEL:
        return ",".join(map(str, entry["seeds"]))
    alone = [s for s in entry["seeds"] if s not in entry["paired"]]
    text = ",".join(map(str, entry["paired"])) or "-"
    return text + (f" (+{','.join(map(str, alone))})" if alone else "")


def _delta_text(delta: tuple[float, float, int] | None) -> str:
    """``+0.004 ± 0.012`` (signed: above 0, the variant is worse); one pair: its difference."""
    if delta is None:
        return "-"
    mean, half, n = delta
    return f"{mean:+.3f} ± {half:.3f}" if n > 1 else f"{mean:+.3f}"


def render_table2_ablation(
    rows: Sequence[dict[str, Any]], with_dataset: bool = True
) -> tuple[list[str], list[list[Cell | str]], list[dict[str, Any]]]:
    """The ablation as header, rows and records (:func:`paired_ablation`'s entries).

    Per horizon of :data:`ABLATION_HORIZONS`: the WMAPE (mean ± 95 % interval over the seeds)
    and the paired difference to the full model (``variant - full``: above 0, removing the
    component made the forecast worse), then on how many of the paired seeds the variant is
    worse at the first horizon, the epochs reached and what stopped the runs.

    Args:
        rows: Table II cells (see :func:`paired_ablation`).
        with_dataset: Lead with a "Data set" column (left out where a title names the one data
            set, as on the results page's sections per budget).
    """
    entries = paired_ablation(rows)
    first = ABLATION_HORIZONS[0]
    header = [*(["Data set"] if with_dataset else []), "Variant", "seeds"]
    for h in ABLATION_HORIZONS:
        header += [f"H{h} WMAPE", f"H{h} vs full"]
    header += [f"worse at H{first}", "epochs", "stopped by"]
    body: list[list[Cell | str]] = []
    previous = None
    for entry in entries:
        cells: list[Cell | str] = [
            *([entry["dataset"] if entry["dataset"] != previous else ""] if with_dataset else []),
            entry["predictor"] if entry["predictor"] != FULL_MODEL else "tdtgcn (full model)",
            _seeds_text(entry),
        ]
        previous = entry["dataset"]
        for h in ABLATION_HORIZONS:
            stat = entry[f"h{h}"]
            cells += [plus_minus(stat["wmape"], digits=3), _delta_text(stat["delta"])]
        pairs = entry[f"h{first}"]["delta"]
        cells.append("-" if pairs is None else f"{entry[f'h{first}']['worse']} of {pairs[2]}")
        fit = None if entry["epochs"] is None else entry
        cells += fit_end_cells(fit)
        body.append(cells)
    return header, body, entries
