"""PIBT on hand-drawn grids: every step legal, robots pass, push, wait and take their length."""

from __future__ import annotations

import numpy as np
import pytest

from tests.warehouse_env.traffic.grids import all_pairs, grid_roadmap, node_at
from warehouse_env.traffic import PibtPlanner, check_plan
from warehouse_env.world.roadmap import Roadmap


def drive(
    planner: PibtPlanner,
    node: list[int],
    goal: list[int],
    ticks: int,
    fixed: list[bool] | None = None,
) -> np.ndarray:
    """Plans ``ticks`` ticks with priority = ticks since start (goal robots) and returns the
    plan, start included; a robot keeps its goal after reaching it."""
    here = np.array(node, dtype=np.int64)
    target = np.array(goal, dtype=np.int64)
    still = np.zeros(here.size, dtype=bool) if fixed is None else np.array(fixed)
    credit = np.zeros(here.size)
    plan = [here.copy()]
    for t in range(ticks):
        priority = np.where(target >= 0, 1.0 + t, 0.0) - np.arange(here.size) * 1e-3
        step = planner.step(here, target, still, priority, credit)
        credit = np.where(
            step.next_node != here,
            np.maximum(credit + 1.0 - step.moved_m, 0.0),
            np.where(step.waits_for_credit, credit + 1.0, 0.0),
        )
        here = step.next_node
        plan.append(here.copy())
    return np.array(plan)


def planner_of(roadmap: Roadmap) -> PibtPlanner:
    return PibtPlanner(roadmap, all_pairs(roadmap), step_m=1.0)


def test_pibt__a_lone_robot_drives_a_shortest_path() -> None:
    grid = grid_roadmap(["....", "....", "...."])
    start, goal = node_at(grid, 0, 0), node_at(grid, 2, 3)
    plan = drive(planner_of(grid), [start], [goal], ticks=6)
    check_plan(grid, plan)
    assert plan[5, 0] == goal  # 5 moves of 1 m
    assert plan[6, 0] == goal  # and it stays


def test_pibt__two_robots_pass_each_other_in_a_two_lane_aisle() -> None:
    # Robots at both ends of the top lane swap ends through the lane below, no conflict.
    grid = grid_roadmap([".....", "....."])
    left, right = node_at(grid, 0, 0), node_at(grid, 0, 4)
    plan = drive(planner_of(grid), [left, right], [right, left], ticks=12)
    check_plan(grid, plan)
    assert list(plan[-1]) == [right, left]


def test_pibt__an_idle_robot_in_the_way_is_pushed_aside() -> None:
    grid = grid_roadmap([".....", "##.##", "##.##"])
    start, idle, goal = node_at(grid, 0, 1), node_at(grid, 0, 2), node_at(grid, 0, 3)
    plan = drive(planner_of(grid), [start, idle], [goal, -1], ticks=4)
    check_plan(grid, plan)
    assert plan[1, 1] != idle  # pushed off at once
    assert plan[2, 0] == goal  # so the robot drives its 2 m in 2 ticks
    assert node_at(grid, 2, 2) not in plan[:, 1]  # never into the dead end below the bay


def test_pibt__a_fixed_robot_is_never_moved_and_the_other_waits() -> None:
    grid = grid_roadmap(["..."])
    plan = drive(planner_of(grid), [0, 1], [2, -1], ticks=3, fixed=[False, True])
    check_plan(grid, plan)
    assert (plan[:, 1] == 1).all()
    assert (plan[:, 0] == 0).all()


def test_pibt__higher_priority_takes_the_contested_node() -> None:
    grid = grid_roadmap(["...", "#.#"])
    a, mid, b = node_at(grid, 0, 0), node_at(grid, 0, 1), node_at(grid, 0, 2)
    planner = planner_of(grid)
    node, goal = np.array([a, b]), np.array([mid, mid])
    none = np.zeros(2, dtype=bool)
    first = planner.step(node, goal, none, np.array([1.0, 2.0]), np.zeros(2))
    assert first.next_node[1] == mid and first.next_node[0] == a
    second = planner.step(node, goal, none, np.array([2.0, 1.0]), np.zeros(2))
    assert second.next_node[0] == mid and second.next_node[1] == b


def test_pibt__a_dead_end_is_entered_only_by_its_goal_robot() -> None:
    # The storage cell below the middle is a dead end; pushed off the corridor, the idle robot
    # may not hide there, so it is pushed along the corridor instead.
    grid = grid_roadmap(["....", "#S##"])
    dead = node_at(grid, 1, 1)
    planner = planner_of(grid)
    assert planner.dead_end[dead] and planner.exit_of[dead] == node_at(grid, 0, 1)
    plan = drive(planner, [node_at(grid, 0, 0), node_at(grid, 0, 1)], [node_at(grid, 0, 3), -1], 5)
    check_plan(grid, plan)
    assert dead not in plan[:, 1]
    plan = drive(planner, [node_at(grid, 0, 0)], [dead], 3)
    assert plan[2, 0] == dead


def test_pibt__an_edge_longer_than_a_cell_takes_its_length_in_ticks() -> None:
    # A diagonal of sqrt(2) m: the robot saves one tick of credit, then moves (2 ticks); a run
    # of diagonals averages sqrt(2) ticks each.
    grid = grid_roadmap(["....", "....", "....", "...."], diagonal=True)
    start, goal = node_at(grid, 0, 0), node_at(grid, 3, 3)
    planner = planner_of(grid)
    first = planner.step(
        np.array([start]), np.array([goal]), np.zeros(1, bool), np.ones(1), np.zeros(1)
    )
    assert first.next_node[0] == start and first.waits_for_credit[0]
    plan = drive(planner, [start], [goal], ticks=6)
    check_plan(grid, plan)
    arrival = int(np.flatnonzero(plan[:, 0] == goal)[0])
    assert arrival == 5  # ticks 2, 3 (credit 0.59), 5: three diagonals in ceil(3 * sqrt(2)) ticks


def test_pibt__the_same_input_gives_the_same_plan() -> None:
    grid = grid_roadmap([".....", ".#.#.", "....."])
    nodes = [node_at(grid, 0, 0), node_at(grid, 2, 4), node_at(grid, 0, 4), node_at(grid, 2, 0)]
    goals = [nodes[1], nodes[0], nodes[3], nodes[2]]
    one = drive(planner_of(grid), nodes, goals, ticks=15)
    two = drive(planner_of(grid), nodes, goals, ticks=15)
    check_plan(grid, one)
    assert np.array_equal(one, two)
    assert list(one[-1]) == goals


def test_pibt__rejects_two_robots_on_one_node() -> None:
    grid = grid_roadmap(["..."])
    with pytest.raises(ValueError, match="two robots stand on one node"):
        planner_of(grid).step(
            np.array([1, 1]), np.array([-1, -1]), np.zeros(2, bool), np.zeros(2), np.zeros(2)
        )


def test_pibt__a_one_way_lane_cell_is_on_the_way_not_a_dead_end() -> None:
    # A one-way ring 0 -> 1 -> 2 -> 3 -> 0: every node has one way out, but none is a dead end,
    # so a robot drives round it past an idle one, which is pushed along.
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    ring = Roadmap.from_edges(
        xy, np.ones(4, dtype=np.int8), np.array([0, 1, 2, 3]), np.array([1, 2, 3, 0]), name="ring"
    )
    planner = planner_of(ring)
    assert not planner.dead_end.any()
    plan = drive(planner, [0, 1], [3, -1], ticks=4)
    check_plan(ring, plan)
    assert plan[3, 0] == 3
