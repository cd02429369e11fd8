"""What a pre-positioning entry targets (the simulator's checks are tested through it)."""

from __future__ import annotations

import numpy as np

from warehouse_env.sim.allocation import Assignment
from warehouse_env.sim.rules import prepositioning_targets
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
