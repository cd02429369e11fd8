"""The records a wave flow's realisation is made of: released tasks and paced releases.

:class:`Releases` is what the draws of one calendar day decide (each wave's or burst's tasks per
sector and the pace of their release); :class:`FlowEvents` is the tasks those releases, and the
background noise, publish over a frame range, and counts them per frame and sector. They are plain
arrays, apart from the model that draws them (:mod:`warehouse_env.flow.waves`), so that their
readers (the counts, the flow oracle, a scenario's task times) need not know how they are drawn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FlowEvents", "Releases"]


@dataclass(frozen=True)
class FlowEvents:
    """Released tasks of a frame range, in time order.

    Attributes:
        time_s: Release time, seconds after frame 0. # (E,)
        sector: Sector of each task. # (E,)
        origin_s: Start of the task's wave or burst; NaN for background noise. # (E,)
    """

    time_s: np.ndarray  # (E,) float64
    sector: np.ndarray  # (E,) int64
    origin_s: np.ndarray  # (E,) float64

    def counts(
        self, start_frame: int, num_frames: int, num_sectors: int, frame_s: float
    ) -> np.ndarray:
        """Tasks per frame and sector. # (num_frames, num_sectors) int64"""
        frame = np.floor(self.time_s / frame_s).astype(np.int64) - start_frame
        keep = (frame >= 0) & (frame < num_frames)
        flat = np.bincount(
            frame[keep] * num_sectors + self.sector[keep], minlength=num_frames * num_sectors
        )
        return flat.reshape(num_frames, num_sectors)


@dataclass(frozen=True)
class Releases:
    """The paced releases of one day's waves and bursts: one row per (wave or burst, sector).

    The ``count`` tasks of a row are released at ``start_s + (i + offset) * duration_s /
    count``, ``i = 0..count-1``.

    Attributes:
        start_s: Start of the wave or burst, seconds after frame 0. # (P,)
        duration_s: How long its release lasts. # (P,)
        sector: The sector. # (P,)
        count: Tasks released to the sector. # (P,)
        offset: Phase of the release within each slot, ``[0, 1)``. # (P,)
        wave: Index of the wave (or burst, after the waves) within the day. # (P,)
        burst: Whether the row is a burst's. # (P,)
    """

    start_s: np.ndarray  # (P,) float64
    duration_s: np.ndarray  # (P,) float64
    sector: np.ndarray  # (P,) int64
    count: np.ndarray  # (P,) int64
    offset: np.ndarray  # (P,) float64
    wave: np.ndarray  # (P,) int64
    burst: np.ndarray  # (P,) bool
