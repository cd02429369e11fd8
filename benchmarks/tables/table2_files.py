"""Table II's files in a sweep's folder: ``table2.*`` and, with ablation variants, the paired
``table2_ablation.*`` (a former run's removed when this one has none)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.tables.render import render_table2, write_table
from benchmarks.tables.table2_ablation import ABLATION_NOTE, FULL_MODEL, render_table2_ablation

__all__ = ["SEEDS_NOTE", "write_table2_files"]

SEEDS_NOTE = (
    "Lower is better; best **bold**, second <u>underlined</u> per data set, statistical reference "
    "rows in *italics*. A model trained on several seeds shows the mean ± 95 % interval (Student "
    "t) over them; its skill and rank are those of the mean. 'stopped by' says what ended the "
    "runs' training, 'min per fit' their mean minutes of training (wall time, slowed by whatever "
    "shared the machine), 'CPU min per fit' (where some row records it) the training process's "
    "CPU minutes ('-': not recorded, by a row stored before the figure existed or a run resumed "
    "from such a checkpoint).\n"
)
"""Table II's note when some model was trained on several seeds."""


def write_table2_files(out: Path, rows: Sequence[dict[str, Any]]) -> list[str]:
    """Writes Table II from its stored cells, and TDTGCN's ablation when variants are among them.

    Args:
        out: The sweep's folder.
        rows: Table II's stored cells.

    Returns:
        The Markdown of each table written.
    """
    records = [{"config": r["config"], "metrics": r["metrics"]} for r in rows]
    table = render_table2(rows)
    note = SEEDS_NOTE if "seeds" in table[0] else None
    title = "Table II: task-flow prediction"
    written = [write_table(out, "table2", title, table, rows, records, note=note)]
    header, body, entries = render_table2_ablation(rows)
    if not any(e["predictor"] != FULL_MODEL for e in entries):  # no variant in this run
        for suffix in (".md", ".csv", ".json"):  # a former run's would read as this one's
            (out / f"table2_ablation{suffix}").unlink(missing_ok=True)
        return written
    title = "Table II: TDTGCN's ablation, each variant paired with the full model"
    note = ABLATION_NOTE
    written.append(
        write_table(out, "table2_ablation", title, (header, body), rows, entries, note=note)
    )
    return written
