"""Episode metrics (DESIGN 3.5): one definition each, computed from a :class:`Trace`.

Notation: ``R`` robots; the *window* runs from the first publish ``t0`` to the last delivery
``t1`` (to the end of the simulation when nothing was delivered); a robot-time segment counts only
where it overlaps the window.

* **ERR**, empty running rate (paper Eq. ERR): the robot-time spent idle or moving empty over all
  robot-time, ``ERR = 1 - sum(loaded time in window) / (R * (t1 - t0))``. Loading, carrying and
  unloading are the *loaded* time (DESIGN 3.4); everything else (idle, heading to a pickup,
  pre-positioning, waiting in a predicted sector) is empty.
* **MPT**, mean pickup time: the mean over delivered tasks of (pickup - publish), in minutes, where
  *pickup* is the moment the robot reaches the pickup node. The paper's formula reads as a
  per-robot sum of empty steps, but its reported values (minutes) match a per-task mean: we use
  the per-task mean.
* **MTR**, misguided trip ratio: the distance driven on pre-scheduling (pre-positioning) legs that
  did not end in a pickup in their target sector, over all distance driven. The paper's formula
  sums per-robot ratios; DESIGN 3.5 defines the fleet ratio, used here.
* **Robot-time decomposition** (DESIGN 3.5): the window's robot-time ``R * (t1 - t0)`` split
  into four shares that sum to 1: ``loaded_share`` (loading, carrying, unloading: ``1 - ERR``),
  ``empty_to_task_share`` (driving empty toward a published task it was assigned),
  ``prepositioning_share`` (driving toward a pre-positioning target; ``misguided_share`` is the
  part of it on legs that did not end in a pickup in their target sector) and ``idle_share``
  (standing: idle at a station, or waiting at a pre-positioning target). So
  ``ERR = idle_share + empty_to_task_share + prepositioning_share`` without traffic.
* **Blocked time** (traffic only, DESIGN 3.4): robot-time spent standing while having a target
  because another robot is in the way. It is a fifth share, ``blocked_share``, taken out of the
  loaded, to-task and pre-positioning shares it happened in, so the five still sum to 1; it is 0
  without traffic, where every other share is as before. ``err`` still counts every loaded
  second (blocked or not) as loaded, and ``err_pickup`` every second heading to a task (blocked
  or not), so both keep their meaning across traffic models. ``stuck_events`` counts the times a
  robot made no progress towards its target for the traffic model's ``stuck_s``.
* **ERR (pickup)**, ``err_pickup = empty_to_task_share``: the reading of ERR under which the
  paper's Tables III/IV are consistent. There ERR falls in exactly the proportion of MPT on every
  map (small 32.04 -> 14.13 % and 5.082 -> 2.243 min, both x0.441; middle and large likewise),
  which holds only if it counts robot-time driving empty to tasks over a fixed denominator and
  leaves pre-positioning out (whose cost the paper reports as MTR). Literal ``err`` moves only
  with the makespan when the task set is fixed; ``err_pickup`` moves with the pickup distance.
* ``throughput_per_h``: delivered tasks per hour of window; ``makespan_s``: ``t1 - t0``.
* ``wait_mean_s`` / ``wait_p95_s``: publish -> first assignment to a robot, over assigned tasks.
* ``pickup_p95_s``: the 95th percentile of (pickup - publish), seconds.
* ``empty_distance_ratio``: empty distance over all distance driven.
* ``utilisation``: the robot-time spent moving or servicing (not standing) over all robot-time.
* ``sector_completion``: per sector, delivered over published tasks (``η_S`` at the end).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import IntEnum
from typing import Any

import numpy as np


class SegmentKind(IntEnum):
    """What a robot did during a recorded segment of time."""

    TO_PICKUP = 0  # moving empty to an assigned real task
    PREPOSITION = 1  # moving empty to a predicted sector (a pre-scheduling move)
    LOADED = 2  # loading, carrying, unloading


@dataclass(frozen=True, eq=False)
class Trace:
    """What happened in an episode, as arrays: the input of :func:`compute_metrics`.

    Attributes:
        num_robots: Fleet size R.
        num_sectors: Number of sectors.
        end_s: Simulation time when the episode stopped.
        task_publish_s: # (num_tasks,)
        task_sector: # (num_tasks,) int64
        task_assign_s: First assignment time, NaN if never assigned. # (num_tasks,)
        task_pickup_s: Arrival at the pickup node, NaN if not picked up. # (num_tasks,)
        task_delivered_s: End of unloading, NaN if not delivered. # (num_tasks,)
        task_robot: Robot that picked the task up, -1 if none. # (num_tasks,) int64
        seg_robot: # (num_segments,) int64
        seg_kind: :class:`SegmentKind` values. # (num_segments,) int8
        seg_start_s: # (num_segments,)
        seg_end_s: # (num_segments,)
        seg_distance_m: Distance driven in the segment. # (num_segments,)
        seg_misled: A pre-positioning segment whose leg did not end in a pickup in its target
            sector. # (num_segments,) bool
        seg_blocked_s: Seconds of each segment spent waiting for another robot (traffic only;
            zeros, the default, without traffic). # (num_segments,)
        stuck_events: Times a robot made no progress towards its target for the traffic
            model's ``stuck_s`` (0 without traffic).
    """

    num_robots: int
    num_sectors: int
    end_s: float
    task_publish_s: np.ndarray
    task_sector: np.ndarray
    task_assign_s: np.ndarray
    task_pickup_s: np.ndarray
    task_delivered_s: np.ndarray
    task_robot: np.ndarray
    seg_robot: np.ndarray
    seg_kind: np.ndarray
    seg_start_s: np.ndarray
    seg_end_s: np.ndarray
    seg_distance_m: np.ndarray
    seg_misled: np.ndarray
    seg_blocked_s: np.ndarray | None = None
    stuck_events: int = 0

    def __post_init__(self) -> None:
        if self.seg_blocked_s is None:
            object.__setattr__(self, "seg_blocked_s", np.zeros(np.asarray(self.seg_robot).shape[0]))
        n = np.asarray(self.task_publish_s).shape[0]
        for name in (
            "task_sector",
            "task_assign_s",
            "task_pickup_s",
            "task_delivered_s",
            "task_robot",
        ):
            if np.asarray(getattr(self, name)).shape != (n,):
                raise ValueError(f"Trace.{name} must have shape ({n},)")
        s = np.asarray(self.seg_robot).shape[0]
        for name in (
            "seg_kind",
            "seg_start_s",
            "seg_end_s",
            "seg_distance_m",
            "seg_misled",
            "seg_blocked_s",
        ):
            if np.asarray(getattr(self, name)).shape != (s,):
                raise ValueError(f"Trace.{name} must have shape ({s},)")
        if (np.asarray(self.seg_end_s) < np.asarray(self.seg_start_s)).any():
            bad = int(np.flatnonzero(np.asarray(self.seg_end_s) < np.asarray(self.seg_start_s))[0])
            raise ValueError(f"Trace segment {bad} ends before it starts")


@dataclass(frozen=True)
class EpisodeMetrics:
    """The metrics of one episode (see the module docstring for each definition)."""

    err: float
    mpt_min: float
    mtr: float
    err_pickup: float
    idle_share: float
    empty_to_task_share: float
    prepositioning_share: float
    misguided_share: float
    loaded_share: float
    throughput_per_h: float
    makespan_s: float
    tasks_delivered: int
    tasks_total: int
    utilisation: float
    wait_mean_s: float
    wait_p95_s: float
    pickup_p95_s: float
    empty_distance_ratio: float
    distance_m: float
    window_start_s: float
    window_end_s: float
    sector_completion: tuple[float, ...]
    blocked_share: float = 0.0
    stuck_events: int = 0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (NaN becomes None)."""
        out = asdict(self)
        for key, value in out.items():
            if isinstance(value, float) and not np.isfinite(value):
                out[key] = None
            if isinstance(value, tuple):
                out[key] = [None if not np.isfinite(v) else float(v) for v in value]
        return out


def _overlap(start: np.ndarray, end: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return np.clip(np.minimum(end, hi) - np.maximum(start, lo), 0.0, None)


def _ratio(num: float, den: float) -> float:
    return float(num / den) if den > 0 else float("nan")


def compute_metrics(trace: Trace) -> EpisodeMetrics:
    """Computes every metric of the module docstring from a trace."""
    publish = np.asarray(trace.task_publish_s, dtype=np.float64)
    pickup = np.asarray(trace.task_pickup_s, dtype=np.float64)
    delivered = np.asarray(trace.task_delivered_s, dtype=np.float64)
    assigned = np.asarray(trace.task_assign_s, dtype=np.float64)
    done = np.isfinite(delivered)
    t0 = float(publish.min()) if publish.size else 0.0
    t1 = float(delivered[done].max()) if done.any() else float(trace.end_s)
    window = max(0.0, t1 - t0)
    robot_time = trace.num_robots * window
    start = np.asarray(trace.seg_start_s, dtype=np.float64)
    end = np.asarray(trace.seg_end_s, dtype=np.float64)
    kind = np.asarray(trace.seg_kind)
    distance = np.asarray(trace.seg_distance_m, dtype=np.float64)
    in_window = _overlap(start, end, t0, t1)
    # Blocked seconds inside the window, in proportion to the part of the segment inside it.
    blocked = np.asarray(trace.seg_blocked_s, dtype=np.float64)
    if blocked.any():
        duration = end - start
        inside = np.divide(in_window, duration, out=np.ones_like(duration), where=duration > 0)
        blocked = blocked * inside
    loaded = kind == SegmentKind.LOADED
    to_task = kind == SegmentKind.TO_PICKUP
    pre = kind == SegmentKind.PREPOSITION
    misled_pre = pre & np.asarray(trace.seg_misled, dtype=bool)
    loaded_time = float(in_window[loaded].sum())
    moving_empty_time = float(in_window[~loaded].sum())
    to_task_time = float(in_window[to_task].sum())
    preposition_time = float(in_window[pre].sum())
    misguided_time = float(in_window[misled_pre].sum())
    blocked_time = float(blocked.sum())
    total_distance = float(distance.sum())
    empty_distance = float(distance[kind != SegmentKind.LOADED].sum())
    misled_distance = float(distance[np.asarray(trace.seg_misled, dtype=bool)].sum())
    pickup_delay = (pickup - publish)[done]
    waits = (assigned - publish)[np.isfinite(assigned)]
    sector = np.asarray(trace.task_sector, dtype=np.int64)
    published_per_sector = np.bincount(sector, minlength=trace.num_sectors)
    delivered_per_sector = np.bincount(sector[done], minlength=trace.num_sectors)
    completion = tuple(
        float(d / p) if p > 0 else float("nan")
        for d, p in zip(delivered_per_sector.tolist(), published_per_sector.tolist(), strict=False)
    )
    shares = {
        "loaded_share": _ratio(loaded_time - float(blocked[loaded].sum()), robot_time),
        "empty_to_task_share": _ratio(to_task_time - float(blocked[to_task].sum()), robot_time),
        "prepositioning_share": _ratio(preposition_time - float(blocked[pre].sum()), robot_time),
        "misguided_share": _ratio(misguided_time - float(blocked[misled_pre].sum()), robot_time),
    }
    moving = loaded_time + to_task_time + preposition_time
    idle_share = 1.0 - _ratio(moving, robot_time) if robot_time > 0 else float("nan")
    return EpisodeMetrics(
        err=1.0 - _ratio(loaded_time, robot_time) if robot_time > 0 else float("nan"),
        mpt_min=float(pickup_delay.mean() / 60.0) if pickup_delay.size else float("nan"),
        mtr=_ratio(misled_distance, total_distance) if total_distance > 0 else 0.0,
        err_pickup=_ratio(to_task_time, robot_time),
        idle_share=idle_share,
        **shares,
        throughput_per_h=_ratio(float(done.sum()), window / 3600.0),
        makespan_s=window,
        tasks_delivered=int(done.sum()),
        tasks_total=int(publish.size),
        utilisation=_ratio(loaded_time + moving_empty_time - blocked_time, robot_time),
        wait_mean_s=float(waits.mean()) if waits.size else float("nan"),
        wait_p95_s=float(np.percentile(waits, 95)) if waits.size else float("nan"),
        pickup_p95_s=float(np.percentile(pickup_delay, 95)) if pickup_delay.size else float("nan"),
        empty_distance_ratio=_ratio(empty_distance, total_distance),
        distance_m=total_distance,
        window_start_s=t0,
        window_end_s=t1,
        sector_completion=completion,
        blocked_share=_ratio(blocked_time, robot_time) if robot_time > 0 else 0.0,
        stuck_events=int(trace.stuck_events),
    )
