"""The independent plan checker, on plans written out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from tests.warehouse_env.traffic.grids import grid_roadmap, node_at
from warehouse_env.traffic import PlanError, check_plan
from warehouse_env.world.roadmap import Roadmap


@pytest.fixture
def line() -> Roadmap:
    """Four nodes in a row, 0-1-2-3, both directions."""
    return grid_roadmap(["...."])


def test_check_plan__counts_moves_and_waits_of_a_legal_plan(line: Roadmap) -> None:
    # Robot 0 drives 0 -> 1 -> 2 (2 moves); robot 1 waits at 3 (2 waits).
    plan = np.array([[0, 3], [1, 3], [2, 3]])
    summary = check_plan(line, plan)
    assert (summary.ticks, summary.robots, summary.moves, summary.waits) == (3, 2, 2, 2)


def test_check_plan__follows_a_rotation_without_a_swap() -> None:
    ring = grid_roadmap(["..", ".."])  # a 2x2 cycle
    a, b, c, d = (
        node_at(ring, 0, 0),
        node_at(ring, 0, 1),
        node_at(ring, 1, 1),
        node_at(ring, 1, 0),
    )
    summary = check_plan(ring, np.array([[a, b, c, d], [b, c, d, a]]))
    assert summary.moves == 4


def test_check_plan__rejects_two_robots_on_one_node(line: Roadmap) -> None:
    with pytest.raises(PlanError, match=r"tick 1: vertex conflict, robots 0 and 1 both on node 2"):
        check_plan(line, np.array([[1, 3], [2, 2]]))


def test_check_plan__rejects_a_swap_along_an_edge(line: Roadmap) -> None:
    with pytest.raises(PlanError, match=r"ticks 0->1: edge conflict, robots 0 and 1 swap"):
        check_plan(line, np.array([[1, 2], [2, 1]]))


def test_check_plan__rejects_a_jump_over_a_node(line: Roadmap) -> None:
    with pytest.raises(PlanError, match=r"robot 0 jumps from node 0 to node 2"):
        check_plan(line, np.array([[0], [2]]))


def test_check_plan__respects_directed_edges() -> None:
    one_way = Roadmap.from_edges(
        np.array([[0.0, 0.0], [1.0, 0.0]]),
        np.array([1, 1], dtype=np.int8),
        np.array([0]),
        np.array([1]),
        name="one-way",
    )
    assert check_plan(one_way, np.array([[0], [1]])).moves == 1
    with pytest.raises(PlanError, match="no roadmap edge joins in that direction"):
        check_plan(one_way, np.array([[1], [0]]))


def test_check_plan__rejects_nodes_off_the_map_and_bad_shapes(line: Roadmap) -> None:
    with pytest.raises(PlanError, match=r"tick 1: robot 0 stands on node 9, not a node"):
        check_plan(line, np.array([[0], [9]]))
    with pytest.raises(PlanError, match=r"must be \(ticks, robots\)"):
        check_plan(line, np.array([0, 1]))
    with pytest.raises(PlanError, match="node ids"):
        check_plan(line, np.array([[0.5]]))


def test_check_plan__finds_a_swap_across_a_chunk_boundary(
    line: Roadmap, monkeypatch: pytest.MonkeyPatch
) -> None:
    from warehouse_env.traffic import check

    monkeypatch.setattr(check, "CHUNK_TICKS", 2)  # ticks 0-1, then 2-3: the swap is 2 -> 3
    with pytest.raises(PlanError, match=r"ticks 2->3: edge conflict, robots 0 and 1 swap"):
        check_plan(line, np.array([[0, 3], [0, 3], [1, 2], [2, 1]]))
    summary = check_plan(line, np.array([[0, 3], [1, 3], [2, 3], [1, 3], [1, 2]]))
    assert (summary.moves, summary.waits) == (4, 4)
