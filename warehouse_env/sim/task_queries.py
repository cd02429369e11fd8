"""Queries on an episode's task set as of a time: what was published, and what will be.

The task set is fixed for an episode, so it is indexed once (counts per frame and sector); each
query is then a function of the simulator's clock and publish cursor, given as arguments. They
are apart from the simulator core because they change no state: the observations of the envs
(``published_history``), the completion rate an allocator reads (``recent_completion``) and the
**privileged** true future that only oracle bounds may see (``future_counts``,
``future_tasks``), all answered through :class:`~warehouse_env.sim.allocation.AllocationView`
and the simulator's methods of the same names.
"""

from __future__ import annotations

import numpy as np

from warehouse_env.sim.allocation import FutureTasks
from warehouse_env.types import TaskSet


class TaskFlowQueries:
    """An episode's task set indexed by frame and sector.

    Args:
        tasks: The episode's real tasks, in publish order.
        num_sectors: The warehouse's number of sectors λ.
    """

    def __init__(self, tasks: TaskSet, num_sectors: int) -> None:
        self.tasks = tasks
        frame_s = tasks.frame_s
        frames = int(np.floor(tasks.publish_s[-1] / frame_s)) + 1 if len(tasks) else 1
        self.frame_counts = np.zeros((frames, num_sectors), dtype=np.float32)  # (frames, λ)
        if len(tasks):
            np.add.at(
                self.frame_counts,
                (np.floor(tasks.publish_s / frame_s).astype(np.int64), tasks.sector),
                1.0,
            )

    def published_history(self, now_s: float, frames: int) -> np.ndarray:
        """Per-sector publish counts of the last ``frames`` complete frames before ``now_s``.
        # (frames, λ)"""
        current = int(np.floor(now_s / self.tasks.frame_s))
        lam = self.frame_counts.shape[1]
        out = np.zeros((frames, lam), dtype=np.float32)
        lo = current - frames
        src_lo, src_hi = max(0, lo), min(current, self.frame_counts.shape[0])
        if src_hi > src_lo:
            out[src_lo - lo : src_hi - lo] = self.frame_counts[src_lo:src_hi]
        return out

    def future_counts(self, now_s: float, frames: int) -> np.ndarray:
        """Tasks that *will* be published per sector in the next ``frames`` frames, starting
        with the one of ``now_s``. Privileged. # (frames, λ)"""
        current = int(np.floor(now_s / self.tasks.frame_s))
        lam = self.frame_counts.shape[1]
        out = np.zeros((frames, lam), dtype=np.float32)
        hi = min(current + frames, self.frame_counts.shape[0])
        if hi > current:
            out[: hi - current] = self.frame_counts[current:hi]
        return out

    def future_tasks(self, now_s: float, published: int, horizon_s: float) -> FutureTasks:
        """Tasks after the first ``published`` and published at most ``horizon_s`` seconds after
        ``now_s``. Privileged."""
        if not horizon_s >= 0:
            raise ValueError(f"future_tasks needs horizon_s >= 0; got {horizon_s}")
        lo = published
        hi = int(np.searchsorted(self.tasks.publish_s, now_s + horizon_s, side="right"))
        hi = max(lo, hi)
        return FutureTasks(
            ids=np.arange(lo, hi, dtype=np.int64),
            publish_s=np.asarray(self.tasks.publish_s[lo:hi]),
            pickup=np.asarray(self.tasks.pickup[lo:hi]),
            sector=np.asarray(self.tasks.sector[lo:hi]),
        )

    def published_since(self, published: int, t_s: float) -> np.ndarray:
        """Tasks published per sector from ``t_s`` on, among the first ``published``.
        # (λ,) int64"""
        lo = int(np.searchsorted(self.tasks.publish_s, t_s, side="left"))
        lam = self.frame_counts.shape[1]
        return np.bincount(self.tasks.sector[lo:published], minlength=lam)

    def recent_completion(
        self, now_s: float, published: int, picked: np.ndarray, window_s: float
    ) -> np.ndarray:
        """Per sector, the share of the tasks published in the last ``window_s`` seconds before
        ``now_s`` that have been picked up (1 where none was published). # (λ,)

        Args:
            now_s: Simulation time.
            published: Tasks ``[0, published)`` are published.
            picked: Whether each task is picked up. # (N,) bool
            window_s: The window.
        """
        lo = int(np.searchsorted(self.tasks.publish_s, now_s - window_s, side="left"))
        hi = published
        lam = self.frame_counts.shape[1]
        sector = self.tasks.sector[lo:hi]
        published_per_sector = np.bincount(sector, minlength=lam).astype(np.float64)
        picked_per_sector = np.bincount(sector[picked[lo:hi]], minlength=lam)
        return np.divide(
            picked_per_sector,
            published_per_sector,
            out=np.ones(lam),
            where=published_per_sector > 0,
        )
