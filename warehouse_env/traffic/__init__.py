"""Traffic: robots that occupy cells, planned collision-free (DESIGN 3.4, traffic ``pibt``).

:mod:`~warehouse_env.traffic.pibt` plans one tick for every robot (PIBT);
:mod:`~warehouse_env.traffic.check` checks a whole plan independently of the planner. The
simulator that moves robots with them is :class:`~warehouse_env.sim.traffic.TrafficSimulator`.
"""

from warehouse_env.traffic.check import PlanError, PlanSummary, check_plan
from warehouse_env.traffic.pibt import PibtPlanner, PibtStep

__all__ = ["PibtPlanner", "PibtStep", "PlanError", "PlanSummary", "check_plan"]
