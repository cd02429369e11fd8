"""Classic Hungarian (Kuhn-Munkres) allocation of robots to open real tasks.

Every decision step, the free robots and the open tasks form a bipartite graph whose edge cost is
the roadmap distance from the robot to the pickup (plus the distance it still has to cover to
reach the node it is finishing, if any). ``scipy.optimize.linear_sum_assignment`` finds the
matching of minimum total cost; with more tasks than robots every robot gets one, with more robots
than tasks every task gets one.

Options (every table names the variant it ran, e.g. ``classic-km`` or ``classic-km (rematch,
age 0.5)``):

* ``rematch`` (default off, the paper's classic): robots heading to a task take part too, with
  the tasks they hold, so a robot may switch to a clearly cheaper task (its own is discounted by
  ``hysteresis_m`` metres) and a task may go to a robot that became free nearer. Without it,
  robots already moving keep their tasks and only idle robots are matched.
* ``age_weight`` (default 0): metres of detour worth one second of a task's age; each task's cost
  is lowered by ``age_weight * age``. When robots are short the matching then serves old tasks
  first, so no task starves (without it a far task can wait for as long as nearer ones keep
  coming); when every task gets a robot it changes nothing (the term is a constant per task).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.optimize import linear_sum_assignment

from allocators.base import MatchingPolicy
from allocators.registry import register
from warehouse_env.sim.allocation import AllocationView, Assignment
from warehouse_env.types import RobotState


class ClassicKMAllocator(MatchingPolicy):
    """Minimum-total-distance matching of robots and waiting tasks, each step.

    Args:
        rematch: Robots heading to a task are matched again, with their tasks.
        age_weight: Metres of detour worth one second of a task's age (>= 0).
        hysteresis_m: Discount of a robot's own task when ``rematch`` (metres, >= 0).
    """

    name = "classic-km"

    def __init__(
        self, rematch: bool = False, age_weight: float = 0.0, hysteresis_m: float = 5.0
    ) -> None:
        if not age_weight >= 0:
            raise ValueError(f"classic-km age_weight must be >= 0; got {age_weight}")
        if not hysteresis_m >= 0:
            raise ValueError(f"classic-km hysteresis_m must be >= 0; got {hysteresis_m}")
        self.rematch = bool(rematch)
        self.age_weight = float(age_weight)
        self.hysteresis_m = float(hysteresis_m)

    @property
    def label(self) -> str:
        """The variant's name in tables: ``classic-km`` or ``classic-km (rematch, age 0.5)``."""
        options = (["rematch"] if self.rematch else []) + (
            [f"age {self.age_weight:g}"] if self.age_weight > 0 else []
        )
        return f"{self.name} ({', '.join(options)})" if options else self.name

    def match(self, cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = linear_sum_assignment(cost)
        return rows.astype(np.int64), cols.astype(np.int64)

    def _from_view(self, view: AllocationView) -> Assignment:
        if not (self.rematch or self.age_weight):
            return super()._from_view(view)
        state = view.robot_state
        free = (state == RobotState.IDLE) | (self.rematch & (state == RobotState.TO_PICKUP))
        robots = np.flatnonzero(free)
        tasks = np.flatnonzero((view.open_robot < 0) | np.isin(view.open_robot, robots))
        if robots.size == 0 or tasks.size == 0:
            return Assignment.empty()
        node, ready = view.robot_positions(robots)
        cost = view.warehouse.distances.matrix(node, view.open_pickup[tasks])
        cost += np.maximum(0.0, ready - view.now_s)[:, None] * view.speed_mps
        cost -= self.age_weight * (view.now_s - view.open_publish_s[tasks])[None, :]
        own = view.open_robot[tasks][None, :] == robots[:, None]
        cost -= np.where(own, self.hysteresis_m, 0.0)
        rows, cols = self.match(cost)
        ids = view.open_tasks[tasks[cols]]
        changed = view.robot_task[robots[rows]] != ids
        return Assignment.tasks(robots[rows][changed], ids[changed])

    def _from_observation(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        if not (self.rematch or self.age_weight):
            return super()._from_observation(obs)
        if self.rematch and "robot_task_slot" not in obs:
            raise ValueError("classic-km with rematch needs the observation's robot_task_slot")
        state = np.asarray(obs["robot_state"])
        action = np.zeros(state.shape[0], dtype=np.int64)  # keep-current
        holder = np.full(np.asarray(obs["task_valid"]).shape[0], -1)
        if "robot_task_slot" in obs:
            slot = np.asarray(obs["robot_task_slot"])
            holder[slot[slot >= 0]] = np.flatnonzero(slot >= 0)
        free = (state == RobotState.IDLE) | (self.rematch & (state == RobotState.TO_PICKUP))
        robots = np.flatnonzero(free)
        valid = np.asarray(obs["task_valid"]).astype(bool)
        tasks = np.flatnonzero(valid & ((holder < 0) | np.isin(holder, robots)))
        if self.rematch is False:
            tasks = np.flatnonzero(valid & ~np.asarray(obs["task_assigned"]).astype(bool))
        if robots.size == 0 or tasks.size == 0:
            return action
        cost = np.asarray(obs["cost"], dtype=np.float64)[np.ix_(robots, tasks)]
        cost -= self.age_weight * np.asarray(obs["task_wait_s"], dtype=np.float64)[tasks][None, :]
        cost -= np.where(holder[tasks][None, :] == robots[:, None], self.hysteresis_m, 0.0)
        rows, cols = self.match(cost)
        action[robots[rows]] = 1 + tasks[cols]
        own = holder[tasks[cols]] == robots[rows]
        action[robots[rows][own]] = 0  # keeping its own task is keep-current
        return action


register("classic-km", ClassicKMAllocator)
