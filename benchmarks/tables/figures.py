"""The tables' figures: Table III's horizon plot and Table II's predicted-against-true flow.

Both read what the sweep stored (the rows of Table III, the flow samples of Table II's cells),
so they can be redrawn from an output folder at any time.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.plots import draw_flow, pyplot, save_figure
from benchmarks.tables.cells import PLOT_HORIZON, flow_sample_path
from benchmarks.tables.render import aggregate

__all__ = ["plot_flow_samples", "plot_horizon"]


def plot_horizon(rows: Sequence[dict[str, Any]], maps: Sequence[str], path: Path) -> None:
    """ERR and MPT against horizon, one column per map (mean ± 95 % interval)."""
    agg = aggregate(rows)
    plt = pyplot()
    fig, axes = plt.subplots(2, len(maps), figsize=(4.2 * len(maps), 6.4), squeeze=False)
    for j, m in enumerate(maps):
        for i, (metric, title) in enumerate((("err", "ERR (%)"), ("mpt_min", "MPT (min)"))):
            ax = axes[i, j]
            labels = sorted({k[1] for k in agg if k[0] == m})
            for label in labels:
                points = sorted(
                    ((k[2], v) for k, v in agg.items() if k[0] == m and k[1] == label),
                    key=lambda p: -1 if p[0] is None else p[0],
                )
                points = [(h, v) for h, v in points if v[metric] is not None]
                if points and points[0][0] is None:  # a policy without a horizon
                    mean, ci, _ = points[0][1][metric]
                    style = "--" if label.startswith("greedy") else "-"
                    ax.axhline(mean, ls=style, lw=1.2, color="grey", label=label)
                    ax.axhspan(mean - ci, mean + ci, color="grey", alpha=0.12)
                    continue
                hs = [h for h, _ in points]
                means = [v[metric][0] for _, v in points]
                cis = [v[metric][1] for _, v in points]
                ax.errorbar(hs, means, yerr=cis, marker="o", capsize=3, label=label)
            ax.set_title(f"{m}: {title}")
            ax.set_xlabel("horizon (30 s frames)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    save_figure(fig, path)


def plot_flow_samples(out: Path, cells: Sequence[dict[str, Any]], path: Path) -> bool:
    """Predicted against true flow from these ``predict`` cells' samples (one data set); False
    when none has one."""
    samples = {}
    for cell in cells:
        file = flow_sample_path(out, cell)
        if file.exists():
            if cell["predictor"] in samples:
                continue  # a model's later training seeds: the first one is drawn
            with np.load(file) as data:
                samples[cell["predictor"]] = {k: data[k] for k in data.files}
    if not samples:
        return False
    first = next(iter(samples.values()))
    title = f"{cells[0]['dataset']}: tasks per frame, forecast {PLOT_HORIZON} frames ahead"
    curves = {name: sample["pred"] for name, sample in samples.items()}
    draw_flow(path, title, first["frames"], first["true"], curves, first["sectors"])
    return True
