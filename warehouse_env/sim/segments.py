"""The episode's record: robot segments as they happen, and the MTR bookkeeping of pre-positioning.

Every leg a robot drives (to a pickup, to a pre-positioning target, loaded) is recorded as a
segment (robot, kind, start, end, distance) in a :class:`SegmentLog`, from which the simulator
builds the :class:`~warehouse_env.sim.metrics.Trace`. Whether a pre-positioning segment was
*misguided* (for MTR) is known only later, so its id stays in :class:`PendingLegs` until the
robot picks up a task in the sector it serves or at its target node (well guided) or does
anything else (misguided); see the simulator's module docstring for the rule. These are apart
from the simulator core because they only record: they never decide where a robot goes.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np


class SegmentLog:
    """The segments recorded so far, one entry per segment in each list."""

    def __init__(self) -> None:
        self.robot: list[int] = []
        self.kind: list[int] = []  # SegmentKind values
        self.start: list[float] = []
        self.end: list[float] = []
        self.distance: list[float] = []
        self.misled: list[bool] = []
        self.blocked: list[float] = []  # seconds of the segment spent blocked (traffic only)

    def __deepcopy__(self, memo: dict[int, Any]) -> SegmentLog:
        """A copy whose lists are copied shallowly: their items are immutable numbers, so this
        is a full copy, many times faster than copying item by item (the residual env copies
        the simulator once a frame for its ``vs_floor`` reward)."""
        out = SegmentLog.__new__(SegmentLog)
        memo[id(self)] = out
        for name, value in self.__dict__.items():
            setattr(out, name, value.copy() if isinstance(value, list) else copy.deepcopy(value))
        return out

    def record(
        self, r: int, kind: int, start: float, end: float, distance: float, blocked_s: float = 0.0
    ) -> int:
        """Records one segment of robot ``r``; returns its id."""
        self.robot.append(r)
        self.kind.append(int(kind))
        self.start.append(start)
        self.end.append(end)
        self.distance.append(distance)
        self.misled.append(False)
        self.blocked.append(blocked_s)
        return len(self.robot) - 1

    def record_many(
        self,
        robots: np.ndarray,
        kinds: np.ndarray,
        starts: np.ndarray,
        ends: np.ndarray,
        distances: np.ndarray,
        blocked_s: np.ndarray | None = None,
    ) -> np.ndarray:
        """Records several segments; returns their ids. # (k,) int64"""
        first = len(self.robot)
        self.robot.extend(robots.tolist())
        self.kind.extend(kinds.tolist())
        self.start.extend(starts.tolist())
        self.end.extend(ends.tolist())
        self.distance.extend(distances.tolist())
        self.misled.extend([False] * robots.size)
        self.blocked.extend([0.0] * robots.size if blocked_s is None else blocked_s.tolist())
        return np.arange(first, first + robots.size)


class PendingLegs:
    """Each robot's pre-positioning segments whose MTR verdict is still open.

    Args:
        num_robots: Fleet size R.
        log: The log the segment ids refer to; a verdict of misguided sets their flags there.
    """

    def __init__(self, num_robots: int, log: SegmentLog) -> None:
        self.log = log
        self.segments: list[list[int]] = [[] for _ in range(num_robots)]  # segment ids per robot
        self.count = np.zeros(num_robots, dtype=np.int64)  # (R,) len(self.segments[r])
        self.sector = np.full(num_robots, -1, dtype=np.int64)  # (R,) sector of the pending legs
        self.node = np.full(num_robots, -1, dtype=np.int64)  # (R,) target node of the pending legs
        self.driven_m = np.zeros(num_robots)  # (R,) distance driven on the pending legs

    def add(self, r: int, segment: int) -> None:
        """Robot ``r``'s pre-positioning segment ``segment`` (of the log) is pending."""
        self.segments[r].append(segment)
        self.count[r] += 1
        self.driven_m[r] += self.log.distance[segment]

    def resolve(self, robots: np.ndarray, misled: np.ndarray | bool) -> None:
        """Ends the pending legs of ``robots`` (distinct); those of the robots with ``misled``
        set end misguided. # robots, misled: (k,)"""
        flags = self.log.misled
        for r, bad in zip(
            robots.tolist(), np.broadcast_to(misled, robots.shape).tolist(), strict=True
        ):
            if bad:
                for i in self.segments[r]:
                    flags[i] = True
            self.segments[r] = []
        self.count[robots] = 0
        self.sector[robots] = -1
        self.node[robots] = -1
        self.driven_m[robots] = 0.0

    def misled_by(self, robots: np.ndarray, sector: np.ndarray, node: np.ndarray) -> np.ndarray:
        """Whether the pending legs of ``robots`` were misguided if each now serves ``sector`` at
        ``node`` (a pickup, or a new pre-positioning target): neither the sector it served nor
        its target node. # (k,) bool"""
        pending_sector = self.sector[robots]
        same_sector = (pending_sector >= 0) & (sector == pending_sector)
        return ~same_sector & (node != self.node[robots])

    def misled_if_ended(self) -> list[bool]:
        """The log's misguided flags with every pending leg counted misguided, as at the end of
        an episode. # (num_segments,)"""
        misled = list(self.log.misled)
        for pending in self.segments:
            for i in pending:
                misled[i] = True
        return misled
