"""The simulator with traffic (``SimConfig(traffic="pibt")``): legal plans, the same episode as
free flow for a lone robot, blocked time, parking, and clear errors."""

from __future__ import annotations

import numpy as np
import pytest

import allocators
from tests.warehouse_env.sim.test_simulator import Script
from warehouse_env.sim.allocation import AllocationView, Assignment
from warehouse_env.sim.config import SimConfig
from warehouse_env.sim.scenario import Scenario, preset_scenario
from warehouse_env.sim.simulator import Simulator
from warehouse_env.sim.traffic import TrafficSimulator
from warehouse_env.traffic import check_plan
from warehouse_env.types import RobotState
from warehouse_env.world.warehouse import Warehouse

PIBT = SimConfig(traffic="pibt")


@pytest.fixture(scope="module")
def busy_small() -> Scenario:
    """The small preset with its 30 robots and the first 400 tasks' worth of load."""
    return preset_scenario("small", seed=3, tasks=400, arrival_window_s=1800.0)


def test_traffic__a_lone_robot_has_the_free_flow_episode_bit_for_bit() -> None:
    # One robot meets nobody: ticks of 1 m at 1 m/s give the free-flow times exactly.
    scenario = preset_scenario("small", seed=1, robots=1, tasks=25, arrival_window_s=1200.0)
    free = scenario.simulator().run(allocators.make("classic-km"))
    sim = scenario.simulator(PIBT)
    assert isinstance(sim, TrafficSimulator)
    traffic = sim.run(allocators.make("classic-km"))
    for name in ("task_assign_s", "task_pickup_s", "task_delivered_s", "task_robot"):
        assert np.array_equal(getattr(free.trace, name), getattr(traffic.trace, name)), name
    assert traffic.metrics.mpt_min == free.metrics.mpt_min
    assert traffic.metrics.blocked_share == 0.0
    check_plan(scenario.warehouse.roadmap, sim.tick_nodes())


def test_traffic__a_busy_episode_delivers_everything_on_a_legal_plan(busy_small: Scenario) -> None:
    sim = busy_small.simulator(PIBT)
    result = sim.run(allocators.make("classic-km"))
    m = result.metrics
    assert not result.truncated and m.tasks_delivered == m.tasks_total == 400
    plan = sim.tick_nodes()
    assert plan.shape == (result.steps * 5 + 1, 30)
    summary = check_plan(busy_small.warehouse.roadmap, plan)
    assert summary.moves > 0
    assert m.blocked_share > 0.0  # 30 robots do get in each other's way
    shares = (
        m.idle_share + m.empty_to_task_share + m.prepositioning_share + m.loaded_share
    ) + m.blocked_share
    assert shares == pytest.approx(1.0)


def test_traffic__same_scenario_same_episode_bit_for_bit(busy_small: Scenario) -> None:
    one = busy_small.simulator(PIBT).run(allocators.make("dwell-km"))
    two = busy_small.simulator(PIBT).run(allocators.make("dwell-km"))
    for name in ("task_pickup_s", "task_delivered_s", "seg_blocked_s", "seg_distance_m"):
        assert np.array_equal(getattr(one.trace, name), getattr(two.trace, name)), name
    assert one.metrics.to_dict() == two.metrics.to_dict()


def test_traffic__robots_sent_to_one_sector_park_on_distinct_nodes(busy_small: Scenario) -> None:
    sim = busy_small.simulator(PIBT)
    sim.reset()
    robots = np.arange(4)
    sim.step(Assignment.sectors(robots, np.zeros(4, dtype=np.int64), hold_until_s=np.inf))
    goals = sim.robot_goal[robots]
    assert np.unique(goals).size == 4  # one of them on the sector centre itself
    centre = int(busy_small.warehouse.sectors.centre[0])
    assert centre in goals.tolist()
    for _ in range(200):
        sim.step(Assignment.empty())
    assert sim.robot_arrived[robots].all()
    assert np.array_equal(sim.tick_node[robots], goals)
    assert (sim.robot_state[robots] == RobotState.PREPOSITIONING).all()
    check_plan(busy_small.warehouse.roadmap, sim.tick_nodes())


def test_traffic__the_view_adds_the_current_node(busy_small: Scenario) -> None:
    seen: list[AllocationView] = []

    class Look(Script):
        def __call__(self, view: AllocationView) -> Assignment:
            seen.append(view)
            return Assignment.empty()

    sim = busy_small.simulator(PIBT)
    sim.reset()
    sim.step(Look({})(sim.view()))
    assert np.array_equal(seen[0].robot_current_node, busy_small.robot_start)
    assert busy_small.simulator().view().robot_current_node is None


def test_traffic__rejects_a_decision_interval_that_is_not_whole_ticks(corridor: Warehouse) -> None:
    # The corridor's cells are 10 m: a tick is 10 s, and 5 s decisions fall between ticks.
    from tests.warehouse_env.sim.test_simulator import corridor_tasks

    with pytest.raises(ValueError, match=r"ticks of 10 s .* not a whole number of ticks"):
        TrafficSimulator(corridor, corridor_tasks([0.0], [2]), np.array([1]), PIBT)
    sim = TrafficSimulator(
        corridor, corridor_tasks([0.0], [2]), np.array([1]), SimConfig(10.0, traffic="pibt")
    )
    assert sim.ticks_per_step == 1


def test_traffic__rejects_two_robots_on_one_start_node(corridor: Warehouse) -> None:
    from tests.warehouse_env.sim.test_simulator import corridor_tasks

    with pytest.raises(ValueError, match="start on its own node"):
        TrafficSimulator(
            corridor, corridor_tasks([0.0], [2]), np.array([1, 1]), SimConfig(10.0, traffic="pibt")
        )
    Simulator(corridor, corridor_tasks([0.0], [2]), np.array([1, 1]))  # fine without traffic


def test_sim_config__rejects_an_unknown_traffic_model_and_a_bad_stuck_time() -> None:
    with pytest.raises(ValueError, match="traffic must be one of none, pibt; got 'jam'"):
        SimConfig(traffic="jam")
    with pytest.raises(ValueError, match="stuck_s"):
        SimConfig(stuck_s=0.0)
