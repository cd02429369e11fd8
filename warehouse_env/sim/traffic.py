"""The simulator with traffic: robots occupy cells, wait for each other, and are planned by PIBT.

``SimConfig(traffic="pibt")`` selects it (:func:`~warehouse_env.sim.simulator.make_simulator`).
What changes against free flow (DESIGN 3.4):

* time inside a decision step advances in **ticks** of one cell move (``tick_s`` = the shortest
  edge over ``speed_mps``: 1 s for 1 m cells at 1 m/s); the decision interval must be a whole
  number of ticks;
* every robot (idle, empty, loaded) stands on exactly one node at every tick; in a tick it waits
  or moves along one roadmap edge, planned for all robots at once by
  :class:`~warehouse_env.traffic.pibt.PibtPlanner` (no two robots on a node, no swaps; an edge
  longer than a cell takes its length in time). The node of every robot at every tick is kept
  (:meth:`TrafficSimulator.tick_nodes`) and checks clean with
  :func:`~warehouse_env.traffic.check.check_plan`;
* loading and unloading hold the robot on its cell for ``load_s`` / ``unload_s`` (rounded up to
  ticks); others queue for the cell; the loaded leg is driven, not jumped;
* PIBT priority: a robot leaving a dead end first (it frees the only way in), then robots with a
  target by the time since they got it (so nobody starves), then robots waiting at their target,
  then idle robots, which are pushed aside when in the way (an idle robot in a dead end, where
  pushing cannot reach it, steps out when another robot needs its cell);
* **parking**: robots pre-positioned at one node would need one cell; each pre-positioning robot
  gets its own *parking node*: the target itself when free, else the nearest node to it that no
  other pre-positioning robot parks on (dead ends excluded). A waiting robot takes a task
  published at its target node (the allocator's) or its parking node when no allocator could
  have seen it, as without traffic; it then drives the few cells to the pickup;
* **blocked time**: a robot with a target that stands because another robot is in the way is
  blocked; the blocked seconds of each leg go into its segment (``blocked_share``). A robot that
  gets no nearer its target for ``stuck_s`` counts one ``stuck_event`` (and goes on trying).

Allocators see the same view as without traffic, plus ``robot_current_node``. Deterministic: no
randomness is drawn.
"""

from __future__ import annotations

import numpy as np

from warehouse_env.sim.allocation import AllocationView
from warehouse_env.sim.metrics import SegmentKind
from warehouse_env.sim.simulator import Simulator
from warehouse_env.traffic.pibt import PibtPlanner
from warehouse_env.types import NodeRole, RobotState

IDLE, TO_PICKUP, PREPOSITIONING, LOADED = (int(s) for s in RobotState)
SEG_TO_PICKUP, SEG_PREPOSITION, SEG_LOADED = (int(k) for k in SegmentKind)
NO_SERVICE, LOADING, UNLOADING = 0, 1, 2
PARKING_CANDIDATES = 64  # nearest nodes kept per target for parking


class TrafficMotion:
    """The motion model under traffic: the simulator core's interface to where robots are.

    Legs are driven tick by tick by :class:`TrafficSimulator`; this adapter answers what the core
    asks of a motion model (leg times, the distance driven, where a stopped robot stands) from the
    traffic state, and hands new legs to the simulator.
    """

    def __init__(self, sim: TrafficSimulator) -> None:
        self.sim = sim

    def leg_time(self, distance_m: object) -> object:
        """Seconds to drive ``distance_m`` free of traffic (an estimate under traffic)."""
        return distance_m / self.sim.config.speed_mps  # type: ignore[operator]

    def driven_m(self, t: float) -> np.ndarray:
        """Distance each robot has driven on its current leg. # (R,) float64"""
        return self.sim.leg_driven_m.copy()

    def start_legs(self, robots: np.ndarray, goals: np.ndarray, t: float) -> None:
        """Starts empty legs: to a pickup, or to a pre-positioning target (parked)."""
        self.sim.start_empty_legs(robots, goals, t)

    def reset_cursors(self, robots: np.ndarray | int) -> None:
        """Nothing to reset: a robot's position is its node at the current tick."""

    def moving_positions(
        self, robots: np.ndarray, t: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where robots on an empty leg stand (their node now), since when, and how far they
        drove on the leg. # (k,) each"""
        sim = self.sim
        return sim.tick_node[robots].copy(), np.full(robots.size, t), sim.leg_driven_m[robots]

    def robot_positions(self, robots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Node each robot stands at (a loaded robot: its drop-off) and when it is free there
        (loaded robots: an estimate, free of traffic, of the end of unloading)."""
        sim = self.sim
        robots = np.arange(sim.num_robots) if robots is None else np.asarray(robots, dtype=np.int64)
        loaded = sim.robot_state[robots] == LOADED
        node = np.where(loaded, sim.robot_node[robots], sim.tick_node[robots])
        ready = np.where(loaded, sim.robot_ready_s[robots], sim.now_s)
        return node, ready


class TrafficSimulator(Simulator):
    """Robots on a warehouse that occupy cells, planned by PIBT (module docstring).

    Args: as :class:`~warehouse_env.sim.simulator.Simulator`; ``config.traffic`` is "pibt".
    """

    def reset(self) -> None:
        super().reset()
        warehouse, cfg = self.warehouse, self.config
        start = self._robot_start
        if np.unique(start).size != start.size:
            raise ValueError(
                "traffic 'pibt' needs every robot to start on its own node; two robots share "
                "one in robot_start"
            )
        self.cell_m = float(np.min(warehouse.roadmap.length))
        self.tick_s = self.cell_m / cfg.speed_mps
        per_step = cfg.decision_interval_s / self.tick_s
        if abs(per_step - round(per_step)) > 1e-9 or round(per_step) < 1:
            raise ValueError(
                f"traffic 'pibt' advances in ticks of {self.tick_s:g} s (one {self.cell_m:g} m "
                f"cell at {cfg.speed_mps:g} m/s); SimConfig.decision_interval_s = "
                f"{cfg.decision_interval_s:g} s is not a whole number of ticks"
            )
        self.ticks_per_step = round(per_step)
        self._planner = PibtPlanner(warehouse.roadmap, warehouse.distances, self.cell_m)
        self._motion = TrafficMotion(self)  # type: ignore[assignment]
        r = start.size
        self.tick_node = start.copy()  # (R,) the node each robot stands on now
        self.move_goal = np.full(r, -1, dtype=np.int64)  # (R,) where it drives to, -1 none
        self.service = np.zeros(r, dtype=np.int8)  # (R,) NO_SERVICE, LOADING, UNLOADING
        self.service_until_s = np.zeros(r)  # (R,) end of the loading or unloading
        self.credit = np.zeros(r)  # (R,) metres saved towards an edge longer than a cell
        self.leg_driven_m = np.zeros(r)  # (R,) distance driven on the current leg
        self.leg_blocked_s = np.zeros(r)  # (R,) blocked seconds on the current leg
        self.goal_since_s = np.zeros(r)  # (R,) when the current goal was given (priority)
        self.best_left_m = np.full(r, np.inf)  # (R,) nearest it has come to its goal
        self.progress_s = np.zeros(r)  # (R,) when it last came nearer
        self.stuck = np.zeros(r, dtype=bool)  # (R,) counted stuck on this goal
        self.parking = np.full(r, -1, dtype=np.int64)  # (R,) parking node, pre-positioning
        self._ticks: list[np.ndarray] = [start.astype(np.int32)]
        self._blocked: list[np.ndarray] = []
        self._parking_order: dict[int, list[int]] = {}

    # ------------------------------------------------------------------ reads
    def tick_nodes(self) -> np.ndarray:
        """The node of every robot at every tick so far, the start included.
        # (ticks + 1, R) int32"""
        return np.stack(self._ticks)

    def tick_blocked(self) -> np.ndarray:
        """Which robots were blocked in each tick so far (had a target, stood because another
        robot was in the way). # (ticks, R) bool"""
        r = self.num_robots
        return np.stack(self._blocked) if self._blocked else np.zeros((0, r), dtype=bool)

    def view(self) -> AllocationView:
        view = super().view()
        view.robot_current_node = self.tick_node
        return view

    # ------------------------------------------------------------------ legs
    def start_empty_legs(self, robots: np.ndarray, goals: np.ndarray, t: float) -> None:
        """Sends robots standing at ``robot_node`` (their tick node) towards ``goals``."""
        if robots.size == 0:
            return
        pre = self.robot_state[robots] == PREPOSITIONING
        drive_to = goals.copy()
        if pre.any():
            drive_to[pre] = self._park(robots[pre], goals[pre])
        self.robot_ready_s[robots] = np.maximum(t, self.robot_ready_s[robots])
        self.robot_goal[robots] = drive_to
        self.robot_leg_m[robots] = self.warehouse.distances.between(self.robot_node[robots], goals)
        self.robot_arrived[robots] = False
        self.robot_next_event_s[robots] = np.inf  # arrivals come from the ticks
        self._new_goal(robots, drive_to, t)
        self.parking[robots[pre]] = drive_to[pre]

    def _new_goal(self, robots: np.ndarray, goals: np.ndarray, t: float) -> None:
        self.move_goal[robots] = goals
        self.leg_driven_m[robots] = 0.0
        self.leg_blocked_s[robots] = 0.0
        self.goal_since_s[robots] = t
        self.best_left_m[robots] = np.inf
        self.progress_s[robots] = t
        self.stuck[robots] = False

    def _park(self, robots: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """A parking node for each pre-positioning robot: its target when no other robot parks
        there, else the nearest free one (module docstring). # (k,) int64"""
        mine = np.isin(np.arange(self.num_robots), robots)
        others = (self.robot_state == PREPOSITIONING) & ~mine & (self.parking >= 0)
        taken = set(self.parking[others].tolist())
        out = np.empty(robots.size, dtype=np.int64)
        extra: list[int] = []
        for i, target in enumerate(targets.tolist()):
            spot = target
            if target in taken or self._planner.dead_end[target]:
                spot = next((v for v in self._parking_nodes(target) if v not in taken), target)
                if spot != target:
                    extra.append(spot)
            taken.add(spot)
            out[i] = spot
        if extra:
            self.warehouse.distances.add_targets(np.unique(extra))
        return out

    def _parking_nodes(self, target: int) -> list[int]:
        order = self._parking_order.get(target)
        if order is None:
            roadmap = self.warehouse.roadmap
            self.warehouse.distances.add_targets(np.array([target]))
            row = self.warehouse.distances.between(np.arange(roadmap.num_nodes), target)
            ok = ~self._planner.dead_end & (roadmap.role != NodeRole.STATION) & np.isfinite(row)
            ok[target] = False
            nodes = np.flatnonzero(ok)
            nearest = nodes[np.argsort(row[nodes], kind="stable")[:PARKING_CANDIDATES]]
            order = nearest.tolist()
            self._parking_order[target] = order
        return order

    def _close_empty_legs(self, robots: np.ndarray, moving: np.ndarray, t: float) -> None:
        """Records the empty legs of stopped robots as driven so far (blocked time included);
        each then stands idle where it is. # robots, moving: (k,)"""
        arrived = moving & self.robot_arrived[robots]
        en_route = robots[moving & ~arrived]
        if en_route.size:
            began = self.robot_ready_s[en_route]
            went = (t > began) | (self.leg_driven_m[en_route] > 0)
            who = en_route[went]
            if who.size:
                self._record_empty_legs(
                    who, np.full(who.size, t), self.leg_driven_m[who], self.leg_blocked_s[who]
                )
            self.robot_ready_s[en_route] = t
        at_goal = robots[arrived]
        self.robot_ready_s[at_goal] = np.maximum(t, self.robot_ready_s[at_goal])
        self.robot_node[robots] = self.tick_node[robots]
        self.move_goal[robots] = -1
        self.parking[robots] = -1
        self.leg_driven_m[robots] = 0.0
        self.leg_blocked_s[robots] = 0.0

    # ------------------------------------------------------------------ task events
    def _begin_loading(self, r: int, t: float) -> None:
        """Robot r is at its task's pickup at t: the pickup is recorded, loading starts."""
        self._log.record(
            r,
            SEG_TO_PICKUP,
            float(self.robot_ready_s[r]),
            t,
            float(self.leg_driven_m[r]),
            float(self.leg_blocked_s[r]),
        )
        task = self._pick_up(r, t)
        dropoff = int(self.tasks.dropoff[task])
        self.robot_state[r] = LOADED
        self._loaded_since[r] = t
        self.robot_node[r] = dropoff
        self.robot_goal[r] = -1
        self.parking[r] = -1
        self.service[r] = LOADING
        self.service_until_s[r] = t + self.config.load_s
        self._new_goal(np.array([r]), np.array([dropoff]), t)
        self.robot_ready_s[r] = (
            t
            + self.config.load_s
            + self.config.unload_s
            + float(
                self._motion.leg_time(self.warehouse.distances.between(self.tick_node[r], dropoff))
            )
        )

    def _deliver(self, r: int, t: float) -> None:
        """Robot r ends unloading at t: the loaded segment is recorded, the robot is idle."""
        task = int(self.robot_task[r])
        start = float(self._loaded_since[r])
        self._log.record(
            r, SEG_LOADED, start, t, float(self.leg_driven_m[r]), float(self.leg_blocked_s[r])
        )
        self.task_delivered_s[task] = t
        self.delivered += 1
        self._loaded_closed_s += t - start
        self._loaded_since[r] = np.nan
        self.robot_state[r] = IDLE
        self.robot_task[r] = -1
        self.robot_ready_s[r] = t
        self.robot_node[r] = self.tick_node[r]
        self.service[r] = NO_SERVICE
        self._new_goal(np.array([r]), np.array([-1]), t)

    def _claim(self, r: int, task: int, t: float) -> None:
        """Robot r, waiting for its target, takes ``task`` published there at t."""
        self._pending_claim(r, task, t)
        if self.tick_node[r] == self.tasks.pickup[task]:
            self._begin_loading(r, t)

    def _pending_claim(self, r: int, task: int, t: float) -> None:
        """The hand-over of the core, with the leg from where the robot stands."""
        node = self._hand_over(r, task, t)
        self.robot_node[r] = self.tick_node[r]
        self.robot_leg_m[r] = float(self.warehouse.distances.between(self.tick_node[r], node))
        self.parking[r] = -1
        self._new_goal(np.array([r]), np.array([node]), t)

    def _claimable(self, r: int, t: float) -> int:
        """A task of the current step published by t at robot r's target or parking node that
        no robot holds, or -1."""
        for node in (int(self.robot_target_node[r]), int(self.parking[r])):
            if node >= 0:
                task = self._claimable_at(node, t)
                if task >= 0:
                    return task
        return -1

    # ------------------------------------------------------------------ time
    def advance(self, t_end: float) -> None:
        """Runs the ticks up to ``t_end`` and publishes the tasks due by then."""
        lo = self._published
        hi = int(np.searchsorted(self.tasks.publish_s, t_end, side="right"))
        self._step_tasks = (lo, hi)
        t0 = self.now_s
        ticks = round((t_end - t0) / self.tick_s)
        for k in range(ticks):
            self._tick(t0 + k * self.tick_s, t0 + (k + 1) * self.tick_s)
        self._end_services_and_holds(t_end)  # what ends at t_end is over before the decision
        self._step_tasks = (hi, hi)
        self.now_s = t_end
        self._publish(t_end)
        self._estimate_loaded_ready()

    def _tick(self, t: float, t_next: float) -> None:
        self._end_services_and_holds(t)
        goal = np.where(self.service != NO_SERVICE, -1, self.move_goal)
        fixed = self.service != NO_SERVICE
        node = self.tick_node
        heading = (goal >= 0) & (goal != node)
        leaving = heading & self._planner.dead_end[node]
        priority = np.where(heading, 1.0 + (t - self.goal_since_s), 0.0)
        priority = np.where((goal >= 0) & ~heading, 0.5, priority)
        priority = np.where(leaving, np.inf, priority)
        plan = self._planner.step(node, goal, fixed, priority, self.credit)
        moved = plan.next_node != node
        blocked = heading & ~moved & ~plan.waits_for_credit
        self.leg_driven_m += plan.moved_m
        self.leg_blocked_s[blocked] += self.tick_s
        step = self.cell_m
        self.credit = np.where(
            moved,
            np.maximum(self.credit + step - plan.moved_m, 0.0),
            np.where(plan.waits_for_credit, self.credit + step, 0.0),
        )
        self.tick_node = plan.next_node
        self._ticks.append(self.tick_node.astype(np.int32))
        self._blocked.append(blocked)
        at_goal = (goal >= 0) & (self.tick_node == goal)
        self.goal_since_s[at_goal] = t_next  # PIBT's reset of the priority
        nearer = heading & (plan.distance_left < self.best_left_m - 1e-9)
        self.best_left_m[nearer] = plan.distance_left[nearer]
        self.progress_s[nearer] = t_next
        late = heading & ~nearer & ~self.stuck & (t_next - self.progress_s >= self.config.stuck_s)
        late &= ~at_goal
        self.stuck_events += int(late.sum())
        self.stuck[late] = True
        # At its goal a robot has made its progress; pushed off later, it starts afresh.
        self.best_left_m[at_goal] = np.inf
        self.progress_s[at_goal] = t_next
        self.stuck[at_goal] = False
        self._arrivals(t_next)
        self._claims_at_publish(t, t_next)

    def _end_services_and_holds(self, t: float) -> None:
        done = np.flatnonzero((self.service != NO_SERVICE) & (self.service_until_s <= t + 1e-9))
        for r in done.tolist():
            if self.service[r] == LOADING:
                self.service[r] = NO_SERVICE
                self.goal_since_s[r] = t
            else:
                self._deliver(r, t)
        expired = np.flatnonzero(
            (self.robot_state == PREPOSITIONING) & (self.robot_hold_until_s <= t + 1e-9)
        )
        if expired.size:
            self._stop_many(expired, t)
            self._pending.resolve(expired, misled=True)

    def _arrivals(self, t: float) -> None:
        at = np.flatnonzero(
            (self.move_goal >= 0) & (self.tick_node == self.move_goal) & (self.service == 0)
        )
        for r in at.tolist():
            state = int(self.robot_state[r])
            if state == TO_PICKUP:
                self._begin_loading(r, t)
            elif state == LOADED:
                self.service[r] = UNLOADING
                self.service_until_s[r] = t + self.config.unload_s
            elif state == PREPOSITIONING and not self.robot_arrived[r]:
                seg = self._log.record(
                    r,
                    SEG_PREPOSITION,
                    float(self.robot_ready_s[r]),
                    t,
                    float(self.leg_driven_m[r]),
                    float(self.leg_blocked_s[r]),
                )
                self._pending.add(r, seg)
                self.robot_arrived[r] = True
                self.robot_ready_s[r] = t
                self.robot_node[r] = self.robot_goal[r]
                self.leg_driven_m[r] = 0.0
                self.leg_blocked_s[r] = 0.0
                task = self._claimable(r, t)
                if task >= 0:  # published there during this step while it was on its way
                    self._claim(r, task, t)
            elif state == IDLE:  # an idle robot has left a dead end
                self.move_goal[r] = -1
        # An idle robot left in a dead end (after unloading at a station) steps out of it when
        # another robot needs the cell: pushing cannot get it out past the robot coming in.
        idle = (self.robot_state == IDLE) & (self.move_goal < 0) & (self.service == 0)
        in_dead_end = idle & self._planner.dead_end[self.tick_node]
        if in_dead_end.any():
            wanted = self.move_goal[(self.move_goal >= 0) & ~in_dead_end]
            in_dead_end &= np.isin(self.tick_node, wanted)
        trapped = np.flatnonzero(in_dead_end)
        if trapped.size:
            exits = self._planner.exit_of[self.tick_node[trapped]]
            self.warehouse.distances.add_targets(np.unique(exits))
            self._new_goal(trapped, exits, t)

    def _claims_at_publish(self, t: float, t_next: float) -> None:
        """Tasks published in (t, t_next] where a robot already waits are taken at publish."""
        lo, hi = self._step_tasks
        if hi <= lo:
            return
        publish = self.tasks.publish_s
        a = int(np.searchsorted(publish, t, side="right"))
        b = int(np.searchsorted(publish, t_next, side="right"))
        a, b = max(a, lo), min(b, hi)
        if b <= a:
            return
        waiting = (self.robot_state == PREPOSITIONING) & self.robot_arrived
        if not waiting.any():
            return
        for task in range(a, b):
            if self.task_robot[task] >= 0 or self._picked[task]:
                continue
            node = int(self.tasks.pickup[task])
            here = np.flatnonzero(
                waiting & ((self.robot_target_node == node) | (self.parking == node))
            )
            if here.size:
                r = int(here[0])
                self._claim(r, task, max(float(publish[task]), float(self.robot_ready_s[r])))
                waiting[r] = False

    def _estimate_loaded_ready(self) -> None:
        """Loaded robots' expected end of unloading, free of traffic from here (for the view's
        robot positions)."""
        loaded = np.flatnonzero(self.robot_state == LOADED)
        if loaded.size == 0:
            return
        cfg = self.config
        service = self.service[loaded]
        until = self.service_until_s[loaded]
        carry = self.warehouse.distances.between(self.tick_node[loaded], self.robot_node[loaded])
        drive_and_unload = carry / cfg.speed_mps + cfg.unload_s
        self.robot_ready_s[loaded] = np.select(
            [service == LOADING, service == UNLOADING],
            [until + drive_and_unload, until],
            self.now_s + drive_and_unload,
        )
