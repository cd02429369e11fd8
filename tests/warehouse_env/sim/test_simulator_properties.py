"""Random and adversarial assignment sequences never break the simulator's invariants."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.conftest import corridor_warehouse
from warehouse_env.sim.allocation import AssignKind, Assignment
from warehouse_env.sim.metrics import SegmentKind, compute_metrics
from warehouse_env.sim.simulator import Simulator
from warehouse_env.types import RobotState, TaskSet

WAREHOUSE = corridor_warehouse()
TASKS = TaskSet(
    publish_s=np.array([0.0, 0.0, 3.0, 7.0, 12.0, 20.0, 33.0, 41.0]),
    pickup=np.array([2, 4, 4, 2, 2, 4, 2, 4]),
    dropoff=np.zeros(8, dtype=np.int64),
    sector=np.array([0, 1, 1, 0, 0, 1, 0, 1]),
)


def random_assignment(sim: Simulator, draw: st.DrawFn) -> Assignment:
    free = np.flatnonzero(sim.robot_state != RobotState.LOADED).tolist()
    robots = draw(st.lists(st.sampled_from(free), unique=True, max_size=len(free))) if free else []
    open_tasks = sim.open_task_ids().tolist()
    kinds, targets, holds, tags = [], [], [], []
    used: set[int] = set()
    for _ in robots:
        choices = [AssignKind.SECTOR, AssignKind.NODE, AssignKind.RELEASE]
        if any(t not in used for t in open_tasks):
            choices.append(AssignKind.TASK)
        kind = draw(st.sampled_from(choices))
        if kind == AssignKind.TASK:
            task = draw(st.sampled_from([t for t in open_tasks if t not in used]))
            used.add(task)
            target = task
        elif kind == AssignKind.SECTOR:
            target = draw(st.integers(0, 1))
        elif kind == AssignKind.NODE:
            target = draw(st.integers(0, WAREHOUSE.roadmap.num_nodes - 1))  # any node, aisles too
        else:
            target = -1
        kinds.append(int(kind))
        targets.append(target)
        tags.append(draw(st.integers(-1, 1)) if kind == AssignKind.NODE else -1)
        holds.append(draw(st.sampled_from([np.inf, sim.now_s + 4.0, sim.now_s + 30.0])))
    return Assignment(
        np.array(robots, dtype=np.int64),
        np.array(kinds, dtype=np.int8),
        np.array(targets, dtype=np.int64),
        np.array(holds, dtype=np.float64),
        np.array(tags, dtype=np.int64),
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_simulator__random_assignments_keep_invariants(data: st.DataObject) -> None:
    sim = Simulator(WAREHOUSE, TASKS, np.array([0, 1, 3]))
    last_time = sim.now_s
    for _ in range(30):
        sim.step(random_assignment(sim, data.draw))
        assert sim.now_s > last_time  # time never goes back
        last_time = sim.now_s
        held = sim.robot_task[sim.robot_task >= 0]
        assert held.size == np.unique(held).size  # no task held by two robots
        picked = sim.task_picked_by[sim.task_picked_by >= 0]
        assert np.isfinite(sim.task_pickup_s).sum() == picked.size  # each picked up once
        pre = sim.robot_state == RobotState.PREPOSITIONING
        assert (sim.robot_target_node[pre] >= 0).all() and (sim.robot_target_node[~pre] == -1).all()
        for r in range(sim.num_robots):
            task = sim.robot_task[r]
            if sim.robot_state[r] in (RobotState.TO_PICKUP, RobotState.LOADED):
                assert task >= 0 and sim.task_robot[task] == r
            else:
                assert task == -1
        for task in sim.open_task_ids().tolist():  # an open task's robot is fetching it
            holder = sim.task_robot[task]
            assert holder < 0 or (
                sim.robot_task[holder] == task and sim.robot_state[holder] == RobotState.TO_PICKUP
            )
    # Finish the episode: every robot not carrying or fetching a task (idle, or held in a sector
    # until further notice) takes a waiting task, so every task is delivered exactly once.
    for _ in range(200):
        if sim.done:
            break
        idle = np.flatnonzero(
            (sim.robot_state == RobotState.IDLE) | (sim.robot_state == RobotState.PREPOSITIONING)
        )
        waiting = [t for t in sim.open_task_ids().tolist() if sim.task_robot[t] < 0]
        k = min(idle.size, len(waiting))
        sim.step(Assignment.tasks(idle[:k], np.array(waiting[:k], dtype=np.int64)))
    trace = sim.trace()
    picked = trace.task_robot[trace.task_robot >= 0]
    assert picked.size == len(TASKS) == int(np.isfinite(trace.task_delivered_s).sum())
    loaded = trace.seg_kind == SegmentKind.LOADED
    assert loaded.sum() == len(TASKS)  # one loaded leg per task: each delivered once
    assert (trace.seg_end_s >= trace.seg_start_s).all()
    m = compute_metrics(trace)
    assert 0.0 <= m.err <= 1.0 and 0.0 <= m.mtr <= 1.0
