"""The segment log and the MTR bookkeeping of pending pre-positioning legs."""

from __future__ import annotations

import numpy as np

from warehouse_env.sim.metrics import SegmentKind
from warehouse_env.sim.segments import PendingLegs, SegmentLog


def test_segments__a_misguided_verdict_flags_the_robots_segments_only() -> None:
    log = SegmentLog()
    pending = PendingLegs(2, log)
    kind = int(SegmentKind.PREPOSITION)
    for r, d in ((0, 5.0), (1, 7.0), (0, 3.0)):
        pending.add(r, log.record(r, kind, 0.0, d, d))
    np.testing.assert_array_equal(pending.count, [2, 1])
    np.testing.assert_array_equal(pending.driven_m, [8.0, 7.0])
    assert pending.misled_if_ended() == [True, True, True]  # the episode ending counts them
    pending.resolve(np.array([0, 1]), misled=np.array([True, False]))
    assert log.misled == [True, False, True]
    np.testing.assert_array_equal(pending.count, [0, 0])
    np.testing.assert_array_equal(pending.driven_m, [0.0, 0.0])


def test_segments__pending_legs_in_the_same_sector_or_target_node_is_well_guided() -> None:
    pending = PendingLegs(3, SegmentLog())
    pending.sector[:] = [1, 1, -1]
    pending.node[:] = [4, 4, 9]
    misled = pending.misled_by(np.array([0, 1, 2]), np.array([1, 0, 0]), np.array([7, 7, 9]))
    # robot 0 serves its sector elsewhere; robot 1 another sector; robot 2 its target node
    np.testing.assert_array_equal(misled, [False, True, False])
