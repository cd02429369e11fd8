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
* collisions and congestion are **not** modelled in v0. Motion is isolated in
  :meth:`Simulator._leg_time` and :meth:`Simulator._moving_positions` so that a congestion model can
  replace it later.

Pre-scheduling bookkeeping for MTR: the pre-positioning segments of a robot stay *pending* until
the robot picks up a task in the sector it serves, or at its target node (then they were well
guided), or does anything else: takes a task elsewhere, is sent to serve another sector,
released, its hold expires, its task is taken away, or the episode ends (then they were
misguided). Being sent to another node of the same sector keeps them pending.

Deterministic: given the same warehouse, tasks, robot starts and allocator, the same episode
results bit for bit (no randomness is drawn here).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from warehouse_env.sim.allocation import (
    AllocationView,
    Allocator,
    AssignKind,
    Assignment,
    AssignmentError,
    FutureTasks,
)
from warehouse_env.sim.metrics import EpisodeMetrics, SegmentKind, Trace, compute_metrics
from warehouse_env.types import RobotState, TaskSet
from warehouse_env.world.warehouse import Warehouse

DAY_S = 86400.0
# Plain ints: comparing numpy values with enum members in hot loops is slow.
IDLE, TO_PICKUP, PREPOSITIONING, LOADED = (int(s) for s in RobotState)
SEG_TO_PICKUP, SEG_PREPOSITION, SEG_LOADED = (int(k) for k in SegmentKind)
KIND_TASK, KIND_SECTOR, KIND_RELEASE, KIND_NODE = (int(k) for k in AssignKind)


@dataclass(frozen=True)
class SimConfig:
    """Simulation settings.

    Attributes:
        decision_interval_s: Time between allocation rounds.
        speed_mps: Robot speed.
        load_s: Service time at the pickup.
        unload_s: Service time at the drop-off.
        max_duration_s: The episode is cut (truncated) at this time; None = the last publish
            plus one day.
    """

    decision_interval_s: float = 5.0
    speed_mps: float = 1.0
    load_s: float = 10.0
    unload_s: float = 10.0
    max_duration_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("decision_interval_s", "speed_mps"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"SimConfig.{name} must be a finite number > 0; got {value}")
        for name in ("load_s", "unload_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"SimConfig.{name} must be a finite number >= 0; got {value}")
        if self.max_duration_s is not None and not self.max_duration_s > 0:
            raise ValueError(f"SimConfig.max_duration_s must be > 0; got {self.max_duration_s}")


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """The outcome of :meth:`Simulator.run`."""

    metrics: EpisodeMetrics
    trace: Trace
    steps: int
    wall_s: float
    truncated: bool


class Simulator:
    """Robots on a warehouse serving a task set. See the module docstring for the model.

    Args:
        warehouse: The warehouse.
        tasks: The episode's real tasks.
        robot_start: Start node of each robot. # (R,)
        config: Simulation settings.
    """

    def __init__(
        self,
        warehouse: Warehouse,
        tasks: TaskSet,
        robot_start: np.ndarray,
        config: SimConfig | None = None,
    ) -> None:
        self.warehouse = warehouse
        self.tasks = tasks
        self.config = config or SimConfig()
        roadmap = warehouse.roadmap
        start = np.asarray(robot_start)
        if start.ndim != 1 or start.size == 0:
            raise ValueError(f"robot_start must be a non-empty 1-D array; got shape {start.shape}")
        if not np.issubdtype(start.dtype, np.integer):
            raise ValueError(f"robot_start must hold node indices; got dtype {start.dtype}")
        bad = np.flatnonzero((start < 0) | (start >= roadmap.num_nodes))
        if bad.size:
            raise ValueError(f"robot_start[{bad[0]}] = {start[bad[0]]} is not a node index")
        off_core = np.flatnonzero(~roadmap.core_mask[start])
        if off_core.size:
            where = roadmap.describe_node(int(start[off_core[0]]))
            raise ValueError(
                f"robot {off_core[0]} starts at node {where}, which cannot reach the storage and "
                "stations"
            )
        if len(tasks):
            if tasks.pickup.max() >= roadmap.num_nodes or tasks.pickup.min() < 0:
                raise ValueError("a task's pickup is not a node of this warehouse")
            if (warehouse.distances.row_of[tasks.pickup] < 0).any():
                i = int(np.flatnonzero(warehouse.distances.row_of[tasks.pickup] < 0)[0])
                raise ValueError(f"task {i}'s pickup node {tasks.pickup[i]} is not a storage node")
            if (warehouse.distances.row_of[tasks.dropoff] < 0).any():
                i = int(np.flatnonzero(warehouse.distances.row_of[tasks.dropoff] < 0)[0])
                raise ValueError(f"task {i}'s drop-off node {tasks.dropoff[i]} is not a station")
        self._robot_start = start.astype(np.int64)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Puts every robot back at its start and every task back to unpublished."""
        r = self._robot_start.size
        n = len(self.tasks)
        self.now_s = 0.0
        self.steps = 0
        self.robot_state = np.zeros(r, dtype=np.int8)  # (R,) RobotState
        self.robot_node = self._robot_start.copy()  # (R,) see robot_positions()
        self.robot_ready_s = np.zeros(r)  # (R,) idle: time at node; moving: departure; loaded: done
        self.robot_goal = np.full(r, -1, dtype=np.int64)  # (R,) leg target node
        self.robot_leg_m = np.zeros(r)  # (R,) leg length
        self.robot_task = np.full(r, -1, dtype=np.int64)  # (R,)
        self.robot_sector = np.full(r, -1, dtype=np.int64)  # (R,) sector a pre-positioning serves
        self.robot_target_node = np.full(r, -1, dtype=np.int64)  # (R,) its target node
        self.robot_hold_until_s = np.full(r, np.inf)  # (R,)
        self.robot_arrived = np.zeros(r, dtype=bool)  # (R,) pre-positioned robot at its centre
        self.robot_next_event_s = np.full(r, np.inf)  # (R,)
        self._pending: list[list[int]] = [[] for _ in range(r)]  # pre-positioning segment ids
        self._pending_count = np.zeros(r, dtype=np.int64)  # (R,) len(self._pending[r])
        self._pending_sector = np.full(r, -1, dtype=np.int64)  # (R,) sector of the pending legs
        self._pending_node = np.full(r, -1, dtype=np.int64)  # (R,) target node of the pending legs
        self._pending_m = np.zeros(r)  # (R,) distance driven on the pending legs
        self._step_tasks = (0, 0)  # tasks published during the current advance (claimable)
        self._cursor_node = self._robot_start.copy()  # (R,) see _moving_positions
        self._cursor_m = np.zeros(r)  # (R,) leg distance at the cursor node
        self._loaded_closed_s = 0.0  # loaded robot-time of finished loaded legs
        self._loaded_since = np.full(r, np.nan)  # (R,) start of the current loaded leg
        self.task_robot = np.full(n, -1, dtype=np.int64)  # (N,) assigned robot
        self.task_assign_s = np.full(n, np.nan)  # (N,) first assignment
        self.task_pickup_s = np.full(n, np.nan)  # (N,)
        self.task_delivered_s = np.full(n, np.nan)  # (N,)
        self.task_picked_by = np.full(n, -1, dtype=np.int64)  # (N,)
        self._picked = np.zeros(n, dtype=bool)
        self._published = 0  # tasks [0, _published) are published
        self._first_open = 0  # tasks before this index are all picked up
        self.delivered = 0
        self._seg: dict[str, list[Any]] = {
            k: [] for k in ("robot", "kind", "start", "end", "distance", "misled")
        }
        frame_s = self.tasks.frame_s
        lam = self.warehouse.sectors.num_sectors
        frames = int(np.floor(self.tasks.publish_s[-1] / frame_s)) + 1 if len(self.tasks) else 1
        self._frame_counts = np.zeros((frames, lam), dtype=np.float32)  # (frames, λ)
        if len(self.tasks):
            np.add.at(
                self._frame_counts,
                (np.floor(self.tasks.publish_s / frame_s).astype(np.int64), self.tasks.sector),
                1.0,
            )
        self._publish(0.0)

    @property
    def num_robots(self) -> int:
        return int(self.robot_state.size)

    @property
    def done(self) -> bool:
        """Every task delivered."""
        return self.delivered == len(self.tasks)

    @property
    def max_duration_s(self) -> float:
        if self.config.max_duration_s is not None:
            return self.config.max_duration_s
        last = float(self.tasks.publish_s[-1]) if len(self.tasks) else 0.0
        return last + DAY_S

    @property
    def truncated(self) -> bool:
        return not self.done and self.now_s >= self.max_duration_s

    def open_task_ids(self) -> np.ndarray:
        """Published tasks not yet picked up, ascending. # (k,) int64"""
        lo, hi = self._first_open, self._published
        return lo + np.flatnonzero(~self._picked[lo:hi])

    def published_history(self, frames: int) -> np.ndarray:
        """Per-sector publish counts of the last ``frames`` complete frames. # (frames, λ)"""
        current = int(np.floor(self.now_s / self.tasks.frame_s))
        lam = self._frame_counts.shape[1]
        out = np.zeros((frames, lam), dtype=np.float32)
        lo = current - frames
        src_lo, src_hi = max(0, lo), min(current, self._frame_counts.shape[0])
        if src_hi > src_lo:
            out[src_lo - lo : src_hi - lo] = self._frame_counts[src_lo:src_hi]
        return out

    def loaded_robot_seconds(self) -> float:
        """Robot-time spent loaded (loading, carrying, unloading) from the start until now."""
        current = self._loaded_since[~np.isnan(self._loaded_since)]
        return self._loaded_closed_s + float(np.sum(self.now_s - current))

    def future_counts(self, frames: int) -> np.ndarray:
        """Tasks that *will* be published per sector in the next ``frames`` frames, starting
        with the current one. # (frames, λ)

        Privileged: the true future, for oracle forecasts (upper bounds) only.
        """
        current = int(np.floor(self.now_s / self.tasks.frame_s))
        lam = self._frame_counts.shape[1]
        out = np.zeros((frames, lam), dtype=np.float32)
        hi = min(current + frames, self._frame_counts.shape[0])
        if hi > current:
            out[: hi - current] = self._frame_counts[current:hi]
        return out

    def future_tasks(self, horizon_s: float) -> FutureTasks:
        """Tasks published after now and at most ``horizon_s`` seconds from now.

        Privileged: the true future, for bounds (``clairvoyant-km``) only.
        """
        if not horizon_s >= 0:
            raise ValueError(f"future_tasks needs horizon_s >= 0; got {horizon_s}")
        lo = self._published
        hi = int(np.searchsorted(self.tasks.publish_s, self.now_s + horizon_s, side="right"))
        hi = max(lo, hi)
        return FutureTasks(
            ids=np.arange(lo, hi, dtype=np.int64),
            publish_s=np.asarray(self.tasks.publish_s[lo:hi]),
            pickup=np.asarray(self.tasks.pickup[lo:hi]),
            sector=np.asarray(self.tasks.sector[lo:hi]),
        )

    def published_since(self, t_s: float) -> np.ndarray:
        """Tasks published per sector in ``[t_s, now]``. # (λ,) int64"""
        lo = int(np.searchsorted(self.tasks.publish_s, t_s, side="left"))
        lam = self._frame_counts.shape[1]
        return np.bincount(self.tasks.sector[lo : self._published], minlength=lam)

    def recent_completion(self, window_s: float) -> np.ndarray:
        """Per sector, the share of the tasks published in the last ``window_s`` seconds that
        have been picked up (1 where none was published): the real-time ``η_S``. # (λ,)"""
        lo = int(np.searchsorted(self.tasks.publish_s, self.now_s - window_s, side="left"))
        hi = self._published
        lam = self._frame_counts.shape[1]
        sector = self.tasks.sector[lo:hi]
        published = np.bincount(sector, minlength=lam).astype(np.float64)
        picked = np.bincount(sector[self._picked[lo:hi]], minlength=lam)
        return np.divide(picked, published, out=np.ones(lam), where=published > 0)

    def view(self) -> AllocationView:
        """What an allocator may see now."""
        en_route = (self.robot_state == PREPOSITIONING) & ~self.robot_arrived  # on the way
        driven = np.clip(
            (self.now_s - self.robot_ready_s) * self.config.speed_mps, 0.0, self.robot_leg_m
        )
        ids = self.open_task_ids()
        return AllocationView(
            queries=self,
            now_s=self.now_s,
            warehouse=self.warehouse,
            speed_mps=self.config.speed_mps,
            frame_s=self.tasks.frame_s,
            robot_state=self.robot_state,
            robot_task=self.robot_task,
            robot_sector=self.robot_sector,
            robot_target_node=self.robot_target_node,
            robot_hold_until_s=self.robot_hold_until_s,
            robot_pending_sector=self._pending_sector,
            robot_pending_m=self._pending_m + np.where(en_route, driven, 0.0),
            open_tasks=ids,
            open_pickup=self.tasks.pickup[ids],
            open_dropoff=self.tasks.dropoff[ids],
            open_sector=self.tasks.sector[ids],
            open_publish_s=self.tasks.publish_s[ids],
            open_robot=self.task_robot[ids],
        )

    # ------------------------------------------------------------------ motion model
    def _leg_time(self, distance_m: Any) -> Any:
        return distance_m / self.config.speed_mps

    def _moving_positions(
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
        depart = self.robot_ready_s[robots]
        leg = self.robot_leg_m[robots]
        travelled = np.clip((t - depart) * self.config.speed_mps, 0.0, leg)
        heads_of, lengths_of = self.warehouse.roadmap.padded_out_edges
        goal = self.robot_goal[robots]
        table = self.warehouse.distances
        goal_rows = table.dense_rows(goal)  # the fast path when every goal is a table target
        active = (self._cursor_m[robots] < travelled) & (self._cursor_node[robots] != goal)
        while active.any():
            idx = robots[active]
            node = self._cursor_node[idx]
            heads = heads_of[node]  # (k, max_degree); padding repeats the node, at infinite length
            lengths = lengths_of[node]
            if goal_rows is not None:
                field = table.from_rows(goal_rows[active], heads)
            else:
                field = table.between(heads, goal[active][:, None])
            j = np.argmin(lengths + field, axis=1)
            pick = np.arange(idx.size)
            self._cursor_node[idx] = heads[pick, j]
            self._cursor_m[idx] += lengths[pick, j]
            active[active] = (self._cursor_m[idx] < travelled[active]) & (
                self._cursor_node[idx] != goal[active]
            )
        node = self._cursor_node[robots].copy()
        driven = np.minimum(self._cursor_m[robots], leg)
        at_goal = node == goal
        driven[at_goal] = leg[at_goal]
        not_left = travelled <= 0.0
        node[not_left] = self.robot_node[robots[not_left]]
        driven[not_left] = 0.0
        return node, depart + driven / self.config.speed_mps, driven

    def robot_positions(self, robots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Node each robot stands at or will next reach, and when. See AllocationView.

        Args:
            robots: Only these robots (all when None); the result is aligned with them.
        """
        robots = (
            np.arange(self.num_robots) if robots is None else np.asarray(robots, dtype=np.int64)
        )
        node = self.robot_node[robots].copy()
        ready = self.robot_ready_s[robots].copy()
        state = self.robot_state[robots]
        empty = (state == TO_PICKUP) | (state == PREPOSITIONING)
        arrived = self.robot_arrived[robots]
        moving = np.flatnonzero(empty & ~arrived)
        if moving.size:
            node[moving], ready[moving], _ = self._moving_positions(robots[moving], self.now_s)
        node[arrived] = self.robot_goal[robots[arrived]]
        ready[arrived] = np.maximum(self.now_s, ready[arrived])
        return node, ready

    # ------------------------------------------------------------------ bookkeeping
    def _record(self, r: int, kind: int, start: float, end: float, distance: float) -> int:
        seg = self._seg
        seg["robot"].append(r)
        seg["kind"].append(int(kind))
        seg["start"].append(start)
        seg["end"].append(end)
        seg["distance"].append(distance)
        seg["misled"].append(False)
        return len(seg["robot"]) - 1

    def _record_many(
        self,
        robots: np.ndarray,
        kinds: np.ndarray,
        starts: np.ndarray,
        ends: np.ndarray,
        distances: np.ndarray,
    ) -> np.ndarray:
        """Records several segments; returns their ids. # (k,) int64"""
        seg = self._seg
        first = len(seg["robot"])
        seg["robot"].extend(robots.tolist())
        seg["kind"].extend(kinds.tolist())
        seg["start"].extend(starts.tolist())
        seg["end"].extend(ends.tolist())
        seg["distance"].extend(distances.tolist())
        seg["misled"].extend([False] * robots.size)
        return np.arange(first, first + robots.size)

    def _resolve_pending(self, robots: np.ndarray, misled: np.ndarray | bool) -> None:
        """Ends the pending pre-positioning legs of ``robots`` (distinct); those of the robots
        with ``misled`` set end misguided. # robots, misled: (k,)"""
        flags = self._seg["misled"]
        for r, bad in zip(
            robots.tolist(), np.broadcast_to(misled, robots.shape).tolist(), strict=True
        ):
            if bad:
                for i in self._pending[r]:
                    flags[i] = True
            self._pending[r] = []
        self._pending_count[robots] = 0
        self._pending_sector[robots] = -1
        self._pending_node[robots] = -1
        self._pending_m[robots] = 0.0

    def _misled_by(self, robots: np.ndarray, sector: np.ndarray, node: np.ndarray) -> np.ndarray:
        """Whether the pending legs of ``robots`` were misguided if each now serves ``sector`` at
        ``node`` (a pickup, or a new pre-positioning target): neither the sector it served nor
        its target node. # (k,) bool"""
        pending_sector = self._pending_sector[robots]
        same_sector = (pending_sector >= 0) & (sector == pending_sector)
        return ~same_sector & (node != self._pending_node[robots])

    def _publish(self, t: float) -> None:
        self._published = int(np.searchsorted(self.tasks.publish_s, t, side="right"))
        while self._first_open < self._published and self._picked[self._first_open]:
            self._first_open += 1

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
        arrived = moving & self.robot_arrived[robots]
        en_route = robots[moving & ~arrived]
        if en_route.size:
            node, ready, driven = self._moving_positions(en_route, t)
            drove = driven > 0
            if drove.any():
                who = en_route[drove]
                kinds = np.where(
                    self.robot_state[who] == TO_PICKUP, SEG_TO_PICKUP, SEG_PREPOSITION
                ).astype(np.int64)
                ids = self._record_many(
                    who, kinds, self.robot_ready_s[who], ready[drove], driven[drove]
                )
                for r, i in zip(
                    who[kinds == SEG_PREPOSITION].tolist(),
                    ids[kinds == SEG_PREPOSITION].tolist(),
                    strict=True,
                ):
                    self._pending[r].append(i)
                    self._pending_count[r] += 1
                    self._pending_m[r] += self._seg["distance"][i]
            self.robot_node[en_route] = node
            self.robot_ready_s[en_route] = ready
        at_goal = robots[arrived]
        if at_goal.size:
            self.robot_node[at_goal] = self.robot_goal[at_goal]
            self.robot_ready_s[at_goal] = np.maximum(t, self.robot_ready_s[at_goal])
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

    def _start_legs(self, robots: np.ndarray, goals: np.ndarray, t: float) -> None:
        """Sends each robot from its node (once free) to its goal along a shortest path."""
        if robots.size == 0:
            return
        depart = np.maximum(t, self.robot_ready_s[robots])
        distance = self.warehouse.distances.between(self.robot_node[robots], goals)
        self.robot_ready_s[robots] = depart
        self.robot_goal[robots] = goals
        self.robot_leg_m[robots] = distance
        self.robot_arrived[robots] = False
        self.robot_next_event_s[robots] = depart + self._leg_time(distance)
        self._cursor_node[robots] = self.robot_node[robots]
        self._cursor_m[robots] = 0.0

    # ------------------------------------------------------------------ decisions
    def apply(self, assignment: Assignment) -> None:
        """Applies an allocator's decisions at the current time (rules: allocation module).

        Raises:
            AssignmentError: Naming the first entry that breaks a rule; nothing is changed then.
        """
        if len(assignment) == 0:
            return
        self._validate(assignment)
        t = self.now_s
        robot, kind = assignment.robot, assignment.kind
        target, hold = assignment.target, assignment.hold_until_s
        # Pre-positioning entries: the target node and the sector served there.
        is_pre = (kind == KIND_SECTOR) | (kind == KIND_NODE)
        node_of = np.where(
            kind == KIND_SECTOR,
            self.warehouse.sectors.centre[np.where(kind == KIND_SECTOR, target, 0)],
            np.where(kind == KIND_NODE, target, -1),
        )
        own = self.warehouse.roadmap.sector[np.maximum(node_of, 0)]
        tag = np.where(
            kind == KIND_SECTOR, target, np.where(assignment.sector >= 0, assignment.sector, own)
        )
        tag = np.where(is_pre, tag, -1)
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
            arrive = self.robot_ready_s[r] + self._leg_time(self.robot_leg_m[r])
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
        losers = holders[(holders >= 0) & (holders != robot[is_task]) & ~np.isin(holders, robot)]
        self._stop_many(np.concatenate([losers, robot]), t)
        self._resolve_pending(losers[self._pending_count[losers] > 0], misled=True)
        # Pending pre-positioning legs end misguided unless the robot stays with that sector (or
        # fetches a task at its target node).
        pend = np.flatnonzero(self._pending_count[robot] > 0)
        if pend.size:
            r, k, target_p = robot[pend], kind[pend], target[pend]
            task_of = np.where(k == KIND_TASK, target_p, 0)
            served = np.where(k == KIND_TASK, self.tasks.sector[task_of], tag[pend])
            at = np.where(k == KIND_TASK, self.tasks.pickup[task_of], node_of[pend])
            misled = self._misled_by(r, served, at)
            misled |= (k != KIND_TASK) & (k != KIND_SECTOR) & (k != KIND_NODE)
            self._resolve_pending(r[misled], misled=True)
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
        self._pending_sector[go] = sectors
        self._pending_node[go] = goals
        self.robot_hold_until_s[go] = hold[is_pre]
        self._start_legs(
            np.concatenate([fetch, go]), np.concatenate([self.tasks.pickup[tasks], goals]), t
        )
        self.robot_next_event_s[go] = np.minimum(self.robot_next_event_s[go], hold[is_pre])

    def _validate(self, a: Assignment) -> None:
        r_count = self.num_robots
        bad = np.flatnonzero((a.robot < 0) | (a.robot >= r_count))
        if bad.size:
            raise AssignmentError(
                f"entry {bad[0]}: robot {a.robot[bad[0]]} does not exist (0..{r_count - 1})"
            )
        seen = np.zeros(r_count, dtype=np.int64)
        np.add.at(seen, a.robot, 1)
        if (seen > 1).any():
            robot = int(np.flatnonzero(seen > 1)[0])
            raise AssignmentError(f"robot {robot} appears more than once in one assignment")
        bad = np.flatnonzero((a.kind < KIND_TASK) | (a.kind > KIND_NODE))
        if bad.size:
            raise AssignmentError(f"entry {bad[0]}: unknown kind {a.kind[bad[0]]}")
        loaded = np.flatnonzero(self.robot_state[a.robot] == LOADED)
        if loaded.size:
            raise AssignmentError(
                f"entry {loaded[0]}: robot {a.robot[loaded[0]]} is loaded (carrying task "
                f"{self.robot_task[a.robot[loaded[0]]]}) and cannot be re-assigned"
            )
        task_entries = np.flatnonzero(a.kind == KIND_TASK)
        tasks = a.target[task_entries]

        def entry(j: int) -> str:  # "entry 3: robot 5 -> task 17"
            i = int(task_entries[j])
            return f"entry {i}: robot {a.robot[i]} -> task {a.target[i]}"

        bad = np.flatnonzero((tasks < 0) | (tasks >= len(self.tasks)))
        if bad.size:
            raise AssignmentError(
                f"{entry(bad[0])}: task {tasks[bad[0]]} does not exist (0..{len(self.tasks) - 1})"
            )
        if np.unique(tasks).size != tasks.size:
            values, counts = np.unique(tasks, return_counts=True)
            task = values[np.argmax(counts > 1)]
            robots = a.robot[task_entries[tasks == task]].tolist()
            raise AssignmentError(f"task {task} is given to more than one robot ({robots})")
        unpublished = np.flatnonzero(tasks >= self._published)
        if unpublished.size:
            j = unpublished[0]
            raise AssignmentError(
                f"{entry(j)}: task {tasks[j]} is not published yet (publish time "
                f"{self.tasks.publish_s[tasks[j]]:.1f} s, now {self.now_s:.1f} s)"
            )
        picked = np.flatnonzero(self._picked[tasks])
        if picked.size:
            j = picked[0]
            raise AssignmentError(
                f"{entry(j)}: task {tasks[j]} is already picked up (by robot "
                f"{self.task_picked_by[tasks[j]]})"
            )
        sector_entries = np.flatnonzero(a.kind == KIND_SECTOR)
        sectors = a.target[sector_entries]
        lam = self.warehouse.sectors.num_sectors
        bad = np.flatnonzero((sectors < 0) | (sectors >= lam))
        if bad.size:
            i = sector_entries[bad[0]]
            raise AssignmentError(
                f"entry {i}: robot {a.robot[i]} -> sector {a.target[i]}: sector {a.target[i]} "
                f"does not exist (0..{lam - 1})"
            )
        node_entries = np.flatnonzero(a.kind == KIND_NODE)
        nodes = a.target[node_entries]
        roadmap = self.warehouse.roadmap
        bad = np.flatnonzero((nodes < 0) | (nodes >= roadmap.num_nodes))
        if bad.size:
            i = node_entries[bad[0]]
            raise AssignmentError(
                f"entry {i}: robot {a.robot[i]} -> node {a.target[i]}: the node does not exist "
                f"(0..{roadmap.num_nodes - 1})"
            )
        bad = np.flatnonzero(~roadmap.core_mask[nodes])
        if bad.size:
            i = node_entries[bad[0]]
            raise AssignmentError(
                f"entry {i}: robot {a.robot[i]} -> node {roadmap.describe_node(int(a.target[i]))}: "
                "the node is unreachable (not connected both ways to the storage and stations)"
            )
        tags = a.sector[node_entries]
        bad = np.flatnonzero((tags < -1) | (tags >= lam))
        if bad.size:
            i = node_entries[bad[0]]
            raise AssignmentError(
                f"entry {i}: robot {a.robot[i]} -> node {a.target[i]}: sector {a.sector[i]} "
                f"does not exist (-1 or 0..{lam - 1})"
            )
        pre = np.flatnonzero((a.kind == KIND_SECTOR) | (a.kind == KIND_NODE))
        if np.isnan(a.hold_until_s[pre]).any():
            i = pre[np.flatnonzero(np.isnan(a.hold_until_s[pre]))[0]]
            raise AssignmentError(f"entry {i}: robot {a.robot[i]} has hold_until_s = NaN")

    # ------------------------------------------------------------------ time
    def _handle_event(self, r: int) -> None:
        t = float(self.robot_next_event_s[r])
        state = int(self.robot_state[r])
        cfg = self.config
        if state == TO_PICKUP:
            depart = float(self.robot_ready_s[r])
            self._record(r, SEG_TO_PICKUP, depart, t, float(self.robot_leg_m[r]))
            task = int(self.robot_task[r])
            if self._pending_count[r]:
                one = np.array([r])
                misled = self._misled_by(one, self.tasks.sector[task], self.tasks.pickup[task])
                self._resolve_pending(one, misled)
            self.task_pickup_s[task] = t
            self.task_picked_by[task] = r
            self._picked[task] = True
            while self._first_open < self._published and self._picked[self._first_open]:
                self._first_open += 1
            dropoff = int(self.tasks.dropoff[task])
            carry = float(self.warehouse.distances.between(self.tasks.pickup[task], dropoff))
            done = t + cfg.load_s + self._leg_time(carry) + cfg.unload_s
            self._record(r, SEG_LOADED, t, done, carry)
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
            arrive = float(self.robot_ready_s[r]) + self._leg_time(float(self.robot_leg_m[r]))
            if not self.robot_arrived[r] and arrive <= t:
                seg = self._record(
                    r,
                    SEG_PREPOSITION,
                    float(self.robot_ready_s[r]),
                    arrive,
                    float(self.robot_leg_m[r]),
                )
                self._pending[r].append(seg)
                self._pending_count[r] += 1
                self._pending_m[r] += float(self.robot_leg_m[r])
                self.robot_arrived[r] = True
                self.robot_ready_s[r] = arrive
                self.robot_node[r] = self.robot_goal[r]
                self.robot_next_event_s[r] = self.robot_hold_until_s[r]
                task = self._claimable_at(int(self.robot_goal[r]), arrive)
                if task >= 0:  # published here during this step while the robot was on its way
                    self._claim(r, task, arrive)
            else:  # the hold ended (at the centre or on the way): release to idle
                self._stop(r, t)
                self._resolve_pending(np.array([r]), misled=True)
        else:  # pragma: no cover - idle robots have no events
            self.robot_next_event_s[r] = np.inf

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

    def _claim(self, r: int, task: int, t: float) -> None:
        """Robot r, waiting at ``task``'s pickup node, takes it at time t (an empty leg of 0 m)."""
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
        self.robot_node[r] = node
        self.robot_goal[r] = node
        self.robot_leg_m[r] = 0.0
        self.robot_ready_s[r] = t
        self.robot_next_event_s[r] = t
        self._cursor_node[r] = node
        self._cursor_m[r] = 0.0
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
            targets = self.robot_target_node[pre]
            watched = lo + np.flatnonzero(np.isin(self.tasks.pickup[lo:hi], targets))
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
    def trace(self) -> Trace:
        """The episode so far, as arrays; open pre-positioning legs count as misguided."""
        misled = list(self._seg["misled"])
        for r in range(self.num_robots):
            for i in self._pending[r]:
                misled[i] = True
        seg = self._seg
        return Trace(
            num_robots=self.num_robots,
            num_sectors=self.warehouse.sectors.num_sectors,
            end_s=self.now_s,
            task_publish_s=np.asarray(self.tasks.publish_s),
            task_sector=np.asarray(self.tasks.sector),
            task_assign_s=self.task_assign_s.copy(),
            task_pickup_s=self.task_pickup_s.copy(),
            task_delivered_s=self.task_delivered_s.copy(),
            task_robot=self.task_picked_by.copy(),
            seg_robot=np.asarray(seg["robot"], dtype=np.int64),
            seg_kind=np.asarray(seg["kind"], dtype=np.int8),
            seg_start_s=np.asarray(seg["start"], dtype=np.float64),
            seg_end_s=np.asarray(seg["end"], dtype=np.float64),
            seg_distance_m=np.asarray(seg["distance"], dtype=np.float64),
            seg_misled=np.asarray(misled, dtype=bool),
        )

    def metrics(self) -> EpisodeMetrics:
        return compute_metrics(self.trace())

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
