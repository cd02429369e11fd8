"""Tests of sectors and the high-level graph G_H (warehouse_env.world.sectors)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from tests.conftest import MAPS_DIR
from warehouse_env.types import NodeRole
from warehouse_env.world.distances import DistanceTable
from warehouse_env.world.layouts import PRESETS, generate_layout
from warehouse_env.world.mapfile import load_octile_map
from warehouse_env.world.roadmap import Roadmap, RoadmapError
from warehouse_env.world.sectors import (
    DEFAULT_EPSILON,
    RELATION_TYPES,
    SectorGraph,
    gaussian_adjacency,
    partition_storage,
    sector_centres,
    sector_centroids,
)
from warehouse_env.world.warehouse import Warehouse

SMALL_MAP = MAPS_DIR / "warehouse_small.map"
needs_maps = pytest.mark.skipif(not SMALL_MAP.exists(), reason=f"{SMALL_MAP} not found")
A, S, T = NodeRole.AISLE, NodeRole.STORAGE, NodeRole.STATION


# ---------------------------------------------------------------------- Eq. 1
def test_sectors__gaussian_adjacency_hand_computed_three_sectors() -> None:
    d = np.array([[0.0, 10.0, 20.0], [10.0, 0.0, 30.0], [20.0, 30.0, 0.0]])
    adjacency = gaussian_adjacency(d, sigma=10.0, epsilon=0.1)
    assert adjacency[0, 1] == pytest.approx(math.exp(-1.0))
    assert adjacency[0, 1] == pytest.approx(0.3679, abs=1e-4)
    assert adjacency[1, 0] == pytest.approx(math.exp(-1.0))
    # exp(-4) = 0.0183 < 0.1 -> 0; exp(-9) -> 0
    assert adjacency[0, 2] == 0.0
    assert adjacency[2, 0] == 0.0
    assert adjacency[1, 2] == 0.0
    assert adjacency[2, 1] == 0.0
    np.testing.assert_array_equal(np.diag(adjacency), 0.0)
    # Without the threshold exp(-4) survives.
    loose = gaussian_adjacency(d, sigma=10.0, epsilon=0.0)
    assert loose[0, 2] == pytest.approx(math.exp(-4.0))
    assert loose[0, 2] == pytest.approx(0.0183, abs=1e-4)
    assert loose[1, 2] == pytest.approx(math.exp(-9.0))
    np.testing.assert_array_equal(np.diag(loose), 0.0)


def test_sectors__gaussian_adjacency_keeps_the_threshold_value_itself() -> None:
    d = np.array([[0.0, 10.0], [10.0, 0.0]])
    adjacency = gaussian_adjacency(d, sigma=10.0, epsilon=math.exp(-1.0))
    assert adjacency[0, 1] == pytest.approx(math.exp(-1.0))


def test_sectors__gaussian_adjacency_keeps_asymmetry() -> None:
    d = np.array([[0.0, 10.0], [20.0, 0.0]])
    adjacency = gaussian_adjacency(d, sigma=10.0, epsilon=0.0)
    assert adjacency[0, 1] == pytest.approx(math.exp(-1.0))
    assert adjacency[1, 0] == pytest.approx(math.exp(-4.0))
    assert gaussian_adjacency(d, sigma=10.0, epsilon=0.1)[1, 0] == 0.0


def test_sectors__gaussian_adjacency_unreachable_is_zero_and_nonzero_diagonal_ignored() -> None:
    d = np.array([[5.0, np.inf], [1.0, 5.0]])
    adjacency = gaussian_adjacency(d, sigma=1.0, epsilon=0.0)
    assert adjacency[0, 1] == 0.0
    assert adjacency[1, 0] == pytest.approx(math.exp(-1.0))
    np.testing.assert_array_equal(np.diag(adjacency), 0.0)


@pytest.mark.parametrize("sigma", [0.0, -1.0, float("nan"), float("inf")])
def test_sectors__gaussian_adjacency_rejects_bad_sigma(sigma: float) -> None:
    with pytest.raises(ValueError, match="sigma must be a finite number > 0"):
        gaussian_adjacency(np.zeros((2, 2)), sigma=sigma, epsilon=0.1)


@pytest.mark.parametrize("epsilon", [-0.1, 1.5, float("nan")])
def test_sectors__gaussian_adjacency_rejects_bad_epsilon(epsilon: float) -> None:
    with pytest.raises(ValueError, match=r"epsilon must lie in \[0, 1\]"):
        gaussian_adjacency(np.zeros((2, 2)), sigma=1.0, epsilon=epsilon)


def test_sectors__gaussian_adjacency_rejects_non_square_distance() -> None:
    with pytest.raises(ValueError, match=r"square matrix; got shape \(2, 3\)"):
        gaussian_adjacency(np.zeros((2, 3)), sigma=1.0, epsilon=0.1)


# ---------------------------------------------------------------------- partition
@pytest.fixture(scope="module")
def small_layout():
    return generate_layout(PRESETS["small"].layout, name="small")


@pytest.fixture(scope="module")
def small_map() -> Roadmap:
    if not SMALL_MAP.exists():
        pytest.skip(f"{SMALL_MAP} not found")
    return load_octile_map(SMALL_MAP)


def _bbox_area(xy: np.ndarray) -> float:
    span = xy.max(axis=0) - xy.min(axis=0) + 1.0
    return float(span[0] * span[1])


@pytest.mark.parametrize("k", [1, 2, 5, 6, 8, 16])
def test_sectors__partition_of_small_map_is_complete_balanced_and_compact(
    small_map: Roadmap, k: int
) -> None:
    labels = partition_storage(small_map, k)
    storage = small_map.storage_nodes
    assert labels.dtype == np.int32
    assert labels.shape == (small_map.num_nodes,)
    assert (labels[storage] >= 0).all()
    np.testing.assert_array_equal(labels[small_map.role != NodeRole.STORAGE], -1)
    sizes = np.bincount(labels[storage])
    assert sizes.size == k
    assert sizes.sum() == storage.size == 342
    # Measured: max/min is 1.0 for k in {1, 2, 3, 6} and at most 1.048 (k = 16).
    assert sizes.max() / sizes.min() <= 1.1
    if k > 1:
        whole = _bbox_area(small_map.xy[storage])
        for s in range(k):
            assert _bbox_area(small_map.xy[storage[labels[storage] == s]]) < whole
    labelled = small_map.with_sectors(labels)
    assert labelled.num_sectors == k


def test_sectors__partition_sizes_follow_the_sector_count_exactly_when_divisible(
    small_map: Roadmap,
) -> None:
    for k, size in ((2, 171), (3, 114), (6, 57)):
        np.testing.assert_array_equal(
            np.bincount(partition_storage(small_map, k)[small_map.storage_nodes]), size
        )


def test_sectors__partition_is_deterministic(small_map: Roadmap) -> None:
    first = partition_storage(small_map, 7)
    second = partition_storage(small_map, 7)
    np.testing.assert_array_equal(first, second)


def test_sectors__partition_numbers_left_before_right(small_map: Roadmap) -> None:
    labelled = small_map.with_sectors(partition_storage(small_map, 2))
    centroids = sector_centroids(labelled)
    # The map is 57 wide and 33 high, so the first cut is vertical.
    assert centroids[0, 0] < centroids[1, 0]
    storage = labelled.storage_nodes
    left_max = labelled.xy[storage[labelled.sector[storage] == 0], 0].max()
    right_min = labelled.xy[storage[labelled.sector[storage] == 1], 0].min()
    assert left_max <= right_min


def test_sectors__partition_never_splits_groups(small_layout) -> None:
    roadmap = small_layout.roadmap
    storage = roadmap.storage_nodes
    labels = partition_storage(roadmap, 6, groups=small_layout.block_of)
    blocks = small_layout.block_of[storage]
    for block in np.unique(blocks).tolist():
        assert np.unique(labels[storage[blocks == block]]).size == 1
    sizes = np.bincount(labels[storage])
    np.testing.assert_array_equal(sizes, 90)  # 108 blocks of 5 shelves, 18 blocks a sector


def test_sectors__partition_groups_on_each_preset_stay_whole_and_balanced() -> None:
    # Measured max/min sector size: small 1.0, middle 1.125, large 1.2 (whole blocks only).
    for name, bound in (("small", 1.0), ("middle", 1.125), ("large", 1.2)):
        spec = PRESETS[name]
        layout = generate_layout(spec.layout, name=name)
        storage = layout.roadmap.storage_nodes
        labels = partition_storage(layout.roadmap, spec.sectors, groups=layout.block_of)
        sizes = np.bincount(labels[storage])
        assert sizes.size == spec.sectors
        assert sizes.max() / sizes.min() <= bound + 1e-9
        pairs = np.unique(np.stack([layout.block_of[storage], labels[storage]], axis=1), axis=0)
        assert pairs.shape[0] == spec.layout.num_blocks  # one sector per block


def test_sectors__partition_ignores_groups_when_there_are_too_few(small_map: Roadmap) -> None:
    groups = np.where(small_map.role == NodeRole.STORAGE, 0, -1)
    labels = partition_storage(small_map, 3, groups=groups)
    np.testing.assert_array_equal(np.bincount(labels[small_map.storage_nodes]), 114)


def test_sectors__partition_rejects_bad_sector_counts(small_map: Roadmap) -> None:
    with pytest.raises(ValueError, match="cannot make 343 sectors from 342 storage nodes"):
        partition_storage(small_map, 343)
    with pytest.raises(ValueError, match="positive integer; got 0"):
        partition_storage(small_map, 0)
    with pytest.raises(ValueError, match=r"positive integer; got 2\.5"):
        partition_storage(small_map, 2.5)  # type: ignore[arg-type]
    # As many sectors as storage nodes: one node each.
    labels = partition_storage(small_map, 342)
    np.testing.assert_array_equal(np.bincount(labels[small_map.storage_nodes]), 1)


def test_sectors__sector_centres_need_a_partition(small_map: Roadmap) -> None:
    with pytest.raises(RoadmapError, match="the roadmap has no sectors; partition it first"):
        sector_centres(small_map)


# ---------------------------------------------------------------------- SectorGraph on real maps
@pytest.fixture(scope="module")
def graphs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Warehouse]:
    cache = tmp_path_factory.mktemp("sector-cache")
    out = {"small-preset": Warehouse.from_preset("small", cache_dir=cache)}
    if SMALL_MAP.exists():
        out["small-map"] = Warehouse.from_file(SMALL_MAP, sectors=6, cache_dir=cache)
    return out


GRAPH_NAMES = ["small-preset", pytest.param("small-map", marks=needs_maps)]


@pytest.mark.parametrize("name", GRAPH_NAMES)
def test_sectors__centres_are_reachable_aisle_or_storage_nodes(
    graphs: dict[str, Warehouse], name: str
) -> None:
    warehouse = graphs[name]
    roadmap, graph = warehouse.roadmap, warehouse.sectors
    assert graph.num_sectors == roadmap.num_sectors == 6
    assert graph.centre.shape == (6,)
    assert roadmap.core_mask[graph.centre].all()
    assert np.isin(roadmap.role[graph.centre], [NodeRole.AISLE, NodeRole.STORAGE]).all()
    assert np.unique(graph.centre).size == 6
    # The centre is the eligible node nearest the centroid.
    eligible = np.flatnonzero(
        roadmap.core_mask & np.isin(roadmap.role, [NodeRole.AISLE, NodeRole.STORAGE])
    )
    for s in range(6):
        d = np.linalg.norm(roadmap.xy[eligible] - graph.centroid[s], axis=1)
        assert np.linalg.norm(roadmap.xy[graph.centre[s]] - graph.centroid[s]) == pytest.approx(
            d.min()
        )
    np.testing.assert_allclose(
        graph.centroid,
        [roadmap.xy[roadmap.sector_nodes(s)].mean(axis=0) for s in range(6)],
    )
    np.testing.assert_array_equal(graph.size, [roadmap.sector_nodes(s).size for s in range(6)])


@pytest.mark.parametrize("name", GRAPH_NAMES)
def test_sectors__distance_matrix_matches_the_distance_table(
    graphs: dict[str, Warehouse], name: str
) -> None:
    warehouse = graphs[name]
    graph, table = warehouse.sectors, warehouse.distances
    for i in range(6):
        for j in range(6):
            expected = 0.0 if i == j else table.between(int(graph.centre[i]), int(graph.centre[j]))
            assert graph.distance[i, j] == pytest.approx(expected)
    reference = dijkstra(warehouse.roadmap.csr, directed=True, indices=graph.centre)[
        :, graph.centre
    ]
    np.fill_diagonal(reference, 0.0)
    np.testing.assert_allclose(graph.distance, reference, rtol=1e-6)
    assert np.isfinite(graph.distance).all()


@pytest.mark.parametrize("name", GRAPH_NAMES)
def test_sectors__sigma_defaults_to_std_of_off_diagonal_distances(
    graphs: dict[str, Warehouse], name: str
) -> None:
    graph = graphs[name].sectors
    off = graph.distance[~np.eye(6, dtype=bool)]
    assert graph.sigma == pytest.approx(off.std())
    assert graph.epsilon == DEFAULT_EPSILON == 0.1
    expected = gaussian_adjacency(graph.distance, off.std(), 0.1)
    np.testing.assert_allclose(graph.adjacency, expected)


@pytest.mark.parametrize("name", GRAPH_NAMES)
def test_sectors__flow_rows_sum_to_one_or_zero_with_zero_diagonal(
    graphs: dict[str, Warehouse], name: str
) -> None:
    flow = graphs[name].sectors.flow
    assert flow.shape == (6, 6)
    np.testing.assert_array_equal(np.diag(flow), 0.0)
    assert (flow >= 0).all()
    sums = flow.sum(axis=1)
    assert np.all(np.isclose(sums, 1.0) | (sums == 0.0))
    assert np.isclose(sums, 1.0).any()


@needs_maps
def test_sectors__flow_counts_route_nodes_per_territory(graphs: dict[str, Warehouse]) -> None:
    """Reference: walk each shortest-path tree route node by node (no pointer doubling)."""
    warehouse = graphs["small-map"]
    roadmap, graph = warehouse.roadmap, warehouse.sectors
    counts = np.zeros((6, 6))
    for csr in (roadmap.csr, roadmap.csr_reversed):
        _, pred = dijkstra(csr, directed=True, indices=graph.centre, return_predecessors=True)
        for i in range(6):
            for station in roadmap.station_nodes.tolist():
                node = station
                while node >= 0:
                    counts[i, graph.territory[node]] += 1
                    node = pred[i, node]
    np.fill_diagonal(counts, 0.0)
    np.testing.assert_allclose(graph.flow, counts / counts.sum(axis=1, keepdims=True))


@pytest.mark.parametrize("name", GRAPH_NAMES)
def test_sectors__hyperedges_are_exactly_the_pairs_with_positive_adjacency(
    graphs: dict[str, Warehouse], name: str
) -> None:
    graph = graphs[name].sectors
    a = graph.adjacency
    expected = {(i, j) for i in range(6) for j in range(i + 1, 6) if a[i, j] > 0 or a[j, i] > 0}
    assert {tuple(p) for p in graph.hyperedges.tolist()} == expected
    assert graph.num_hyperedges == len(expected)
    assert graph.incidence.shape == (6, len(expected))
    np.testing.assert_array_equal(graph.incidence.sum(axis=0), 2.0)
    assert set(np.unique(graph.incidence).tolist()) <= {0.0, 1.0}
    for e, (i, j) in enumerate(graph.hyperedges.tolist()):
        assert graph.incidence[i, e] == graph.incidence[j, e] == 1.0
        assert graph.edge_distance[e] == pytest.approx(
            0.5 * (graph.distance[i, j] + graph.distance[j, i])
        )


@pytest.mark.parametrize("name", GRAPH_NAMES)
def test_sectors__loose_threshold_gives_a_complete_hypergraph(
    graphs: dict[str, Warehouse], name: str
) -> None:
    warehouse = graphs[name]
    graph = SectorGraph.build(warehouse.roadmap, warehouse.distances, sigma=1e6, epsilon=0.0)
    assert graph.num_hyperedges == 15  # all 6 * 5 / 2 pairs
    np.testing.assert_array_equal(graph.incidence.sum(axis=0), 2.0)
    np.testing.assert_array_equal(graph.incidence.sum(axis=1), 5.0)


@pytest.mark.parametrize("name", GRAPH_NAMES)
def test_sectors__relations_are_symmetric_with_zero_diagonal(
    graphs: dict[str, Warehouse], name: str
) -> None:
    warehouse = graphs[name]
    graph = warehouse.sectors
    assert graph.relation_names == RELATION_TYPES
    assert RELATION_TYPES == ("neighbouring", "shared-station", "same-aisle", "highway-linked")
    assert graph.relations.shape == (4, 6, 6)
    assert graph.relations.dtype == np.float32
    assert set(np.unique(graph.relations).tolist()) <= {0.0, 1.0}
    np.testing.assert_array_equal(graph.relations, graph.relations.transpose(0, 2, 1))
    for r in range(4):
        np.testing.assert_array_equal(np.diag(graph.relations[r]), 0.0)
    assert graph.relations[0].sum() > 0  # sectors tile the map, so some border each other
    # shared-station agrees with nearest_station
    same = graph.nearest_station[:, None] == graph.nearest_station[None, :]
    np.fill_diagonal(same, False)
    np.testing.assert_array_equal(graph.relations[1], same.astype(np.float32))
    has_highway = warehouse.roadmap.counts()["highway"] > 0
    assert (graph.relations[3].sum() > 0) == has_highway


@pytest.mark.parametrize("name", GRAPH_NAMES)
def test_sectors__nearest_station_and_territory(graphs: dict[str, Warehouse], name: str) -> None:
    warehouse = graphs[name]
    roadmap, graph, table = warehouse.roadmap, warehouse.sectors, warehouse.distances
    to_station = table.matrix(graph.centre, roadmap.station_nodes)
    np.testing.assert_allclose(
        table.between(graph.centre, graph.nearest_station), to_station.min(axis=1)
    )
    assert graph.territory.shape == (roadmap.num_nodes,)
    storage = roadmap.storage_nodes
    np.testing.assert_array_equal(graph.territory[storage], roadmap.sector[storage])
    assert set(np.unique(graph.territory).tolist()) == set(range(6))


def test_sectors__graph_arrays_are_read_only(graphs: dict[str, Warehouse]) -> None:
    graph = graphs["small-preset"].sectors
    for array in (graph.adjacency, graph.flow, graph.incidence, graph.relations, graph.distance):
        with pytest.raises(ValueError):
            array[0, 0] = 1.0


# ---------------------------------------------------------------------- a hand-built corridor
def corridor() -> Roadmap:
    """A two-way corridor::

    x:  0          10        20           32        40
        0 station  1 aisle   2 storage    3 aisle   4 storage
                             (sector 0)             (sector 1)
    """
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [32.0, 0.0], [40.0, 0.0]])
    role = np.array([T, A, S, A, S])
    src = np.array([0, 1, 1, 2, 2, 3, 3, 4])
    dst = np.array([1, 0, 2, 1, 3, 2, 4, 3])
    return Roadmap.from_edges(
        xy, role, src, dst, name="corridor", sector=np.array([-1, -1, 0, -1, 1])
    )


def corridor_graph(**kwargs: object) -> SectorGraph:
    roadmap = corridor()
    targets = np.concatenate([roadmap.storage_nodes, roadmap.station_nodes])
    table = DistanceTable.build(roadmap, targets, cache_dir=False)
    return SectorGraph.build(roadmap, table, **kwargs)  # type: ignore[arg-type]


def test_sectors__corridor_centres_distances_and_territories() -> None:
    graph = corridor_graph(sigma=20.0)
    np.testing.assert_array_equal(graph.centre, [2, 4])
    np.testing.assert_allclose(graph.distance, [[0.0, 20.0], [20.0, 0.0]])
    # nodes 0, 1, 2 are nearest storage node 2; nodes 3 (8 m from 4) and 4 nearest node 4
    np.testing.assert_array_equal(graph.territory, [0, 0, 0, 1, 1])
    np.testing.assert_array_equal(graph.nearest_station, [0, 0])
    np.testing.assert_array_equal(graph.size, [1, 1])


def test_sectors__corridor_flow_matrix_by_hand() -> None:
    # Sector 0's round trip 2 -> 1 -> 0 -> 1 -> 2 stays in territory 0: row 0 is all zero.
    # Sector 1's round trip 4 -> 3 -> 2 -> 1 -> 0 and back crosses territory 0: row 1 = [1, 0].
    graph = corridor_graph(sigma=20.0)
    np.testing.assert_array_equal(graph.flow, [[0.0, 0.0], [1.0, 0.0]])


def test_sectors__corridor_relations_by_hand() -> None:
    graph = corridor_graph(sigma=20.0)
    both = [[0.0, 1.0], [1.0, 0.0]]
    # neighbouring: edge 2 <-> 3 joins the territories
    np.testing.assert_array_equal(graph.relations[0], both)
    # shared-station: both centres' nearest station is node 0
    np.testing.assert_array_equal(graph.relations[1], both)
    # same-aisle: aisle node 3 faces storage of both sectors
    np.testing.assert_array_equal(graph.relations[2], both)
    # highway-linked: no highway
    np.testing.assert_array_equal(graph.relations[3], 0.0)


def test_sectors__corridor_adjacency_and_hypergraph_follow_sigma() -> None:
    linked = corridor_graph(sigma=20.0)  # exp(-20^2 / 20^2) = exp(-1) >= 0.1
    np.testing.assert_allclose(linked.adjacency, [[0.0, math.exp(-1.0)], [math.exp(-1.0), 0.0]])
    np.testing.assert_array_equal(linked.hyperedges, [[0, 1]])
    np.testing.assert_array_equal(linked.incidence, [[1.0], [1.0]])
    np.testing.assert_allclose(linked.edge_distance, [20.0])
    apart = corridor_graph(sigma=10.0)  # exp(-4) = 0.018 < 0.1
    np.testing.assert_array_equal(apart.adjacency, 0.0)
    assert apart.hyperedges.shape == (0, 2)
    assert apart.incidence.shape == (2, 0)
    assert apart.num_hyperedges == 0


def test_sectors__corridor_one_way_gives_asymmetric_distances() -> None:
    # Make 3 -> 2 a long detour-free edge of 50 m: d(4 -> 2) = 8 + 50 = 58, d(2 -> 4) = 20.
    roadmap = corridor()
    length = roadmap.length.copy()
    pos = int(np.flatnonzero((roadmap.edge_sources == 3) & (roadmap.indices == 2))[0])
    length[pos] = 50.0
    roadmap = Roadmap.from_edges(
        roadmap.xy,
        roadmap.role,
        roadmap.edge_sources,
        roadmap.indices,
        length,
        sector=roadmap.sector,
    )
    table = DistanceTable.build(roadmap, [0, 2, 4], cache_dir=False)
    graph = SectorGraph.build(roadmap, table, sigma=20.0, epsilon=0.0)
    np.testing.assert_allclose(graph.distance, [[0.0, 20.0], [58.0, 0.0]])
    assert graph.adjacency[0, 1] == pytest.approx(math.exp(-1.0))
    assert graph.adjacency[1, 0] == pytest.approx(math.exp(-(58.0**2) / 400.0))
    np.testing.assert_allclose(graph.edge_distance, [39.0])
