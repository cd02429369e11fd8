"""Hundreds of robots on a competition map, in the default suite: 500 robots and 3,000 tasks on
``warehouse_large`` (38,586 nodes), every task delivered (issue 14)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

import allocators
from warehouse_env.sim.scenario import ScenarioConfig, build_scenario
from warehouse_env.world.warehouse import Warehouse

ROBOTS, TASKS = 500, 3_000


@pytest.mark.parametrize("policy", ["classic-km", "null-km"])
def test_scale__500_robots_on_warehouse_large_deliver_every_task(
    policy: str, bundled_warehouse: Callable[[str], Warehouse]
) -> None:
    warehouse = bundled_warehouse("warehouse_large")
    table = warehouse.distances
    assert not table.is_lazy and table.unit == 1.0  # the compact dense table
    config = ScenarioConfig(robots=ROBOTS, tasks=TASKS, arrival_window_s=3600.0)
    scenario = build_scenario(warehouse, config, seed=3)
    made = allocators.make(policy, **({"horizon_frames": 10} if policy == "null-km" else {}))
    result = scenario.simulator().run(made)
    trace = result.trace
    assert not result.truncated
    assert result.metrics.tasks_total == result.metrics.tasks_delivered == TASKS
    assert trace.num_robots == ROBOTS
    assert (trace.task_robot >= 0).all() and (trace.task_robot < ROBOTS).all()
    assert (trace.task_publish_s <= trace.task_assign_s).all()
    assert (trace.task_assign_s <= trace.task_pickup_s).all()
    assert (trace.task_pickup_s < trace.task_delivered_s).all()
    # Many robots served: the fleet is really in use, not a handful of them.
    assert np.unique(trace.task_robot).size > ROBOTS // 2
    # A robot's segments never overlap in time.
    order = np.lexsort((trace.seg_start_s, trace.seg_robot))
    robot, start, end = trace.seg_robot[order], trace.seg_start_s[order], trace.seg_end_s[order]
    same = robot[1:] == robot[:-1]
    assert (start[1:][same] >= end[:-1][same] - 1e-9).all()
