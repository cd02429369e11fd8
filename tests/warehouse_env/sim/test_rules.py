"""What a pre-positioning entry targets (the simulator's checks are tested through it)."""

from __future__ import annotations

import numpy as np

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


def _spur_warehouse() -> Warehouse:
    """The corridor plus node 5, a one-way spur off node 4: entered, never left (off-core)."""
    from tests.conftest import corridor_warehouse, warehouse_of
    from warehouse_env.types import NodeRole
    from warehouse_env.world.roadmap import Roadmap

    base = corridor_warehouse().roadmap
    return warehouse_of(
        Roadmap.from_edges(
            np.vstack([base.xy, [[50.0, 0.0]]]),
            np.concatenate([base.role, [NodeRole.AISLE]]),
            np.concatenate([base.edge_sources, [4]]),
            np.concatenate([base.indices, [5]]),
            name="spur",
            sector=np.concatenate([base.sector, [-1]]),
        )
    )


def _random_case(warehouse: Warehouse, rng: np.random.Generator) -> tuple[Assignment, dict]:
    """A random state (6 robots, 8 tasks; a robot loaded one time in 8, some tasks published
    or picked) and a random assignment of 1-4 entries, each field valid but one time in 12."""
    k = int(rng.integers(1, 5))

    def mostly(valid: np.ndarray, wild: np.ndarray) -> np.ndarray:
        return np.where(rng.random(k) < 1 / 12, wild, valid)

    robot = mostly(rng.permutation(6)[:k], rng.integers(-1, 7, size=k))
    kind = mostly(rng.integers(0, 4, size=k), rng.integers(-1, 5, size=k)).astype(np.int8)
    target = mostly(rng.integers(0, 5, size=k), rng.integers(-2, 10, size=k))
    hold = mostly(rng.random(k) * 100, np.full(k, np.nan))
    sector = mostly(np.full(k, -1), rng.integers(-2, 3, size=k))
    state = np.where(rng.random(6) < 1 / 8, 3, rng.integers(0, 3, size=6)).astype(np.int8)
    args = {
        "warehouse": warehouse,
        "published": int(rng.integers(4, 9)),
        "task_picked": rng.random(8) < 0.1,
        "robot_state": state,
    }
    return Assignment(robot, kind, target, hold, sector), args


def test_rules__keeps_rules_agrees_with_the_full_check_on_random_assignments() -> None:
    """The hot path's whole-array test and the entry-by-entry explanation judge 2,000 random
    assignments alike, and every rule is the one that decides some of them."""
    warehouse = _spur_warehouse()
    tasks = TaskSet(
        publish_s=np.arange(8.0),
        pickup=np.full(8, 2),
        dropoff=np.zeros(8, dtype=np.int64),
        sector=np.zeros(8, dtype=np.int64),
    )
    rng = np.random.default_rng(0)
    decided: set[str] = set()
    valid = 0
    for case in range(2000):
        a, args = _random_case(warehouse, rng)
        keeps = keeps_rules(a, num_tasks=8, **args)
        try:
            explain_violation(
                a,
                task_set=tasks,
                now_s=10.0,
                task_picked_by=np.full(8, -1),
                robot_task=np.full(6, -1),
                **args,
            )
        except AssignmentError as error:
            assert not keeps, f"case {case}: keeps_rules accepts what the check refuses: {error}"
            decided.add(_rule_of(str(error)))
        else:
            assert keeps, f"case {case}: keeps_rules refuses a valid assignment {a}"
            valid += 1
    assert valid >= 500  # valid assignments are most of the hot path, and tested as such
    assert decided == set(RULE_MESSAGES), set(RULE_MESSAGES) - decided


RULE_MESSAGES = {  # searched in order: the node's message also ends "does not exist (0..5)"
    "the node does not exist": "node id",
    "does not exist (0..5)": "robot id",
    "appears more than once": "duplicate robot",
    "unknown kind": "kind",
    "is loaded": "loaded robot",
    "does not exist (0..7)": "task id",
    "more than one robot": "duplicate task",
    "not published yet": "unpublished task",
    "already picked up": "picked task",
    "sector": "sector id",
    "unreachable": "off-core node",
    "hold_until_s = NaN": "NaN hold",
}


def _rule_of(message: str) -> str:
    for needle in RULE_MESSAGES:
        if needle in message and not (needle == "sector" and "-> node" in message):
            return needle
    if "-> node" in message and "sector" in message:
        return "sector"  # a node entry's sector tag
    raise AssertionError(f"an error no rule of the test names: {message}")
