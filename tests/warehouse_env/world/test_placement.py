"""Anchor nodes per sector: greedy p-median of the past pickups, by hand on a line."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import warehouse_of
from warehouse_env.types import NodeRole
from warehouse_env.world.placement import sector_anchors
from warehouse_env.world.roadmap import Roadmap
from warehouse_env.world.warehouse import Warehouse


def line_warehouse() -> Warehouse:
    """Station 0, storage 1..5 (sector 0), storage 6 (sector 1), 10 m apart, both ways."""
    n = 7
    xy = np.stack([np.arange(n) * 10.0, np.zeros(n)], axis=1)
    role = np.array([NodeRole.STATION] + [NodeRole.STORAGE] * 6)
    src = np.concatenate([np.arange(n - 1), np.arange(1, n)])
    dst = np.concatenate([np.arange(1, n), np.arange(n - 1)])
    sector = np.array([-1, 0, 0, 0, 0, 0, 1])
    return warehouse_of(Roadmap.from_edges(xy, role, src, dst, name="line", sector=sector))


def test_sector_anchors__greedy_p_median_by_hand() -> None:
    anchors = sector_anchors(line_warehouse(), per_sector=2)
    # Uniform pickups on nodes 1..5: the 1-median is node 3 (mean distance 12 m). Given it, every
    # other node lowers the mean to 8 m: the tie goes to the lowest, node 1.
    assert anchors.nodes[0].tolist() == [3, 1]
    np.testing.assert_allclose(anchors.residual_m[0], [12.0, 20.0])  # (20+10+0+10+20)/5, (0..40)/5
    # Sector 1 has one storage node: its anchor repeats.
    assert anchors.nodes[1].tolist() == [6, 6]
    # One station: the mean distance from it to the pickups, 10..50 m -> 30 m; and 60 m.
    np.testing.assert_allclose(anchors.station_m, [30.0, 60.0])


def test_sector_anchors__follow_the_past_pickups() -> None:
    counts = np.zeros(7)
    counts[5] = 9.0
    counts[1] = 1.0
    anchors = sector_anchors(line_warehouse(), per_sector=2, pickup_counts=counts)
    assert anchors.nodes[0].tolist() == [5, 1]
    assert anchors.station_m[0] == pytest.approx(0.9 * 50 + 0.1 * 10)


def test_sector_anchors__rejects_bad_input() -> None:
    warehouse = line_warehouse()
    with pytest.raises(ValueError, match="per_sector"):
        sector_anchors(warehouse, per_sector=0)
    with pytest.raises(ValueError, match=r"one entry per node \(7,\)"):
        sector_anchors(warehouse, pickup_counts=np.ones(3))
    with pytest.raises(ValueError, match="finite and >= 0"):
        sector_anchors(warehouse, pickup_counts=np.full(7, -1.0))
