"""The allocation interface between the simulator and the allocators.

Each decision step the simulator hands an :class:`AllocationView` (what an allocator may see: the
robots, the *open* real tasks, the warehouse and the past task flow; the future only through the
methods marked **privileged**, for bounds) to an :class:`Allocator`, which answers with an
:class:`Assignment`: for some robots, a real task to fetch, a sector or a node to pre-position at,
or a release. Robots left out keep their current plan.

Rules the simulator enforces (an :class:`AssignmentError` names the offending entry):

* a robot appears at most once, a task at most once; indices in range;
* a loaded robot cannot be re-assigned (it is carrying a task);
* a task must be open: published and not yet picked up. Giving a task already held by another
  robot takes it away from that robot, which stops where it is (on the next node of its path)
  unless the same assignment gives it something else;
* a pre-positioning assignment sends the robot, empty, to a *target node* and holds it there until
  ``hold_until_s`` (absolute simulation time; ``inf`` = until told otherwise), then it is released
  to idle. ``SECTOR`` targets the sector's centre and serves that sector; ``NODE`` targets any
  reachable node and serves the sector given in ``sector`` (or, when that is -1, the node's own
  sector if it is a storage node, else none). Assigning a robot the target it already holds
  (same node, same sector) only updates the hold. The target node must exist and be reachable
  from the storage and stations;
* a robot waiting at its target node takes, at the moment it is published, a task that appears
  there and that no allocator could have seen yet (see :mod:`warehouse_env.sim.simulator`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from warehouse_env.world.warehouse import Warehouse


class AssignKind(IntEnum):
    """What an assignment entry asks a robot to do."""

    TASK = 0  # fetch the real task ``target``
    SECTOR = 1  # pre-position at the centre of sector ``target``
    RELEASE = 2  # stop and become idle (``target`` ignored)
    NODE = 3  # pre-position at node ``target``, serving sector ``sector`` (-1: the node's own)


class AssignmentError(ValueError):
    """An assignment that breaks the rules of this module; the message names the entry."""


@dataclass(frozen=True, eq=False)
class Assignment:
    """Decisions for some robots in one step.

    Attributes:
        robot: Robot of each entry. # (k,) int64
        kind: :class:`AssignKind` of each entry. # (k,) int8
        target: Task id (TASK), sector (SECTOR) or node (NODE); ignored for RELEASE. # (k,) int64
        hold_until_s: For SECTOR and NODE entries, when an unclaimed robot is released.
            # (k,) float64
        sector: For NODE entries, the sector the robot serves there (-1: the node's own sector
            if it is a storage node, else none); ignored otherwise. None = all -1. # (k,) int64
    """

    robot: np.ndarray
    kind: np.ndarray
    target: np.ndarray
    hold_until_s: np.ndarray
    sector: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __post_init__(self) -> None:
        robot = np.asarray(self.robot)
        k = robot.shape[0] if robot.ndim == 1 else -1
        if np.asarray(self.sector).size == 0 and k > 0:  # left out: no sector given
            object.__setattr__(self, "sector", np.full(k, -1, dtype=np.int64))
        values = {}
        for name in ("robot", "kind", "target", "hold_until_s", "sector"):
            value = np.asarray(getattr(self, name))
            if value.ndim != 1 or value.shape[0] != k:
                raise AssignmentError(
                    f"Assignment.{name} must be 1-D with one entry per robot ({k}); got shape "
                    f"{value.shape}"
                )
            # dtype kinds "i", "u": signed and unsigned integers (not bool)
            if name != "hold_until_s" and value.size and value.dtype.kind not in "iu":
                raise AssignmentError(
                    f"Assignment.{name} must hold integers; got dtype {value.dtype}"
                )
            values[name] = value
        object.__setattr__(self, "robot", values["robot"].astype(np.int64))
        object.__setattr__(self, "kind", values["kind"].astype(np.int8))
        object.__setattr__(self, "target", values["target"].astype(np.int64))
        object.__setattr__(self, "hold_until_s", np.asarray(values["hold_until_s"], np.float64))
        object.__setattr__(self, "sector", values["sector"].astype(np.int64))

    def __len__(self) -> int:
        return int(self.robot.shape[0])

    @classmethod
    def empty(cls) -> Assignment:
        """No decision: every robot keeps its plan."""
        none = np.zeros(0, dtype=np.int64)
        return cls(none, none.astype(np.int8), none, np.zeros(0))

    @classmethod
    def tasks(cls, robots: np.ndarray, tasks: np.ndarray) -> Assignment:
        """Robot ``robots[i]`` fetches task ``tasks[i]``."""
        robots = np.asarray(robots, dtype=np.int64)
        return cls(
            robots,
            np.full(robots.size, AssignKind.TASK, dtype=np.int8),
            np.asarray(tasks, dtype=np.int64),
            np.full(robots.size, np.inf),
        )

    @classmethod
    def sectors(
        cls, robots: np.ndarray, sectors: np.ndarray, hold_until_s: np.ndarray | float = np.inf
    ) -> Assignment:
        """Robot ``robots[i]`` pre-positions in sector ``sectors[i]`` until ``hold_until_s``."""
        robots = np.asarray(robots, dtype=np.int64)
        return cls(
            robots,
            np.full(robots.size, AssignKind.SECTOR, dtype=np.int8),
            np.asarray(sectors, dtype=np.int64),
            np.broadcast_to(np.asarray(hold_until_s, dtype=np.float64), robots.shape).copy(),
        )

    @classmethod
    def nodes(
        cls,
        robots: np.ndarray,
        nodes: np.ndarray,
        hold_until_s: np.ndarray | float = np.inf,
        sectors: np.ndarray | int = -1,
    ) -> Assignment:
        """Robot ``robots[i]`` pre-positions at node ``nodes[i]``, serving sector
        ``sectors[i]`` (-1: the node's own), until ``hold_until_s``."""
        robots = np.asarray(robots, dtype=np.int64)
        return cls(
            robots,
            np.full(robots.size, AssignKind.NODE, dtype=np.int8),
            np.asarray(nodes, dtype=np.int64),
            np.broadcast_to(np.asarray(hold_until_s, dtype=np.float64), robots.shape).copy(),
            np.broadcast_to(np.asarray(sectors, dtype=np.int64), robots.shape).copy(),
        )

    @classmethod
    def releases(cls, robots: np.ndarray) -> Assignment:
        """Robots ``robots`` stop and become idle."""
        robots = np.asarray(robots, dtype=np.int64)
        return cls(
            robots,
            np.full(robots.size, AssignKind.RELEASE, dtype=np.int8),
            np.full(robots.size, -1, dtype=np.int64),
            np.full(robots.size, np.inf),
        )

    @classmethod
    def concat(cls, parts: list[Assignment]) -> Assignment:
        """All entries of ``parts`` in order."""
        if not parts:
            return cls.empty()
        return cls(
            np.concatenate([p.robot for p in parts]),
            np.concatenate([p.kind for p in parts]),
            np.concatenate([p.target for p in parts]),
            np.concatenate([p.hold_until_s for p in parts]),
            np.concatenate([np.asarray(p.sector) for p in parts]),
        )


@dataclass(frozen=True, eq=False)
class FutureTasks:
    """Tasks still to be published (privileged data, for bounds only).

    Attributes:
        ids: Task ids. # (k,) int64
        publish_s: Publish times. # (k,) float64
        pickup: Pickup nodes. # (k,) int64
        sector: Pickup sectors. # (k,) int64
    """

    ids: np.ndarray
    publish_s: np.ndarray
    pickup: np.ndarray
    sector: np.ndarray

    def __len__(self) -> int:
        return int(self.ids.shape[0])


class ViewQueries(Protocol):
    """The queries an :class:`AllocationView` passes on, answered as of the current time (the
    simulator's methods of the same names)."""

    def robot_positions(self, robots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`AllocationView.robot_positions`."""
        ...

    def recent_completion(self, window_s: float) -> np.ndarray:
        """See :meth:`AllocationView.recent_completion`."""
        ...

    def future_counts(self, frames: int) -> np.ndarray:
        """See :meth:`AllocationView.future_counts`."""
        ...

    def future_tasks(self, horizon_s: float) -> FutureTasks:
        """See :meth:`AllocationView.future_tasks`."""
        ...

    def published_since(self, t_s: float) -> np.ndarray:
        """See :meth:`AllocationView.published_since`."""
        ...

    def published_history(self, frames: int) -> np.ndarray:
        """See :meth:`AllocationView.history`."""
        ...


class AllocationView:
    """What an allocator sees at a decision step. Arrays are read-only views of the simulator.

    The simulator builds it (:meth:`~warehouse_env.sim.simulator.Simulator.view`), handing over
    its arrays and an object answering the :class:`ViewQueries` (itself); the view reads nothing
    else.

    Attributes:
        now_s: Simulation time, seconds from the episode start.
        warehouse: The warehouse (roadmap, sectors, distance table).
        speed_mps: Robot speed.
        robot_state: :class:`~warehouse_env.types.RobotState` of each robot. # (R,) int8
        robot_task: Task each robot is fetching or carrying, -1 if none. # (R,) int64
        robot_sector: Sector each robot is pre-positioned for, -1 if none. # (R,) int64
        robot_target_node: Node each pre-positioning robot heads to or waits at, -1 for robots
            not pre-positioning. # (R,) int64
        robot_hold_until_s: End of each pre-positioning hold. # (R,) float64
        robot_pending_sector: Sector that each robot's pre-positioning trip so far serves, -1 if
            none: it stays set while the robot fetches a task of that sector, until the pickup
            decides whether the trip was well guided (see the simulator's MTR bookkeeping).
            # (R,) int64
        robot_pending_m: Distance driven on that trip: what becomes misguided if the robot
            serves another sector. # (R,) float64
        open_tasks: Ids of the published tasks not yet picked up, ascending. # (k,) int64
        open_pickup: # (k,) int64
        open_dropoff: # (k,) int64
        open_sector: # (k,) int64
        open_publish_s: # (k,) float64
        open_robot: Robot each open task is assigned to, -1 if none. # (k,) int64
        robot_current_node: Under traffic, the node each robot stands on now (a loaded robot's
            too); None without traffic, where a moving robot is between nodes. # (R,) int64
    """

    robot_current_node: np.ndarray | None = None

    def __init__(
        self,
        *,
        queries: ViewQueries,
        now_s: float,
        warehouse: Warehouse,
        speed_mps: float,
        frame_s: float,
        robot_state: np.ndarray,
        robot_task: np.ndarray,
        robot_sector: np.ndarray,
        robot_target_node: np.ndarray,
        robot_hold_until_s: np.ndarray,
        robot_pending_sector: np.ndarray,
        robot_pending_m: np.ndarray,
        open_tasks: np.ndarray,
        open_pickup: np.ndarray,
        open_dropoff: np.ndarray,
        open_sector: np.ndarray,
        open_publish_s: np.ndarray,
        open_robot: np.ndarray,
    ) -> None:
        self._queries = queries
        self._frame_s = frame_s
        self.now_s = now_s
        self.warehouse = warehouse
        self.speed_mps = speed_mps
        self.robot_state = robot_state
        self.robot_task = robot_task
        self.robot_sector = robot_sector
        self.robot_target_node = robot_target_node
        self.robot_hold_until_s = robot_hold_until_s
        self.robot_pending_sector = robot_pending_sector
        self.robot_pending_m = robot_pending_m
        self.open_tasks = open_tasks
        self.open_pickup = open_pickup
        self.open_dropoff = open_dropoff
        self.open_sector = open_sector
        self.open_publish_s = open_publish_s
        self.open_robot = open_robot
        self._positions: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def num_robots(self) -> int:
        return int(self.robot_state.shape[0])

    def robot_positions(self, robots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Where each robot will next stand and when it is there.

        Args:
            robots: Only these robots, in this order (all when None). Once every robot's
                position is known (a call with None), any subset is read from it; before,
                asking only for the robots you need is cheaper (a moving robot's position
                needs its path).

        Returns:
            ``node``: the node each robot is at, or the next node of its path, or (loaded) its
            drop-off station. # (R,) int64
            ``ready_s``: the absolute time it is there and free to start a new leg (for a loaded
            robot, the end of unloading). # (R,) float64
        """
        if robots is not None:
            if self._positions is not None:
                node, ready = self._positions
                picked = np.asarray(robots, dtype=np.int64)
                return node[picked], ready[picked]
            return self._queries.robot_positions(robots)
        if self._positions is None:
            self._positions = self._queries.robot_positions(None)
        return self._positions

    def recent_completion(self, window_s: float) -> np.ndarray:
        """Per sector, the share of tasks published in the last ``window_s`` seconds already
        picked up (1 where none was published): the sector's current completion rate. # (λ,)"""
        return self._queries.recent_completion(window_s)

    def future_counts(self, frames: int) -> np.ndarray:
        """**Privileged**: the true task counts per sector of the current and next frames.
        Only oracle policies (upper bounds) may call it. # (frames, λ)"""
        return self._queries.future_counts(frames)

    def future_tasks(self, horizon_s: float) -> FutureTasks:
        """**Privileged**: the tasks that will be published after now and at most ``horizon_s``
        seconds from now, in publish order. Only bounds (``clairvoyant-km``) may call it."""
        return self._queries.future_tasks(horizon_s)

    def published_since(self, t_s: float) -> np.ndarray:
        """Tasks published per sector in ``[t_s, now]`` (the past only). # (λ,) int64"""
        return self._queries.published_since(t_s)

    @property
    def frame_s(self) -> float:
        return float(self._frame_s)

    def history(self, frames: int) -> np.ndarray:
        """Tasks published per sector in the last ``frames`` complete frames (zero-padded before
        the episode start), oldest first. # (frames, num_sectors) float32"""
        return self._queries.published_history(frames)


@runtime_checkable
class Allocator(Protocol):
    """An allocation policy: ``assignment = allocator(view)`` once per decision step."""

    name: str

    def reset(self, warehouse: Warehouse, num_robots: int) -> None:
        """Clears any state before a new episode."""

    def __call__(self, view: AllocationView) -> Assignment:
        """Decides this step's assignment."""
