"""Table II, task-flow prediction: its rows, and their aggregation over training seeds.

A data set's learned models may be trained several times on the same data (``tables --table 2
--train-seeds 0 1 2``); a row then gives each metric's mean ± 95 % interval (Student t) over
those runs, and the model is ranked by the mean. A converged run (``--epochs 200 --patience
8``) adds what ended each model's training, the epochs it reached and its wall time, so a
reader can tell early stopping from the epoch cap or the time budget.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from benchmarks.tables.formatting import Cell, mark_best, mean_ci, plus_minus_of

__all__ = [
    "PRIVILEGED_PREDICTORS",
    "PROFILES",
    "REFERENCE_PREDICTORS",
    "TABLE2_HORIZONS",
    "merge_train_seeds",
    "render_table2",
]

PROFILES = ("synthetic-tg", "synthetic-ja", "synthetic-bb")
REFERENCE_PREDICTORS = ("flow-oracle", "historical-average", "seasonal-naive", "last-value")
PRIVILEGED_PREDICTORS = ("flow-oracle",)  # reads the generator: a bound, never ranked
TABLE2_HORIZONS = (3, 5, 10, 15)
_P_METRICS = ("mae", "rmse", "wmape")
FIT_COLUMNS = ("epochs", "stopped by", "min per fit")
"""The columns of a run whose rows record what stopped their training; wall minutes include the
slowdown from whatever shared the machine."""
CPU_COLUMN = "CPU min per fit"
"""Added when some row records its CPU seconds (the training process's, all its threads): less
sensitive to other load than the wall minutes."""


def merge_train_seeds(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One entry per (data set, predictor), in the order of first appearance.

    Each entry has ``dataset``, ``predictor``, ``runs`` (the rows merged: one per training
    seed; a row given twice, same key, counts once), ``metrics`` (``h{h}`` -> metric ->
    ``(mean, 95 % half-width, n)`` over the ``n`` runs that have it) and ``fit``: the epochs
    reached (min, max), what stopped the runs (their distinct reasons, sorted), the mean
    training seconds of a fit (every epoch's, those before a resume included) and their mean CPU
    seconds (``cpu_seconds``: None unless every run recorded them), or None where not every run
    recorded what stopped it.
    """
    groups: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for row in rows:
        config = row["config"]
        key = str(row.get("key") or sorted(config.items()))
        groups.setdefault((config["dataset"], config["predictor"]), {}).setdefault(key, row)
    merged = []
    for (dataset, predictor), by_key in groups.items():
        runs = list(by_key.values())
        metrics: dict[str, dict[str, tuple[float, float, int]]] = {}
        for h in TABLE2_HORIZONS:
            per: dict[str, tuple[float, float, int]] = {}
            for m in _P_METRICS:
                values = [
                    float(v)
                    for r in runs
                    if (v := r["metrics"].get(f"h{h}", {}).get(m)) is not None
                ]
                if values:
                    per[m] = (*mean_ci(values), len(values))
            metrics[f"h{h}"] = per
        fit = None
        if all("stopped" in r["metrics"] for r in runs):
            epochs = [int(r["metrics"].get("epochs_run", 0)) for r in runs]
            seconds = [
                float(r["metrics"].get("train_seconds", r["metrics"].get("fit_seconds", 0.0)))
                for r in runs
            ]
            cpu = [r["metrics"].get("train_cpu_seconds") for r in runs]
            fit = {
                "epochs": (min(epochs), max(epochs)),
                "stopped": sorted({str(r["metrics"]["stopped"]) for r in runs}),
                "fit_seconds": sum(seconds) / len(seconds),
                "cpu_seconds": (
                    sum(float(c) for c in cpu) / len(cpu)
                    if all(isinstance(c, int | float) for c in cpu)
                    else None
                ),
            }
        merged.append(
            {
                "dataset": dataset,
                "predictor": predictor,
                "runs": runs,
                "metrics": metrics,
                "fit": fit,
            }
        )
    return merged


def fit_end_cells(fit: dict[str, Any] | None) -> list[str]:
    """How a row's fits ended, as two cells: the epochs reached (``38`` or ``36-62`` over the
    seeds) and what stopped them; ``-`` twice for a statistical predictor (nothing trained)."""
    if fit is None or fit["epochs"][1] == 0:
        return ["-", "-"]
    low, high = fit["epochs"]
    return [str(low) if low == high else f"{low}-{high}", ", ".join(fit["stopped"])]


def _fit_cells(fit: dict[str, Any] | None, with_cpu: bool) -> list[str]:
    width = len(FIT_COLUMNS) + with_cpu
    if fit is None or fit["epochs"][1] == 0:
        return ["-"] * width
    cells = [*fit_end_cells(fit), f"{fit['fit_seconds'] / 60:.1f}"]
    if with_cpu:
        cpu = fit.get("cpu_seconds")
        cells.append("-" if cpu is None else f"{cpu / 60:.1f}")
    return cells


def render_table2(rows: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[Cell | str]]]:
    """Table II as header and rows (marks per data set and column, references unmarked).

    Per horizon: MAE, RMSE, WMAPE and the **skill** against historical-average, ``1 - WMAPE /
    WMAPE_HA`` (above 0: better than the calendar average; the same for every model, so
    comparable across data sets); then each model's **rank** in its data set by mean WMAPE over
    the horizons (``flow-oracle``, privileged, is not ranked), and the paper's WMAPE at horizons
    3 and 15 where it has the model (:mod:`benchmarks.tables.paper_table2`). Rows trained on
    several seeds show mean ± 95 % interval and a ``seeds`` column appears; when the rows
    record what stopped their training (every row of a run made since), the epochs reached,
    the stop reasons and the wall minutes per fit follow, and the CPU minutes where some row
    records them. The skill of a row is that of its mean WMAPE.
    """
    from benchmarks.tables.paper_table2 import paper_wmape

    merged = merge_train_seeds(rows)
    with_seeds = any(len(e["runs"]) > 1 for e in merged)
    with_fit = any(e["fit"] is not None and e["fit"]["epochs"][1] > 0 for e in merged)
    with_cpu = with_fit and any(
        e["fit"] is not None and e["fit"].get("cpu_seconds") is not None for e in merged
    )
    header = ["Data set", "Model"]
    if with_seeds:
        header.append("seeds")
    for h in TABLE2_HORIZONS:
        header += [f"H{h} MAE", f"H{h} RMSE", f"H{h} WMAPE", f"H{h} skill"]
    header += ["rank", "paper H3 WMAPE", "paper H15 WMAPE"]
    if with_fit:
        header += [*FIT_COLUMNS, *([CPU_COLUMN] if with_cpu else [])]
    body: list[list[Cell | str]] = []
    for profile in PROFILES:
        block = [e for e in merged if e["dataset"] == profile]
        if not block:
            continue
        names = [e["predictor"] for e in block]
        mean_wmape = {
            e["predictor"]: [e["metrics"][f"h{h}"].get("wmape") for h in TABLE2_HORIZONS]
            for e in block
        }
        base = mean_wmape.get("historical-average")
        values: list[list[float | None]] = []
        texts: list[list[str]] = []
        skill_col = {4 * k + 3 for k in range(len(TABLE2_HORIZONS))}
        for entry in block:
            row: list[float | None] = []
            text: list[str] = []
            runs = len(entry["runs"])
            for k, h in enumerate(TABLE2_HORIZONS):
                per = entry["metrics"][f"h{h}"]
                for m in _P_METRICS:
                    row.append(per[m][0] if m in per else None)
                    text.append(plus_minus_of(per.get(m), runs))
                w = per.get("wmape")
                b = None if base is None else base[k]
                skill = None if w is None or b is None or not b[0] else 1.0 - w[0] / b[0]
                row.append(skill)
                text.append("-" if skill is None else f"{skill:+.3f}")
            values.append(row)
            texts.append(text)
        reference = [n in REFERENCE_PREDICTORS for n in names]
        columns = list(zip(*values, strict=True))
        marks_by_col = [
            mark_best(
                [
                    None if ref or v is None else (-v if j in skill_col else v)
                    for v, ref in zip(col, reference, strict=True)
                ]
            )
            for j, col in enumerate(columns)
        ]
        mean_w = {
            n: float(sum(s[0] for s in w) / len(w)) if all(x is not None for x in w) else None
            for n, w in mean_wmape.items()
        }
        ranked = sorted(
            (n for n in names if n not in PRIVILEGED_PREDICTORS and mean_w[n] is not None),
            key=lambda n: mean_w[n],  # type: ignore[arg-type, return-value]
        )
        for i, entry in enumerate(block):
            name = entry["predictor"]
            cells: list[Cell | str] = [profile if i == 0 else "", name]
            if with_seeds:
                cells.append(str(len(entry["runs"])))
            for j, v in enumerate(values[i]):
                mark = "reference" if reference[i] else marks_by_col[j][i]
                cells.append(Cell(texts[i][j], v, mark))
            cells.append(str(ranked.index(name) + 1) if name in ranked else "-")
            for h in (3, 15):
                p = paper_wmape(profile, name, h)
                cells.append("-" if p is None else f"{p:.4f}")
            if with_fit:
                cells += _fit_cells(entry["fit"], with_cpu)
            body.append(cells)
    return header, body
