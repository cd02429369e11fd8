"""PNG plots of the benchmarks (matplotlib, Agg backend: no display needed).

* :func:`draw_flow`: predicted against true task counts, one panel per sector.
* :func:`plot_forecast`: a predictor's forecast against the true flow (``predict``, quickstart).
* :func:`plot_maps`: each map's nodes coloured by sector, stations marked.
* :func:`plot_policy_bars`: ERR, MPT and MTR per policy (the quickstart).

The tables' own figures (Tables II and III) are in :mod:`benchmarks.tables.figures`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["draw_flow", "plot_forecast", "plot_maps", "plot_policy_bars", "pyplot", "save_figure"]


def pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path) -> None:
    """Lays out, writes (creating the folder) and closes a figure."""
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    pyplot().close(fig)


def draw_flow(
    path: Path,
    title: str,
    x: np.ndarray,
    true: np.ndarray,
    curves: dict[str, np.ndarray],
    sectors: np.ndarray,
) -> None:
    """One panel per sector: the true counts in black, each curve in colour.

    Args:
        path: The PNG to write.
        title: The figure title.
        x: Target frame of each point. # (points,)
        true: True counts. # (points, sectors)
        curves: Predicted counts by name. # each (points, sectors)
        sectors: The sector ids labelling the panels. # (sectors,)
    """
    plt = pyplot()
    fig, axes = plt.subplots(len(sectors), 1, figsize=(10, 2.4 * len(sectors)), squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(x, true[:, i], color="black", lw=1.3, label="true")
        for name, pred in curves.items():
            ax.plot(x, pred[:, i], lw=0.9, label=name)
        ax.set_ylabel(f"sector {int(sectors[i])}")
    axes[0, 0].set_title(title)
    axes[-1, 0].set_xlabel("frame (test part)")
    axes[0, 0].legend(fontsize=6, ncol=4, loc="upper right")
    save_figure(fig, path)


def plot_maps(maps: Sequence[str], path: Path) -> None:
    """Each map's nodes (a preset or a map file) coloured by sector (storage) or role, stations
    as red squares."""
    from warehouse_env.types import NodeRole
    from warehouse_env.world.layouts import PRESETS
    from warehouse_env.world.warehouse import Warehouse

    plt = pyplot()
    fig, axes = plt.subplots(1, len(maps), figsize=(5.0 * len(maps), 4.6), squeeze=False)
    for ax, name in zip(axes[0], maps, strict=True):
        built = Warehouse.from_preset(name) if name in PRESETS else Warehouse.from_file(name)
        roadmap = built.roadmap
        xy, role, sector = roadmap.xy, roadmap.role, roadmap.sector
        aisle = (role == int(NodeRole.AISLE)) | (role == int(NodeRole.HIGHWAY))
        station = role == int(NodeRole.STATION)
        stored = sector >= 0
        ax.scatter(*xy[aisle].T, s=1, color="0.82")
        ax.scatter(*xy[stored].T, s=2, c=sector[stored], cmap="tab20")
        ax.scatter(*xy[station].T, s=10, marker="s", color="red", label="stations")
        ax.set_title(f"{name}: {roadmap.num_nodes} nodes, {int(sector.max()) + 1} sectors")
        ax.set_aspect("equal")
        ax.axis("off")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    save_figure(fig, path)


def plot_policy_bars(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """ERR (%), MPT (min) and MTR (%) side by side, a bar per policy."""
    plt = pyplot()
    labels = [r["policy"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    for ax, (key, title, factor) in zip(
        axes,
        (("err", "ERR (%)", 100.0), ("mpt_min", "MPT (min)", 1.0), ("mtr", "MTR (%)", 100.0)),
        strict=True,
    ):
        values = [factor * r[key] for r in rows]
        ax.bar(range(len(rows)), values, color=[f"C{i}" for i in range(len(rows))])
        ax.set_xticks(range(len(rows)), labels, rotation=25, ha="right", fontsize=8)
        ax.set_title(title)
        for i, v in enumerate(values):
            ax.text(i, v, f"{v:.2f}", ha="center", va="bottom", fontsize=7)
    save_figure(fig, path)


def plot_forecast(
    name: str,
    frames: np.ndarray,
    y_true: np.ndarray,
    curves: dict[str, np.ndarray],
    horizon: int,
    path: Path,
    sectors: int = 3,
    max_frames: int = 240,
) -> None:
    """Predicted against true flow ``horizon`` frames ahead for the busiest sectors.

    Args:
        name: The data set's name (titles the plot).
        frames: Forecast frames. # (windows,)
        y_true: True counts. # (windows, H, sectors)
        curves: Predicted counts by predictor name. # each (windows, H, sectors)
        horizon: The horizon frame shown (1-based).
        path: The PNG to write.
        sectors: How many of the busiest sectors to show.
        max_frames: How many forecast frames to show.
    """
    if not len(frames):
        return
    busiest = np.argsort(-y_true[:, horizon - 1].sum(axis=0), kind="stable")[:sectors]
    n = min(max_frames, len(frames))
    draw_flow(
        path,
        f"{name}: tasks per frame, forecast {horizon} frames ahead",
        frames[:n] + horizon - 1,
        y_true[:n, horizon - 1][:, busiest],
        {k: v[:n, horizon - 1][:, busiest] for k, v in curves.items()},
        busiest,
    )
