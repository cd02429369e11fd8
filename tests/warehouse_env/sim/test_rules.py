"""What a pre-positioning entry targets (the simulator's checks are tested through it)."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse_env.sim.allocation import Assignment, AssignmentError
from warehouse_env.sim.rules import explain_violation, keeps_rules, prepositioning_targets
from warehouse_env.types import TaskSet
from warehouse_env.world.warehouse import Warehouse


def test_rules__prepositioning_targets_a_centre_or_a_node_serving_its_own_or_given_sector(
    corridor: Warehouse,
) -> None:
    a = Assignment.concat(
        [
            Assignment.tasks(np.array([0]), np.array([3])),
            Assignment.sectors(np.array([1]), np.array([1])),
            # node 2 is a storage node of sector 0, node 3 an aisle node (no sector)
            Assignment.nodes(np.array([2, 3]), np.array([2, 3])),
            Assignment.nodes(np.array([4]), np.array([3]), sectors=1),
            Assignment.releases(np.array([5])),
        ]
    )
    is_pre, node, sector = prepositioning_targets(a, corridor)
    np.testing.assert_array_equal(is_pre, [False, True, True, True, True, False])
    centre = int(corridor.sectors.centre[1])
    np.testing.assert_array_equal(node, [-1, centre, 2, 3, 3, -1])
    np.testing.assert_array_equal(sector, [-1, 1, 0, -1, 1, -1])


def _rule_args(corridor: Warehouse, rng: np.random.Generator) -> dict[str, object]:
    """A random state of 6 robots and 8 tasks on the corridor: some published, picked, loaded."""
    robot_state = rng.integers(0, 4, size=6).astype(np.int8)
    published = int(rng.integers(0, 9))
    picked = rng.random(8) < 0.3
    return {
        "warehouse": corridor,
        "published": published,
        "task_picked": picked,
        "robot_state": robot_state,
    }


@pytest.mark.parametrize("seed", range(400))
def test_rules__keeps_rules_agrees_with_the_full_check_on_random_assignments(
    corridor: Warehouse, seed: int
) -> None:
    """The hot path's whole-array test and the entry-by-entry explanation judge alike, valid
    and invalid assignments (out-of-range ids, duplicates, loaded robots, NaN holds) mixed."""
    rng = np.random.default_rng(seed)
    args = _rule_args(corridor, rng)
    k = int(rng.integers(0, 5))

    def mostly(valid: np.ndarray, wild: np.ndarray) -> np.ndarray:  # one entry in 12 wild
        return np.where(rng.random(k) < 1 / 12, wild, valid)

    robot = mostly(rng.permutation(6)[:k], rng.integers(-1, 7, size=k))
    kind = mostly(rng.integers(0, 4, size=k), rng.integers(-1, 5, size=k)).astype(np.int8)
    target = mostly(rng.integers(0, 5, size=k), rng.integers(-2, 10, size=k))
    hold = mostly(rng.random(k) * 100, np.full(k, np.nan))
    a = Assignment(robot, kind, target, hold, mostly(np.full(k, -1), rng.integers(-2, 3, size=k)))
    tasks = TaskSet(
        publish_s=np.arange(8.0),
        pickup=np.full(8, 2),
        dropoff=np.zeros(8, dtype=np.int64),
        sector=np.zeros(8, dtype=np.int64),
    )
    keeps = keeps_rules(a, num_tasks=8, **args)  # type: ignore[arg-type]
    full = dict(args, task_set=tasks, now_s=10.0, task_picked_by=np.full(8, -1))
    full["robot_task"] = np.full(6, -1)
    try:
        explain_violation(a, **full)  # type: ignore[arg-type]
        explained = True
    except AssignmentError:
        explained = False
    assert keeps == explained
