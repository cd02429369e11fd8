"""The simulator core: robots serving a task flow on a roadmap, in decision steps.

Model (DESIGN 3.4):

* continuous time in seconds, advanced in decision steps of ``decision_interval_s``; a task
  published during a step becomes visible at the next decision;
* robots move at ``speed_mps`` along shortest paths (read from the distance table); loading and
  unloading take ``load_s`` and ``unload_s``. A robot does one task at a time;
* states :class:`~warehouse_env.types.RobotState`: idle, to_pickup, prepositioning, loaded;
* a robot heading empty can be re-assigned at a decision step: it first finishes the roadmap edge
  it is on (edges are directed), then starts the new leg from that node;
* a pre-positioning robot heads to a *target node* (a sector centre, or any reachable node) and
  waits there until its hold ends. **Taking a task at publish**: a task published at the target
  node of a waiting robot after the last decision (so no allocator could have seen it) is taken
  by that robot at its publish time; one published there during the step while the robot was
  still on its way is taken when the robot arrives. Such a task is picked up with no empty leg
  (pickup = publish for a robot already waiting). Tasks visible at a decision are the
  allocator's to give;
* this class is free flow (``SimConfig(traffic="none")``): robots pass through each other.
  Motion is isolated in the motion model, :class:`~warehouse_env.sim.motion.FreeFlowMotion` (leg
  times, the distance driven, where a moving robot next stands, starting legs); with
  ``traffic="pibt"``, :class:`~warehouse_env.sim.traffic.TrafficSimulator` replaces it and the
  time advance: one robot per cell, planned collision-free tick by tick
  (:func:`~warehouse_env.sim.factory.make_simulator` picks the class).

Pre-scheduling bookkeeping for MTR: the pre-positioning segments of a robot stay *pending* until
the robot picks up a task in the sector it serves, or at its target node (then they were well
guided), or does anything else: takes a task elsewhere, is sent to serve another sector,
released, its hold expires, its task is taken away, or the episode ends (then they were
misguided). Being sent to another node of the same sector keeps them pending.

Deterministic: given the same warehouse, tasks, robot starts and allocator, the same episode
results bit for bit (no randomness is drawn here).

Where the parts live: this module holds the dynamics (:class:`Simulator`: applying decisions,
robot events, taking a task at publish, steps, running an episode). The state it changes, and
every read of it (the allocator's view, the task-flow queries, positions, the trace), is
:class:`~warehouse_env.sim.state.SimulatorState`; the settings and the outcome are in
:mod:`~warehouse_env.sim.config` (re-exported here); the motion model in
:mod:`~warehouse_env.sim.motion`; the checks of inputs and assignments, and what a
pre-positioning entry targets, in :mod:`~warehouse_env.sim.rules`; the segment record and the MTR
bookkeeping above in :mod:`~warehouse_env.sim.segments`; the task-flow queries in
:mod:`~warehouse_env.sim.task_queries`; the interface to allocators in
:mod:`~warehouse_env.sim.allocation`.
"""

from __future__ import annotations

import time

import numpy as np

from warehouse_env.sim.allocation import Allocator, AssignKind, Assignment
from warehouse_env.sim.config import EpisodeResult, SimConfig
from warehouse_env.sim.metrics import SegmentKind, compute_metrics
from warehouse_env.sim.rules import check_assignment, prepositioning_targets
from warehouse_env.sim.state import SimulatorState
from warehouse_env.types import RobotState

__all__ = ["EpisodeResult", "SimConfig", "Simulator"]

# Plain ints: comparing numpy values with enum members in hot loops is slow.
IDLE, TO_PICKUP, PREPOSITIONING, LOADED = (int(s) for s in RobotState)
SEG_TO_PICKUP, SEG_PREPOSITION, SEG_LOADED = (int(k) for k in SegmentKind)
KIND_TASK, KIND_SECTOR, KIND_RELEASE, KIND_NODE = (int(k) for k in AssignKind)


class Simulator(SimulatorState):
    """Robots on a warehouse serving a task set. See the module docstring for the model.

    The state and its reads (the view, the queries, the trace) are those of
    :class:`~warehouse_env.sim.state.SimulatorState`; this class adds how the state changes.

    Args:
        warehouse: The warehouse.
        tasks: The episode's real tasks.
        robot_start: Start node of each robot. # (R,)
        config: Simulation settings.
    """

    # ------------------------------------------------------------------ stopping
    def _stop(self, r: int, t: float) -> None:
        """Ends robot r's empty leg at time t: it stands idle on the next node of its path."""
        self._stop_many(np.array([r], dtype=np.int64), t)

    def _stop_many(self, robots: np.ndarray, t: float) -> None:
        """Ends the empty legs of ``robots`` (distinct, none loaded) at time t: each stands idle
        on the next node of its path; the driven part of the leg is recorded."""
        if robots.size == 0:
            return
        state = self.robot_state[robots]
        moving = (state == TO_PICKUP) | (state == PREPOSITIONING)
        self._close_empty_legs(robots, moving, t)
        busy = robots[moving]
        task = self.robot_task[busy]
        held = task >= 0
        mine = np.zeros(busy.size, dtype=bool)
        mine[held] = self.task_robot[task[held]] == busy[held]
        self.task_robot[task[mine]] = -1
        self.robot_state[robots] = IDLE
        self.robot_task[robots] = -1
        self.robot_sector[robots] = -1
        self.robot_target_node[robots] = -1
        self.robot_goal[robots] = -1
        self.robot_leg_m[robots] = 0.0
        self.robot_arrived[robots] = False
        self.robot_hold_until_s[robots] = np.inf
        self.robot_next_event_s[robots] = np.inf

    def _close_empty_legs(self, robots: np.ndarray, moving: np.ndarray, t: float) -> None:
        """Records the driven part of the empty legs of ``robots`` stopped at t (``moving``: those
        on an empty leg) and puts each where it then stands. # robots, moving: (k,)"""
        arrived = moving & self.robot_arrived[robots]
        en_route = robots[moving & ~arrived]
        if en_route.size:
            node, ready, driven = self._motion.moving_positions(en_route, t)
            drove = driven > 0
            if drove.any():
                self._record_empty_legs(en_route[drove], ready[drove], driven[drove])
            self.robot_node[en_route] = node
            self.robot_ready_s[en_route] = ready
        at_goal = robots[arrived]
        if at_goal.size:
            self.robot_node[at_goal] = self.robot_goal[at_goal]
            self.robot_ready_s[at_goal] = np.maximum(t, self.robot_ready_s[at_goal])

    def _record_empty_legs(
        self,
        who: np.ndarray,
        end: np.ndarray,
        driven: np.ndarray,
        blocked_s: np.ndarray | None = None,
    ) -> None:
        """Records the empty legs of robots ``who`` (from their departure to ``end``, ``driven``
        metres); the pre-positioning ones become pending for MTR. # (k,) each"""
        kinds = np.where(self.robot_state[who] == TO_PICKUP, SEG_TO_PICKUP, SEG_PREPOSITION).astype(
            np.int64
        )
        ids = self._log.record_many(who, kinds, self.robot_ready_s[who], end, driven, blocked_s)
        pre = kinds == SEG_PREPOSITION
        for r, i in zip(who[pre].tolist(), ids[pre].tolist(), strict=True):
            self._pending.add(r, i)

    # ------------------------------------------------------------------ decisions
    def apply(self, assignment: Assignment) -> None:
        """Applies an allocator's decisions at the current time (rules: allocation module).

        Raises:
            AssignmentError: Naming the first entry that breaks a rule; nothing is changed then.
        """
        if len(assignment) == 0:
            return
        check_assignment(
            assignment,
            warehouse=self.warehouse,
            task_set=self.tasks,
            now_s=self.now_s,
            published=self._published,
            task_picked=self._picked,
            task_picked_by=self.task_picked_by,
            robot_state=self.robot_state,
            robot_task=self.robot_task,
        )
        t = self.now_s
        robot, kind = assignment.robot, assignment.kind
        target, hold = assignment.target, assignment.hold_until_s
        is_pre, node_of, tag = prepositioning_targets(assignment, self.warehouse)
        extra = node_of[(kind == KIND_NODE)]
        if extra.size:
            self.warehouse.distances.add_targets(extra)
        # Pre-positioned robots sent to the target they already hold only renew the hold.
        renew = (
            is_pre
            & (self.robot_state[robot] == PREPOSITIONING)
            & (self.robot_target_node[robot] == node_of)
            & (self.robot_sector[robot] == tag)
        )
        if renew.any():
            r = robot[renew]
            self.robot_hold_until_s[r] = hold[renew]
            arrive = self.robot_ready_s[r] + self._motion.leg_time(self.robot_leg_m[r])
            self.robot_next_event_s[r] = np.where(
                self.robot_arrived[r], hold[renew], np.minimum(arrive, hold[renew])
            )
            keep = ~renew
            robot, kind, target, hold = robot[keep], kind[keep], target[keep], hold[keep]
            is_pre, node_of, tag = is_pre[keep], node_of[keep], tag[keep]
            if robot.size == 0:
                return
        # Robots losing their task to another robot, and not re-assigned here, stop.
        is_task = kind == KIND_TASK
        holders = self.task_robot[target[is_task]]
        losers = holders[(holders >= 0) & (holders != robot[is_task])]
        if losers.size:  # not re-assigned here (a mask: np.isin is slow on a few entries)
            assigned = np.zeros(self.robot_state.size, dtype=bool)
            assigned[robot] = True
            losers = losers[~assigned[losers]]
        self._stop_many(np.concatenate([losers, robot]), t)
        self._pending.resolve(losers[self._pending.count[losers] > 0], misled=True)
        # Pending pre-positioning legs end misguided unless the robot stays with that sector (or
        # fetches a task at its target node).
        pend = np.flatnonzero(self._pending.count[robot] > 0)
        if pend.size:
            r, k, target_p = robot[pend], kind[pend], target[pend]
            task_of = np.where(k == KIND_TASK, target_p, 0)
            served = np.where(k == KIND_TASK, self.tasks.sector[task_of], tag[pend])
            at = np.where(k == KIND_TASK, self.tasks.pickup[task_of], node_of[pend])
            misled = self._pending.misled_by(r, served, at)
            misled |= (k != KIND_TASK) & (k != KIND_SECTOR) & (k != KIND_NODE)
            self._pending.resolve(r[misled], misled=True)
        fetch, tasks = robot[is_task], target[is_task]
        self.robot_state[fetch] = TO_PICKUP
        self.robot_task[fetch] = tasks
        self.task_robot[tasks] = fetch
        first = np.isnan(self.task_assign_s[tasks])
        self.task_assign_s[tasks[first]] = t
        go, sectors, goals = robot[is_pre], tag[is_pre], node_of[is_pre]
        self.robot_state[go] = PREPOSITIONING
        self.robot_sector[go] = sectors
        self.robot_target_node[go] = goals
        self._pending.sector[go] = sectors
        self._pending.node[go] = goals
        self.robot_hold_until_s[go] = hold[is_pre]
        self._motion.start_legs(
            np.concatenate([fetch, go]), np.concatenate([self.tasks.pickup[tasks], goals]), t
        )
        self.robot_next_event_s[go] = np.minimum(self.robot_next_event_s[go], hold[is_pre])

    # ------------------------------------------------------------------ time
    def _handle_event(self, r: int) -> None:
        t = float(self.robot_next_event_s[r])
        state = int(self.robot_state[r])
        cfg = self.config
        if state == TO_PICKUP:
            depart = float(self.robot_ready_s[r])
            self._log.record(r, SEG_TO_PICKUP, depart, t, float(self.robot_leg_m[r]))
            task = self._pick_up(r, t)
            dropoff = int(self.tasks.dropoff[task])
            carry = float(self.warehouse.distances.between(self.tasks.pickup[task], dropoff))
            done = t + cfg.load_s + self._motion.leg_time(carry) + cfg.unload_s
            self._log.record(r, SEG_LOADED, t, done, carry)
            self.robot_state[r] = LOADED
            self._loaded_since[r] = t
            self.robot_node[r] = dropoff
            self.robot_ready_s[r] = done
            self.robot_goal[r] = -1
            self.robot_next_event_s[r] = done
        elif state == LOADED:
            task = int(self.robot_task[r])
            self.task_delivered_s[task] = t
            self.delivered += 1
            self._loaded_closed_s += t - float(self._loaded_since[r])
            self._loaded_since[r] = np.nan
            self.robot_state[r] = IDLE
            self.robot_task[r] = -1
            self.robot_ready_s[r] = t
            self.robot_next_event_s[r] = np.inf
        elif state == PREPOSITIONING:
            arrive = float(self.robot_ready_s[r]) + self._motion.leg_time(
                float(self.robot_leg_m[r])
            )
            if not self.robot_arrived[r] and arrive <= t:
                seg = self._log.record(
                    r,
                    SEG_PREPOSITION,
                    float(self.robot_ready_s[r]),
                    arrive,
                    float(self.robot_leg_m[r]),
                )
                self._pending.add(r, seg)
                self.robot_arrived[r] = True
                self.robot_ready_s[r] = arrive
                self.robot_node[r] = self.robot_goal[r]
                self.robot_next_event_s[r] = self.robot_hold_until_s[r]
                task = self._claimable_at(int(self.robot_goal[r]), arrive)
                if task >= 0:  # published here during this step while the robot was on its way
                    self._claim(r, task, arrive)
            else:  # the hold ended (at the centre or on the way): release to idle
                self._stop(r, t)
                self._pending.resolve(np.array([r]), misled=True)
        else:  # pragma: no cover - idle robots have no events
            self.robot_next_event_s[r] = np.inf

    def _pick_up(self, r: int, t: float) -> int:
        """Robot r reaches its task's pickup at t: the pickup and the MTR verdict of its pending
        pre-positioning legs are recorded; returns the task."""
        task = int(self.robot_task[r])
        if self._pending.count[r]:
            one = np.array([r])
            misled = self._pending.misled_by(one, self.tasks.sector[task], self.tasks.pickup[task])
            self._pending.resolve(one, misled)
        self.task_pickup_s[task] = t
        self.task_picked_by[task] = r
        self._picked[task] = True
        while self._first_open < self._published and self._picked[self._first_open]:
            self._first_open += 1
        return task

    def _claimable_at(self, node: int, t: float) -> int:
        """The first task published at ``node`` during the current step by time ``t`` that no
        robot holds, or -1."""
        lo, hi = self._step_tasks
        if hi <= lo:
            return -1
        hi = min(hi, int(np.searchsorted(self.tasks.publish_s, t, side="right")))
        here = lo + np.flatnonzero(self.tasks.pickup[lo:hi] == node)
        free = here[(self.task_robot[here] < 0) & ~self._picked[here]]
        return int(free[0]) if free.size else -1

    def _hand_over(self, r: int, task: int, t: float) -> int:
        """Robot r, waiting pre-positioned, is given ``task`` at time t (published where it
        waits; module docstring): the assignment and the end of its hold. Returns the pickup
        node, the goal of its leg; where the leg starts is the caller's (the motion model's)."""
        node = int(self.tasks.pickup[task])
        self.robot_state[r] = TO_PICKUP
        self.robot_task[r] = task
        self.task_robot[task] = r
        if np.isnan(self.task_assign_s[task]):
            self.task_assign_s[task] = t
        self.robot_sector[r] = -1
        self.robot_target_node[r] = -1
        self.robot_hold_until_s[r] = np.inf
        self.robot_arrived[r] = False
        self.robot_goal[r] = node
        self.robot_ready_s[r] = t
        return node

    def _claim(self, r: int, task: int, t: float) -> None:
        """Robot r, waiting at ``task``'s pickup node, takes it at time t (an empty leg of 0 m)."""
        self.robot_node[r] = self._hand_over(r, task, t)
        self.robot_leg_m[r] = 0.0
        self.robot_next_event_s[r] = t
        self._motion.reset_cursors(r)
        self._handle_event(r)  # the pickup, now

    def _run_events(self, t_end: float) -> None:
        """Handles every robot event due by ``t_end``."""
        while True:
            due = np.flatnonzero(self.robot_next_event_s <= t_end)
            if due.size == 0:
                break
            for r in due.tolist():
                while self.robot_next_event_s[r] <= t_end:
                    self._handle_event(r)

    def advance(self, t_end: float) -> None:
        """Runs robot events up to ``t_end`` and publishes the tasks due by then.

        A task published during the step at the target node of a robot waiting there is taken
        by that robot at its publish time (see the module docstring).
        """
        lo = self._published
        hi = int(np.searchsorted(self.tasks.publish_s, t_end, side="right"))
        self._step_tasks = (lo, hi)
        pre = self.robot_state == PREPOSITIONING
        if hi > lo and pre.any():
            is_target = np.zeros(self.warehouse.roadmap.num_nodes, dtype=bool)
            is_target[self.robot_target_node[pre]] = True
            watched = lo + np.flatnonzero(is_target[self.tasks.pickup[lo:hi]])
            for task in watched.tolist():
                publish = float(self.tasks.publish_s[task])
                self._run_events(publish)
                if self.task_robot[task] >= 0 or self._picked[task]:
                    continue  # taken by a robot arriving earlier in the step
                node = int(self.tasks.pickup[task])
                waiting = np.flatnonzero(
                    (self.robot_state == PREPOSITIONING)
                    & self.robot_arrived
                    & (self.robot_target_node == node)
                )
                if waiting.size:
                    self._claim(int(waiting[0]), task, publish)
        self._run_events(t_end)
        self._step_tasks = (hi, hi)
        self.now_s = t_end
        self._publish(t_end)

    def step(self, assignment: Assignment) -> None:
        """Applies ``assignment`` now, then advances one decision interval."""
        self.apply(assignment)
        self.advance(self.now_s + self.config.decision_interval_s)
        self.steps += 1

    # ------------------------------------------------------------------ episodes
    def run(self, allocator: Allocator, progress: bool = False) -> EpisodeResult:
        """Runs the episode to the end (all delivered) or to ``max_duration_s``.

        Args:
            allocator: The policy; ``reset`` is called first.
            progress: Show a progress bar of delivered tasks.
        """
        from tqdm.auto import tqdm

        start = time.perf_counter()
        self.reset()
        allocator.reset(self.warehouse, self.num_robots)
        limit = self.max_duration_s
        with tqdm(
            total=len(self.tasks),
            disable=not progress,
            desc=f"{allocator.name}",
            unit="task",
            leave=False,
        ) as bar:
            while not self.done and self.now_s < limit:
                self.step(allocator(self.view()))
                if progress and self.steps % 50 == 0:
                    bar.n = self.delivered
                    bar.refresh()
            bar.n = self.delivered
            bar.refresh()
        trace = self.trace()
        return EpisodeResult(
            metrics=compute_metrics(trace),
            trace=trace,
            steps=self.steps,
            wall_s=time.perf_counter() - start,
            truncated=not self.done,
        )
