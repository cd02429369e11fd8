"""What greedy and classic-km share: both are matchings of idle robots to waiting tasks.

A policy is used two ways: ``policy(view)`` with the simulator's
:class:`~warehouse_env.sim.allocation.AllocationView` returns an
:class:`~warehouse_env.sim.allocation.Assignment`; ``policy(obs)`` with an observation of the
``warehouse_env/PreSchedule-*`` environments returns the env's action (one candidate index per
robot). Both ways build the same problem (idle robots, waiting tasks oldest first, the distance
from each robot, once free, to each pickup) and solve it with the same code, so a plain
``action = policy(obs)`` loop gives the simulator run's metrics as long as the observation's
``max_open_tasks`` slots hold every open task.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, overload

import numpy as np

from warehouse_env.sim.allocation import AllocationView, Assignment
from warehouse_env.types import RobotState
from warehouse_env.world.warehouse import Warehouse


class MatchingPolicy(ABC):
    """A policy that matches idle robots to waiting tasks once per step."""

    name: str = "matching"

    def reset(self, warehouse: Warehouse, num_robots: int) -> None:  # noqa: B027
        """Matching policies keep no state between steps (subclasses with state override it)."""

    @abstractmethod
    def match(self, cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Chooses pairs on a cost matrix.

        Args:
            cost: Distance from each idle robot (rows) to each waiting task (columns, oldest
                first). # (idle, waiting)

        Returns:
            Row and column indices of the chosen pairs.
        """

    @overload
    def __call__(self, view: AllocationView) -> Assignment: ...

    @overload
    def __call__(self, view: Mapping[str, np.ndarray]) -> np.ndarray: ...

    def __call__(self, view: Any) -> Any:
        if isinstance(view, AllocationView):
            return self._from_view(view)
        if isinstance(view, Mapping) and "cost" in view and "task_valid" in view:
            return self._from_observation(view)
        raise TypeError(
            f"{self.name} takes an AllocationView or a PreSchedule observation dict; "
            f"got {type(view).__name__}"
        )

    def _from_view(self, view: AllocationView) -> Assignment:
        idle = np.flatnonzero(view.robot_state == RobotState.IDLE)
        waiting = np.flatnonzero(view.open_robot < 0)
        if idle.size == 0 or waiting.size == 0:
            return Assignment.empty()
        node, ready = view.robot_positions(idle)
        cost = view.warehouse.distances.matrix(node, view.open_pickup[waiting])
        cost += np.maximum(0.0, ready - view.now_s)[:, None] * view.speed_mps
        rows, cols = self.match(cost)
        return Assignment.tasks(idle[rows], view.open_tasks[waiting[cols]])

    def _from_observation(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        state = np.asarray(obs["robot_state"])
        action = np.zeros(state.shape[0], dtype=np.int64)  # keep-current
        idle = np.flatnonzero(state == RobotState.IDLE)
        valid = np.asarray(obs["task_valid"]).astype(bool)
        waiting = np.flatnonzero(valid & ~np.asarray(obs["task_assigned"]).astype(bool))
        if idle.size == 0 or waiting.size == 0:
            return action
        cost = np.asarray(obs["cost"], dtype=np.float64)[np.ix_(idle, waiting)]
        rows, cols = self.match(cost)
        action[idle[rows]] = 1 + waiting[cols]
        return action
