"""The motion model: how far a robot on an empty leg has got, and where it next stands.

v0 models free flow (DESIGN 3.4, traffic ``none``): every robot drives at ``speed_mps`` along a
shortest path read from the distance table and passes through the others, so a leg of ``d``
metres takes ``d / speed_mps`` seconds and a robot's progress is a function of the time since it
departed. It is a module of its own because it is the part the traffic model (one robot per node,
PIBT: :class:`~warehouse_env.sim.traffic.TrafficMotion`) replaces: the simulator core has it start
legs (departure, leg length, arrival event) and asks it only for leg times, the distance driven and
where moving robots stand. It reads and writes the robot state through :class:`MovingFleet` (the
simulator's arrays) and owns only its per-leg cursors.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from warehouse_env.types import RobotState
from warehouse_env.world.warehouse import Warehouse

# Plain ints: comparing numpy values with enum members in hot loops is slow.
TO_PICKUP, PREPOSITIONING = int(RobotState.TO_PICKUP), int(RobotState.PREPOSITIONING)


class MovingFleet(Protocol):
    """The robot state the motion model reads: the simulator's, as of ``now_s``.

    Attributes:
        now_s: Simulation time.
        robot_state: :class:`~warehouse_env.types.RobotState` of each robot. # (R,) int8
        robot_node: The node a robot stands at or its leg started from; a loaded robot's
            drop-off. # (R,) int64
        robot_ready_s: Idle: time at the node; moving: departure; loaded: end of unloading.
            # (R,) float64
        robot_goal: Target node of the leg. # (R,) int64
        robot_leg_m: Length of the leg. # (R,) float64
        robot_arrived: A pre-positioning robot at its target node. # (R,) bool
        robot_next_event_s: When each robot's next event is due. # (R,) float64

    The motion model writes the leg fields (``robot_ready_s`` to ``robot_arrived``) and the
    arrival event when a leg starts; the simulator core writes everything else.
    """

    now_s: float
    robot_state: np.ndarray
    robot_node: np.ndarray
    robot_ready_s: np.ndarray
    robot_goal: np.ndarray
    robot_leg_m: np.ndarray
    robot_arrived: np.ndarray
    robot_next_event_s: np.ndarray


class FreeFlowMotion:
    """Robots driving at a constant speed along shortest paths, through each other.

    Args:
        warehouse: The warehouse (roadmap and distance table).
        speed_mps: Robot speed.
        fleet: The robot state to read (the simulator).
        start: Start node of each robot, where every cursor begins. # (R,) int64
    """

    def __init__(
        self, warehouse: Warehouse, speed_mps: float, fleet: MovingFleet, start: np.ndarray
    ) -> None:
        self.warehouse = warehouse
        self.speed_mps = speed_mps
        self.fleet = fleet
        self.cursor_node = start.copy()  # (R,) see moving_positions
        self.cursor_m = np.zeros(start.size)  # (R,) leg distance at the cursor node
        # moving_positions' answers at time _memo_t (a decision step asks for the same robots
        # up to three times: the matcher, the holding, the stops); a leg started since is stale.
        self._memo_t = np.nan
        self._memo_valid = np.zeros(start.size, dtype=bool)  # (R,)
        self._memo_node = np.zeros(start.size, dtype=np.int64)  # (R,)
        self._memo_ready = np.zeros(start.size)  # (R,)
        self._memo_driven = np.zeros(start.size)  # (R,)

    def leg_time(self, distance_m: Any) -> Any:
        """Seconds to drive ``distance_m`` (a number or an array)."""
        return distance_m / self.speed_mps

    def driven_m(self, t: float) -> np.ndarray:
        """Distance each robot has driven on its leg by ``t`` (meaningful for robots moving
        empty). # (R,) float64"""
        fleet = self.fleet
        return np.clip((t - fleet.robot_ready_s) * self.speed_mps, 0.0, fleet.robot_leg_m)

    def start_legs(self, robots: np.ndarray, goals: np.ndarray, t: float) -> None:
        """Sends each robot from its node (once free) to its goal along a shortest path: sets
        its departure, goal, leg length and arrival event."""
        if robots.size == 0:
            return
        fleet = self.fleet
        depart = np.maximum(t, fleet.robot_ready_s[robots])
        distance = self.warehouse.distances.between(fleet.robot_node[robots], goals)
        fleet.robot_ready_s[robots] = depart
        fleet.robot_goal[robots] = goals
        fleet.robot_leg_m[robots] = distance
        fleet.robot_arrived[robots] = False
        fleet.robot_next_event_s[robots] = depart + self.leg_time(distance)
        self.reset_cursors(robots)

    def reset_cursors(self, robots: np.ndarray | int) -> None:
        """Puts the cursors of ``robots`` at the start of the legs they begin now (at their
        ``robot_node``)."""
        self.cursor_node[robots] = self.fleet.robot_node[robots]
        self.cursor_m[robots] = 0.0
        self._memo_valid[robots] = False

    def moving_positions(
        self, robots: np.ndarray, t: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where robots moving empty (not yet arrived) will next stand if stopped at ``t``.

        Each robot keeps a cursor on its leg: the first node of its shortest path at or beyond the
        distance it has driven. Cursors only move forwards, a few hops per decision step, all
        robots at once, by walking down the distance field to the leg's goal (the same next-hop
        rule as :meth:`DistanceTable.path`).

        Returns:
            node, the time it is there, and the distance driven on the leg up to it. # (k,) each
        """
        if t != self._memo_t:
            self._memo_t = t
            self._memo_valid[:] = False
        valid = self._memo_valid[robots]
        if not valid.all():
            todo = robots[~valid]
            node, ready, driven = self._walk(todo, t)
            self._memo_node[todo] = node
            self._memo_ready[todo] = ready
            self._memo_driven[todo] = driven
            self._memo_valid[todo] = True
        return self._memo_node[robots], self._memo_ready[robots], self._memo_driven[robots]

    def _walk(self, robots: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`moving_positions` without the memo: moves the cursors of ``robots`` (distinct)
        up to ``t``."""
        fleet = self.fleet
        depart = fleet.robot_ready_s[robots]
        leg = fleet.robot_leg_m[robots]
        travelled = np.clip((t - depart) * self.speed_mps, 0.0, leg)
        heads_of, lengths_of = self.warehouse.roadmap.padded_out_edges
        goal = fleet.robot_goal[robots]
        table = self.warehouse.distances
        goal_rows = table.dense_rows(goal)  # the fast path when every goal is a table target
        active = (self.cursor_m[robots] < travelled) & (self.cursor_node[robots] != goal)
        while active.any():
            idx = robots[active]
            node = self.cursor_node[idx]
            heads = heads_of[node]  # (k, max_degree); padding repeats the node, at infinite length
            lengths = lengths_of[node]
            if goal_rows is not None:
                field = table.from_rows(goal_rows[active], heads)
            else:
                field = table.between(heads, goal[active][:, None])
            j = np.argmin(lengths + field, axis=1)
            pick = np.arange(idx.size)
            self.cursor_node[idx] = heads[pick, j]
            self.cursor_m[idx] += lengths[pick, j]
            active[active] = (self.cursor_m[idx] < travelled[active]) & (
                self.cursor_node[idx] != goal[active]
            )
        node = self.cursor_node[robots].copy()
        driven = np.minimum(self.cursor_m[robots], leg)
        at_goal = node == goal
        driven[at_goal] = leg[at_goal]
        not_left = travelled <= 0.0
        node[not_left] = fleet.robot_node[robots[not_left]]
        driven[not_left] = 0.0
        return node, depart + driven / self.speed_mps, driven

    def robot_positions(self, robots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Node each robot stands at or will next reach, and when (see
        :meth:`~warehouse_env.sim.allocation.AllocationView.robot_positions`).

        Args:
            robots: Only these robots (all when None); the result is aligned with them.
        """
        fleet = self.fleet
        robots = (
            np.arange(fleet.robot_state.size)
            if robots is None
            else np.asarray(robots, dtype=np.int64)
        )
        node = fleet.robot_node[robots].copy()
        ready = fleet.robot_ready_s[robots].copy()
        state = fleet.robot_state[robots]
        empty = (state == TO_PICKUP) | (state == PREPOSITIONING)
        arrived = fleet.robot_arrived[robots]
        moving = np.flatnonzero(empty & ~arrived)
        if moving.size:
            node[moving], ready[moving], _ = self.moving_positions(robots[moving], fleet.now_s)
        node[arrived] = fleet.robot_goal[robots[arrived]]
        ready[arrived] = np.maximum(fleet.now_s, ready[arrived])
        return node, ready
