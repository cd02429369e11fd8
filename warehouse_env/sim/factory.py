"""The simulator a :class:`~warehouse_env.sim.config.SimConfig` asks for.

``traffic="none"`` gives the free-flow :class:`~warehouse_env.sim.simulator.Simulator`,
``traffic="pibt"`` the :class:`~warehouse_env.sim.traffic.TrafficSimulator`. Apart from both so
that neither imports the other's dependants.
"""

from __future__ import annotations

import numpy as np

from warehouse_env.sim.config import SimConfig
from warehouse_env.sim.simulator import Simulator
from warehouse_env.sim.traffic import TrafficSimulator
from warehouse_env.types import TaskSet
from warehouse_env.world.warehouse import Warehouse


def make_simulator(
    warehouse: Warehouse,
    tasks: TaskSet,
    robot_start: np.ndarray,
    config: SimConfig | None = None,
) -> Simulator:
    """A fresh simulator of one episode, with the traffic model of ``config``."""
    config = config or SimConfig()
    cls = TrafficSimulator if config.traffic == "pibt" else Simulator
    return cls(warehouse, tasks, robot_start, config)
