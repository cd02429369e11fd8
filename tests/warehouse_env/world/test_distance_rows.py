"""Tests of the distance rows (warehouse_env.world.distance_rows): BFS levels, compact rows,
decoding."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from tests.conftest import MAPS_DIR
from warehouse_env.types import NodeRole
from warehouse_env.world.distance_rows import (
    UNREACHABLE,
    bfs_levels,
    compact_unit,
    compute_rows,
    decode,
    grid_unit,
)
from warehouse_env.world.mapfile import load_octile_map
from warehouse_env.world.roadmap import Roadmap


def one_way_chain(length_m: float = 1.0) -> Roadmap:
    """0 <-> 1 -> 2 -> 3, and 4 -> 0: node 4 can reach everything, nothing reaches 4::

    4 -> 0 <-> 1 -> 2 -> 3
    """
    xy = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0], [0.0, 0.0]]) * length_m
    role = np.array(
        [NodeRole.STATION, NodeRole.AISLE, NodeRole.AISLE, NodeRole.STORAGE, NodeRole.AISLE]
    )
    src = np.array([0, 1, 1, 2, 4])
    dst = np.array([1, 0, 2, 3, 0])
    return Roadmap.from_edges(xy, role, src, dst, np.full(5, length_m), name="one-way")


def test_distance_rows__bfs_levels_by_hand_on_a_one_way_chain() -> None:
    roadmap = one_way_chain()
    u = int(UNREACHABLE)
    # Edges from every node to node 3: 0 -> 1 -> 2 -> 3 is 3 edges; 4 is one more.
    np.testing.assert_array_equal(bfs_levels(roadmap, 3), [3, 2, 1, 0, 4])
    # To node 0: 1 -> 0 is one edge; 2 and 3 cannot come back; 4 -> 0 is one edge.
    np.testing.assert_array_equal(bfs_levels(roadmap, 0), [0, 1, u, u, 1])
    # To node 4: nothing gets there.
    np.testing.assert_array_equal(bfs_levels(roadmap, 4), [u, u, u, u, 0])


def test_distance_rows__rows_by_hand_in_metres_with_inf_for_no_path() -> None:
    roadmap = one_way_chain(length_m=2.0)
    rows = compute_rows(roadmap, np.array([0, 3]))
    assert rows.dtype == np.float32
    np.testing.assert_array_equal(rows[0], [0.0, 2.0, np.inf, np.inf, 2.0])
    np.testing.assert_array_equal(rows[1], [6.0, 4.0, 2.0, 0.0, 8.0])
    compact = compute_rows(roadmap, np.array([0, 3]), compact=True)
    assert compact.dtype == np.uint16
    np.testing.assert_array_equal(compact[1], [3, 2, 1, 0, 4])
    np.testing.assert_array_equal(decode(compact, 2.0, np.float32), rows)


@pytest.mark.parametrize("cell_size_m", [1.0, 3.0])
def test_distance_rows__bfs_rows_equal_dijkstra_bit_for_bit_on_the_small_map(
    cell_size_m: float,
) -> None:
    roadmap = load_octile_map(MAPS_DIR / "warehouse_small.map", cell_size_m=cell_size_m)
    assert grid_unit(roadmap) == cell_size_m
    targets = np.concatenate([roadmap.storage_nodes[::7], roadmap.station_nodes])
    got = compute_rows(roadmap, targets)  # BFS
    expected = dijkstra(roadmap.csr_reversed, directed=True, indices=targets).astype(np.float32)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, expected)
    compact = compute_rows(roadmap, targets, compact=True)
    np.testing.assert_array_equal(decode(compact, cell_size_m, np.float32), expected)
    np.testing.assert_array_equal(decode(compact, cell_size_m), expected.astype(np.float64))


def test_distance_rows__rows_of_an_irregular_graph_come_from_dijkstra() -> None:
    roadmap = load_octile_map(MAPS_DIR / "warehouse_small.map", connectivity=8)
    assert grid_unit(roadmap) is None and compact_unit(roadmap) is None
    targets = roadmap.station_nodes
    expected = dijkstra(roadmap.csr_reversed, directed=True, indices=targets).astype(np.float32)
    np.testing.assert_array_equal(compute_rows(roadmap, targets), expected)
    with pytest.raises(ValueError, match=r"cannot hold compact rows.*whole-number length"):
        compute_rows(roadmap, targets, compact=True)


def test_distance_rows__grid_unit_needs_one_whole_number_length() -> None:
    assert grid_unit(one_way_chain(1.0)) == 1.0
    assert grid_unit(one_way_chain(2.0)) == 2.0
    assert grid_unit(one_way_chain(1.5)) is None  # BFS x 1.5 need not equal Dijkstra's sums
    assert grid_unit(one_way_chain(0.5)) is None


def test_distance_rows__decode_keeps_scalars_scalar_and_float_rows_as_they_are() -> None:
    levels = np.array([[0, 3, int(UNREACHABLE)]], dtype=np.uint16)
    np.testing.assert_array_equal(decode(levels, 1.0), [[0.0, 3.0, np.inf]])
    value = decode(levels[0, 1], 2.0)
    assert np.ndim(value) == 0 and value == 6.0
    rows = np.array([1.5, np.inf], dtype=np.float32)
    assert decode(rows, None, np.float32) is rows
    assert decode(rows, None).dtype == np.float64
