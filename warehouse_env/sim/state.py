"""The simulator's state: the robots' and tasks' arrays, and everything read from them.

:class:`~warehouse_env.sim.simulator.Simulator` derives from :class:`SimulatorState` and adds the
dynamics (decisions, events, steps). This base holds what an episode *is* at a moment: it checks
the inputs, builds and resets the arrays, and answers every read: the allocator's
:class:`~warehouse_env.sim.allocation.AllocationView`, the open tasks, the task-flow queries
(delegated to :mod:`~warehouse_env.sim.task_queries`), where robots stand (delegated to the motion
model, :mod:`~warehouse_env.sim.motion`) and the episode's :class:`~warehouse_env.sim.metrics.Trace`
(from :mod:`~warehouse_env.sim.segments`). It is apart from the dynamics so that what the envs,
the recorder and the allocators read sits in one place and the state transitions in another;
nothing here changes the state but ``reset`` and the publish cursor.
"""

from __future__ import annotations

import numpy as np

from warehouse_env.sim.allocation import AllocationView, FutureTasks
from warehouse_env.sim.config import SimConfig
from warehouse_env.sim.metrics import EpisodeMetrics, Trace, compute_metrics
from warehouse_env.sim.motion import FreeFlowMotion
from warehouse_env.sim.rules import check_episode
from warehouse_env.sim.segments import PendingLegs, SegmentLog
from warehouse_env.sim.task_queries import TaskFlowQueries
from warehouse_env.types import RobotState, TaskSet
from warehouse_env.world.warehouse import Warehouse

DAY_S = 86400.0
PREPOSITIONING = int(RobotState.PREPOSITIONING)


class SimulatorState:
    """The state of robots on a warehouse serving a task set, and its reads (module docstring).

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
        start = np.asarray(robot_start)
        check_episode(warehouse, tasks, start)
        self._robot_start = start.astype(np.int64)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Puts every robot back at its start and every task back to unpublished."""
        r = self._robot_start.size
        n = len(self.tasks)
        # The frame counts of the task set: built here, so a task set rebound before a reset is
        # the one counted (the queries and the dynamics always read the same tasks).
        self._flow = TaskFlowQueries(self.tasks, self.warehouse.sectors.num_sectors)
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
        self._step_tasks = (0, 0)  # tasks published during the current advance (claimable)
        self._motion = FreeFlowMotion(
            self.warehouse, self.config.speed_mps, self, self._robot_start
        )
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
        self.stuck_events = 0  # traffic only: see TrafficSimulator
        self._log = SegmentLog()
        self._pending = PendingLegs(r, self._log)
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
        return self._flow.published_history(self.now_s, frames)

    def loaded_robot_seconds(self) -> float:
        """Robot-time spent loaded (loading, carrying, unloading) from the start until now."""
        current = self._loaded_since[~np.isnan(self._loaded_since)]
        return self._loaded_closed_s + float(np.sum(self.now_s - current))

    def future_counts(self, frames: int) -> np.ndarray:
        """Tasks that *will* be published per sector in the next ``frames`` frames, starting
        with the current one. # (frames, λ)

        Privileged: the true future, for oracle forecasts (upper bounds) only.
        """
        return self._flow.future_counts(self.now_s, frames)

    def future_tasks(self, horizon_s: float) -> FutureTasks:
        """Tasks published after now and at most ``horizon_s`` seconds from now.

        Privileged: the true future, for bounds (``clairvoyant-km``) only.
        """
        return self._flow.future_tasks(self.now_s, self._published, horizon_s)

    def published_since(self, t_s: float) -> np.ndarray:
        """Tasks published per sector in ``[t_s, now]``. # (λ,) int64"""
        return self._flow.published_since(self._published, t_s)

    def recent_completion(self, window_s: float) -> np.ndarray:
        """Per sector, the share of the tasks published in the last ``window_s`` seconds that
        have been picked up (1 where none was published): the real-time ``η_S``. # (λ,)"""
        return self._flow.recent_completion(self.now_s, self._published, self._picked, window_s)

    def view(self) -> AllocationView:
        """What an allocator may see now."""
        en_route = (self.robot_state == PREPOSITIONING) & ~self.robot_arrived  # on the way
        driven = self._motion.driven_m(self.now_s)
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
            robot_pending_sector=self._pending.sector,
            robot_pending_m=self._pending.driven_m + np.where(en_route, driven, 0.0),
            open_tasks=ids,
            open_pickup=self.tasks.pickup[ids],
            open_dropoff=self.tasks.dropoff[ids],
            open_sector=self.tasks.sector[ids],
            open_publish_s=self.tasks.publish_s[ids],
            open_robot=self.task_robot[ids],
        )

    def robot_positions(self, robots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Node each robot stands at or will next reach, and when. See AllocationView.

        Args:
            robots: Only these robots (all when None); the result is aligned with them.
        """
        return self._motion.robot_positions(robots)

    # ------------------------------------------------------------------ episode record
    def trace(self) -> Trace:
        """The episode so far, as arrays; open pre-positioning legs count as misguided."""
        misled = self._pending.misled_if_ended()
        log = self._log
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
            seg_robot=np.asarray(log.robot, dtype=np.int64),
            seg_kind=np.asarray(log.kind, dtype=np.int8),
            seg_start_s=np.asarray(log.start, dtype=np.float64),
            seg_end_s=np.asarray(log.end, dtype=np.float64),
            seg_distance_m=np.asarray(log.distance, dtype=np.float64),
            seg_misled=np.asarray(misled, dtype=bool),
            seg_blocked_s=np.asarray(log.blocked, dtype=np.float64),
            stuck_events=self.stuck_events,
        )

    def metrics(self) -> EpisodeMetrics:
        return compute_metrics(self.trace())

    # ------------------------------------------------------------------ publishing
    def _publish(self, t: float) -> None:
        self._published = int(np.searchsorted(self.tasks.publish_s, t, side="right"))
        while self._first_open < self._published and self._picked[self._first_open]:
            self._first_open += 1
