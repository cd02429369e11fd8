"""The simulator on scripted scenarios whose timings are worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

import allocators
from warehouse_env.sim.allocation import AllocationView, Assignment, AssignmentError
from warehouse_env.sim.metrics import SegmentKind
from warehouse_env.sim.scenario import preset_scenario
from warehouse_env.sim.simulator import SimConfig, Simulator
from warehouse_env.types import RobotState, TaskSet
from warehouse_env.world.warehouse import Warehouse


def corridor_tasks(publish: list[float], pickup: list[int]) -> TaskSet:
    sector = [0 if p == 2 else 1 for p in pickup]
    return TaskSet(
        publish_s=np.array(publish),
        pickup=np.array(pickup),
        dropoff=np.zeros(len(pickup), dtype=np.int64),
        sector=np.array(sector),
    )


class Script:
    """An allocator that plays fixed assignments at given decision times."""

    name = "script"

    def __init__(self, plan: dict[float, Assignment]) -> None:
        self.plan = plan
        self.seen: list[float] = []

    def reset(self, warehouse: Warehouse, num_robots: int) -> None:
        self.seen.clear()

    def __call__(self, view: AllocationView) -> Assignment:
        self.seen.append(view.now_s)
        return self.plan.get(view.now_s, Assignment.empty())


def test_simulator__guided_preposition_matches_hand_timeline(corridor: Warehouse) -> None:
    # Robot 0 at node 1 fetches task 0 (node 2, published at 0 s); robot 1 at node 3
    # pre-positions in sector 1 (centre node 4), waits there from 10 s and takes task 1 at its
    # publish time, 12 s, before any decision could see it.
    tasks = corridor_tasks([0.0, 12.0], [2, 4])
    sim = Simulator(corridor, tasks, np.array([1, 3]))
    plan = {0.0: Assignment.concat([Assignment.tasks([0], [0]), Assignment.sectors([1], [1])])}
    result = sim.run(Script(plan))
    trace = result.trace
    # Robot 0: 10 m to the pickup (t = 10), load 10 s + 20 m + unload 10 s -> delivered at 50 s.
    assert trace.task_pickup_s[0] == pytest.approx(10.0)
    assert trace.task_delivered_s[0] == pytest.approx(50.0)
    # Robot 1: at the centre at 10 s, takes task 1 at 12 s, 10 + 40 + 10 s loaded -> 72 s.
    assert trace.task_assign_s[1] == pytest.approx(12.0)
    assert trace.task_pickup_s[1] == pytest.approx(12.0)
    assert trace.task_delivered_s[1] == pytest.approx(72.0)
    assert trace.task_robot[1] == 1
    m = result.metrics
    assert m.err == pytest.approx(1 - (40 + 60) / (2 * 72))
    assert m.mpt_min == pytest.approx((10 + 0) / 2 / 60)
    assert m.mtr == 0.0  # the pre-positioning leg ended in a pickup in its sector
    assert m.distance_m == pytest.approx(10 + 20 + 10 + 40)
    # Robot-time: robot 0 to-pickup 0-10 s, robot 1 pre-positioning 0-10 s, both 144 s in all.
    assert m.empty_to_task_share == pytest.approx(10 / 144)
    assert m.prepositioning_share == pytest.approx(10 / 144)
    assert not result.truncated


def test_simulator__robot_sent_to_a_node_takes_the_task_published_there(
    corridor: Warehouse,
) -> None:
    # Robot 0 at the station (node 0) is sent to node 4 (40 m) at 0 s; task 0 is published there
    # at 3 s, task 1 at 42 s. It arrives at 40 s: task 0 was visible since the 5 s decision and
    # no one was given it, so it stays the allocator's; task 1 is taken at publish.
    tasks = corridor_tasks([3.0, 42.0], [4, 4])
    sim = Simulator(corridor, tasks, np.array([0]))
    sim.step(Assignment.nodes([0], [4]))
    assert sim.robot_state[0] == RobotState.PREPOSITIONING and sim.robot_sector[0] == 1
    while sim.now_s < 40.0:
        sim.step(Assignment.empty())
    assert sim.robot_state[0] == RobotState.PREPOSITIONING  # task 0 was not claimed
    sim.step(Assignment.empty())  # 40 -> 45 s: task 1 is published at 42 s
    assert sim.task_pickup_s[1] == pytest.approx(42.0)
    assert sim.task_robot[1] == 0 and sim.robot_state[0] == RobotState.LOADED
    assert np.isnan(sim.task_pickup_s[0])


def test_simulator__robot_arriving_during_the_step_takes_a_task_published_before_it(
    corridor: Warehouse,
) -> None:
    # Robot 0 at node 3 is sent to node 4 (10 m, arrival at 10 s); the task at node 4 comes at
    # 7 s, after the 5 s decision: the robot takes it on arrival, at 10 s.
    tasks = corridor_tasks([7.0], [4])
    sim = Simulator(corridor, tasks, np.array([3]))
    sim.step(Assignment.nodes([0], [4], hold_until_s=np.inf))
    sim.step(Assignment.empty())
    assert sim.task_pickup_s[0] == pytest.approx(10.0)
    assert sim.metrics().mtr == 0.0


def test_simulator__node_target_on_an_aisle_keeps_pending_legs_for_its_sector(
    corridor: Warehouse,
) -> None:
    # Robot 0 waits at aisle node 3 serving sector 1, then fetches the task at node 4 (sector 1):
    # the pre-positioning leg was well guided; the aisle node is not a table target.
    tasks = corridor_tasks([20.0], [4])
    sim = Simulator(corridor, tasks, np.array([0]))
    sim.step(Assignment.nodes([0], [3], sectors=1))
    while sim.now_s < 25.0:
        sim.step(Assignment.empty())
    sim.step(Assignment.tasks([0], [0]))  # at 25 s, 25 m along: on to node 3 (30 s), then 10 m
    while sim.now_s < 40.0:
        sim.step(Assignment.empty())
    assert sim.task_pickup_s[0] == pytest.approx(40.0)
    m = sim.metrics()
    assert m.mtr == 0.0


def test_simulator__rejects_bad_node_targets_naming_robot_and_target(corridor: Warehouse) -> None:
    tasks = corridor_tasks([0.0], [2])
    sim = Simulator(corridor, tasks, np.array([1, 3]))
    with pytest.raises(AssignmentError, match=r"robot 1 -> node 99: the node does not exist"):
        sim.apply(Assignment.nodes([1], [99]))
    with pytest.raises(AssignmentError, match=r"robot 0 -> node 2: sector 7 does not exist"):
        sim.apply(Assignment.nodes([0], [2], sectors=7))
    with pytest.raises(AssignmentError, match=r"robot 0 has hold_until_s = NaN"):
        sim.apply(Assignment.nodes([0], [2], hold_until_s=np.nan))
    with pytest.raises(AssignmentError, match=r"robot 1 -> task 0: task 0 is already picked up"):
        sim.step(Assignment.tasks([0], [0]))
        sim.step(Assignment.empty())
        sim.step(Assignment.empty())
        sim.apply(Assignment.tasks([1], [0]))


def test_simulator__unreachable_node_target_is_a_clear_error() -> None:
    # A one-way spur: node 5 can be entered from node 4 but never left.
    from tests.conftest import corridor_warehouse, warehouse_of
    from warehouse_env.types import NodeRole
    from warehouse_env.world.roadmap import Roadmap

    base = corridor_warehouse().roadmap

    xy = np.vstack([base.xy, [[50.0, 0.0]]])
    role = np.concatenate([base.role, [NodeRole.AISLE]])
    src = np.concatenate([base.edge_sources, [4]])
    dst = np.concatenate([base.indices, [5]])
    sector = np.concatenate([base.sector, [-1]])
    warehouse = warehouse_of(Roadmap.from_edges(xy, role, src, dst, name="spur", sector=sector))
    sim = Simulator(warehouse, corridor_tasks([0.0], [2]), np.array([1]))
    with pytest.raises(AssignmentError, match=r"robot 0 -> node 5 .*unreachable"):
        sim.apply(Assignment.nodes([0], [5]))


def test_simulator__misguided_preposition_counts_in_mtr(corridor: Warehouse) -> None:
    # Robot 1 pre-positions in sector 0 (node 2, 10 m away), but the task comes in sector 1.
    tasks = corridor_tasks([0.0, 12.0], [2, 4])
    sim = Simulator(corridor, tasks, np.array([1, 3]))
    plan = {
        0.0: Assignment.concat([Assignment.tasks([0], [0]), Assignment.sectors([1], [0])]),
        15.0: Assignment.tasks([1], [1]),
    }
    m = sim.run(Script(plan)).metrics
    # Robot 1: node 2 -> node 4 is 20 m, arrival 35 s; delivered at 35 + 60 = 95 s.
    # Distance: robot 0 10 + 20, robot 1 10 (misled) + 20 + 40 = 100 m.
    assert m.mtr == pytest.approx(10 / 100)
    assert m.err == pytest.approx(1 - (40 + 60) / (2 * 95))
    assert m.mpt_min == pytest.approx((10 + 23) / 2 / 60)


def test_simulator__reassignment_finishes_the_current_edge(corridor: Warehouse) -> None:
    # Robot 0 starts at the station (node 0) towards task 1 (node 4, 40 m); at 15 s it is between
    # nodes 1 and 2 and is re-assigned to task 0 at node 2: it reaches node 2 at 20 s.
    tasks = corridor_tasks([0.0, 0.0], [2, 4])
    sim = Simulator(corridor, tasks, np.array([0]))
    sim.step(Assignment.tasks([0], [1]))
    sim.step(Assignment.empty())
    sim.step(Assignment.empty())
    assert sim.now_s == 15.0
    node, ready = sim.robot_positions()
    assert node[0] == 2 and ready[0] == pytest.approx(20.0)
    sim.step(Assignment.tasks([0], [0]))
    assert sim.task_pickup_s[0] == pytest.approx(20.0)
    assert sim.task_robot[1] == -1  # task 1 went back to waiting
    trace = sim.trace()
    first = np.flatnonzero(trace.seg_kind == SegmentKind.TO_PICKUP)[0]
    assert trace.seg_start_s[first] == 0.0
    assert trace.seg_end_s[first] == pytest.approx(20.0)
    assert trace.seg_distance_m[first] == pytest.approx(20.0)


def test_simulator__taking_a_task_from_another_robot_stops_it(corridor: Warehouse) -> None:
    tasks = corridor_tasks([0.0], [4])
    sim = Simulator(corridor, tasks, np.array([0, 3]))
    sim.step(Assignment.tasks([0], [0]))  # robot 0 heads 40 m to node 4
    sim.step(Assignment.tasks([1], [0]))  # at 5 s robot 1 (10 m away) takes it
    assert sim.robot_state[0] == RobotState.IDLE
    assert sim.robot_task[0] == -1
    assert sim.task_robot[0] == 1
    node, ready = sim.robot_positions([0])
    assert node[0] == 1 and ready[0] == pytest.approx(10.0)  # finishes the edge to node 1


def test_simulator__hold_expiry_releases_and_counts_as_misled(corridor: Warehouse) -> None:
    tasks = corridor_tasks([100.0], [2])
    sim = Simulator(corridor, tasks, np.array([0]), SimConfig(max_duration_s=60.0))
    result = sim.run(Script({0.0: Assignment.sectors([0], [1], hold_until_s=30.0)}))
    assert result.truncated
    assert sim.robot_state[0] == RobotState.IDLE
    node, _ = sim.robot_positions([0])
    assert node[0] == 3  # the hold ended at 30 s, 30 m along the way to the centre (node 4)
    pre = result.trace.seg_kind == SegmentKind.PREPOSITION
    assert result.trace.seg_distance_m[pre].sum() == pytest.approx(30.0)
    assert result.trace.seg_misled[pre].all()
    assert result.metrics.mtr == pytest.approx(1.0)


def test_simulator__rejects_invalid_assignments(corridor: Warehouse) -> None:
    tasks = corridor_tasks([0.0, 50.0], [2, 4])
    sim = Simulator(corridor, tasks, np.array([1, 3]))
    with pytest.raises(AssignmentError, match="robot 7 does not exist"):
        sim.apply(Assignment.tasks([7], [0]))
    with pytest.raises(AssignmentError, match="more than once"):
        sim.apply(Assignment.tasks([0, 0], [0, 0]))
    with pytest.raises(AssignmentError, match="more than one robot"):
        sim.apply(Assignment.tasks([0, 1], [0, 0]))
    with pytest.raises(AssignmentError, match="not published yet"):
        sim.apply(Assignment.tasks([0], [1]))
    with pytest.raises(AssignmentError, match="task 9 does not exist"):
        sim.apply(Assignment.tasks([0], [9]))
    with pytest.raises(AssignmentError, match="sector 5 does not exist"):
        sim.apply(Assignment.sectors([0], [5]))
    with pytest.raises(AssignmentError, match="NaN"):
        sim.apply(Assignment.sectors([0], [1], hold_until_s=np.nan))
    with pytest.raises(AssignmentError, match="integers"):
        Assignment(np.array([0.5]), np.array([0]), np.array([0]), np.array([np.inf]))
    # Nothing changed after the rejections.
    assert (sim.robot_state == RobotState.IDLE).all()
    sim.step(Assignment.tasks([0], [0]))
    sim.step(Assignment.empty())
    sim.step(Assignment.empty())  # 15 s: robot 0 is loaded since 10 s
    assert sim.robot_state[0] == RobotState.LOADED
    with pytest.raises(AssignmentError, match="is loaded"):
        sim.apply(Assignment.sectors([0], [1]))


def test_view__future_tasks_and_published_since_see_exactly_their_windows(
    corridor: Warehouse,
) -> None:
    tasks = corridor_tasks([0.0, 4.0, 9.0, 30.0, 31.0], [2, 4, 4, 2, 4])
    sim = Simulator(corridor, tasks, np.array([1]))
    sim.step(Assignment.empty())  # now 5 s: tasks 0 and 1 are published
    view = sim.view()
    future = view.future_tasks(26.0)  # (5, 31]
    assert future.ids.tolist() == [2, 3, 4]
    assert future.publish_s.tolist() == [9.0, 30.0, 31.0]
    assert future.pickup.tolist() == [4, 2, 4] and future.sector.tolist() == [1, 0, 1]
    assert view.future_tasks(25.0).ids.tolist() == [2, 3]
    assert len(view.future_tasks(0.0)) == 0
    assert view.published_since(0.0).tolist() == [1, 1]
    assert view.published_since(1.0).tolist() == [0, 1]
    with pytest.raises(ValueError, match="horizon_s >= 0"):
        view.future_tasks(-1.0)


def test_simulator__rejects_bad_construction(corridor: Warehouse) -> None:
    tasks = corridor_tasks([0.0], [2])
    with pytest.raises(ValueError, match="not a node index"):
        Simulator(corridor, tasks, np.array([9]))
    with pytest.raises(ValueError, match="not a storage node"):
        Simulator(corridor, corridor_tasks([0.0], [1]), np.array([0]))
    with pytest.raises(ValueError, match="decision_interval_s"):
        SimConfig(decision_interval_s=0.0)


@pytest.fixture(scope="module")
def small_scenario():
    return preset_scenario("small", seed=3, tasks=600, arrival_window_s=1800.0)


@pytest.mark.parametrize("policy", ["greedy", "classic-km"])
def test_simulator__same_seed_gives_identical_episode(small_scenario, policy: str) -> None:
    first = small_scenario.simulator().run(allocators.make(policy))
    again = preset_scenario("small", seed=3, tasks=600, arrival_window_s=1800.0)
    second = again.simulator().run(allocators.make(policy))
    assert first.metrics == second.metrics
    for name in ("task_pickup_s", "task_delivered_s", "seg_start_s", "seg_distance_m"):
        np.testing.assert_array_equal(getattr(first.trace, name), getattr(second.trace, name))


@pytest.mark.parametrize("policy", ["greedy", "classic-km"])
def test_simulator__episode_invariants_hold(small_scenario, policy: str) -> None:
    result = small_scenario.simulator().run(allocators.make(policy))
    t = result.trace
    assert result.metrics.tasks_delivered == 600
    assert (t.task_publish_s <= t.task_assign_s).all()
    assert (t.task_assign_s <= t.task_pickup_s).all()
    assert (t.task_pickup_s < t.task_delivered_s).all()
    # Each robot's segments never overlap in time: one task at a time.
    for r in range(small_scenario.config.robots):
        mine = np.flatnonzero(t.seg_robot == r)
        order = mine[np.argsort(t.seg_start_s[mine], kind="stable")]
        assert (t.seg_start_s[order][1:] >= t.seg_end_s[order][:-1] - 1e-9).all()
    assert (t.seg_kind != SegmentKind.PREPOSITION).all()
    assert result.metrics.mtr == 0.0
    assert 0.0 < result.metrics.err < 1.0


def test_simulator__a_different_run_moves_only_the_robot_starts() -> None:
    a = preset_scenario("small", seed=3, run=0, tasks=50, arrival_window_s=600.0)
    b = preset_scenario("small", seed=3, run=1, tasks=50, arrival_window_s=600.0)
    np.testing.assert_array_equal(a.tasks.publish_s, b.tasks.publish_s)
    np.testing.assert_array_equal(a.tasks.pickup, b.tasks.pickup)
    assert not np.array_equal(a.robot_start, b.robot_start)


def test_simulator__tasks_rebound_before_reset_are_the_ones_counted(corridor: Warehouse) -> None:
    """The frame counts are built at every reset: a task set rebound before ``reset`` is
    counted afresh, so the queries and the dynamics never read two different task sets."""
    sim = Simulator(corridor, corridor_tasks([1.0, 2.0], [2, 4]), np.array([0]))
    assert sim.future_counts(1).sum() == 2
    sim.tasks = corridor_tasks([1.0, 2.0, 3.0], [2, 4, 4])
    sim.reset()
    assert sim.future_counts(1).sum() == 3
    assert sim.future_tasks(10.0).ids.tolist() == [0, 1, 2]
