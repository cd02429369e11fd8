"""Rendering without a display: the map, sectors, robots by state and open tasks as RGB arrays.

Nodes are drawn as square blocks at their coordinates (``pixels_per_m`` pixels per metre, chosen
so the long side is about 640 pixels). Storage nodes take their sector's colour, shaded towards
red by the sector's expected tasks over the forecast horizon when a forecast is attached
(``ForecastObservation``), otherwise by its open tasks. Stations are dark blue, robots are drawn
by state (idle grey, to-pickup orange, pre-positioning purple, loaded green) and open tasks as
red dots at their pickups. ``human`` mode shows the frames in a matplotlib window only when a
display exists.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from warehouse_env.sim.traffic import TrafficSimulator
from warehouse_env.types import NodeRole, RobotState
from warehouse_env.world.warehouse import Warehouse

BACKGROUND = np.array([250, 250, 250], dtype=np.uint8)
FLOOR = np.array([215, 215, 215], dtype=np.uint8)
HIGHWAY = np.array([180, 190, 205], dtype=np.uint8)
STATION = np.array([30, 60, 150], dtype=np.uint8)
TASK = np.array([220, 30, 30], dtype=np.uint8)
ROBOT_COLOURS = {
    RobotState.IDLE: np.array([90, 90, 90], dtype=np.uint8),
    RobotState.TO_PICKUP: np.array([245, 140, 20], dtype=np.uint8),
    RobotState.PREPOSITIONING: np.array([140, 60, 200], dtype=np.uint8),
    RobotState.LOADED: np.array([30, 160, 60], dtype=np.uint8),
}


def _palette(count: int) -> np.ndarray:
    """``count`` distinct pastel colours. # (count, 3) uint8"""
    hue = (np.arange(count) * 0.618034) % 1.0
    k = (np.array([5.0, 3.0, 1.0])[None, :] + hue[:, None] * 6.0) % 6.0
    rgb = 1.0 - np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)  # HSV with s = 1, v = 1
    return (255 * (0.55 + 0.4 * rgb)).astype(np.uint8)


class Viewer:
    """Draws frames of a :class:`~warehouse_env.envs.core.DecisionCore`."""

    def __init__(self, warehouse: Warehouse, long_side_px: int = 640) -> None:
        roadmap = warehouse.roadmap
        self.warehouse = warehouse
        lo = roadmap.xy.min(axis=0)
        span = np.maximum(roadmap.xy.max(axis=0) - lo, 1.0)
        self.scale = max(1, int(long_side_px // float(span.max() + 1)))
        self._origin = lo
        pixel = np.round((roadmap.xy - lo) * self.scale).astype(np.int64)  # (num_nodes, 2) x, y
        self._px = pixel
        self.width = int(pixel[:, 0].max()) + self.scale
        self.height = int(pixel[:, 1].max()) + self.scale
        base = np.empty((self.height, self.width, 3), dtype=np.uint8)
        base[:] = BACKGROUND
        colour = np.empty((roadmap.num_nodes, 3), dtype=np.uint8)
        colour[:] = FLOOR
        colour[roadmap.role == NodeRole.HIGHWAY] = HIGHWAY
        colour[roadmap.role == NodeRole.STATION] = STATION
        self._sector_colour = _palette(max(1, roadmap.num_sectors))
        self._storage = roadmap.storage_nodes
        colour[self._storage] = self._sector_colour[roadmap.sector[self._storage]]
        self._paint(base, np.arange(roadmap.num_nodes), colour, self.scale)
        self._base = base
        self._figure: Any = None

    def _paint(
        self, image: np.ndarray, nodes: np.ndarray, colour: np.ndarray, size: int, offset: int = 0
    ) -> None:
        if nodes.size == 0:
            return
        dy, dx = np.mgrid[0:size, 0:size]
        ys = (self._px[nodes, 1] + offset)[:, None, None] + dy[None]
        xs = (self._px[nodes, 0] + offset)[:, None, None] + dx[None]
        ys = np.clip(ys, 0, self.height - 1)
        xs = np.clip(xs, 0, self.width - 1)
        if colour.ndim == 1:
            image[ys, xs] = colour
        else:
            image[ys, xs] = colour[:, None, None, :]

    def draw(self, core: Any) -> np.ndarray:
        """The current frame. # (height, width, 3) uint8"""
        sim = core.sim
        image = self._base.copy()
        if sim is None:
            return image
        roadmap = self.warehouse.roadmap
        lam = max(1, roadmap.num_sectors)
        forecast = getattr(core, "last_forecast", None)
        if forecast is not None:
            level = np.asarray(forecast.mean).sum(axis=1)
        else:
            open_ids = sim.open_task_ids()
            level = np.bincount(sim.tasks.sector[open_ids], minlength=lam).astype(float)
        if level.max() > 0:
            heat = (level / level.max())[roadmap.sector[self._storage]][:, None]
            tinted = (1 - 0.6 * heat) * self._sector_colour[roadmap.sector[self._storage]] + (
                0.6 * heat
            ) * np.array([235.0, 80.0, 60.0])
            self._paint(image, self._storage, tinted.astype(np.uint8), self.scale)
        open_ids = sim.open_task_ids()
        dot = max(1, self.scale // 2)
        self._paint(image, sim.tasks.pickup[open_ids], TASK, dot, offset=(self.scale - dot) // 2)
        # Under traffic every robot stands on a cell (loaded ones too); else where it next is.
        node = sim.tick_node if isinstance(sim, TrafficSimulator) else sim.robot_positions()[0]
        size = max(2, int(self.scale * 1.6))
        for state, colour in ROBOT_COLOURS.items():
            mine = np.flatnonzero(sim.robot_state == state)
            self._paint(image, node[mine], colour, size, offset=(self.scale - size) // 2)
        return image

    def show(self, frame: np.ndarray) -> None:
        """Shows a frame in a window when a display exists (``human`` mode); else does nothing."""
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            return
        import matplotlib.pyplot as plt

        if self._figure is None:
            self._figure = plt.figure("warehouse_env")
            self._image = plt.imshow(frame)
            plt.axis("off")
        else:
            self._image.set_data(frame)
        plt.pause(0.001)

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None


def save_animation(frames: Sequence[np.ndarray], path: str | Path, fps: int = 8) -> Path:
    """Writes frames as an animated GIF.

    Raises:
        ValueError: For no frames or a file name not ending in ``.gif``.
    """
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"animations are written as GIF; {path.name!r} does not end in .gif")
    if not frames:
        raise ValueError("no frames to write")
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(
        path,
        save_all=True,
        append_images=images[1:],
        duration=int(1000 / fps),
        loop=0,
        optimize=True,
    )
    return path
