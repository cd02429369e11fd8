"""Tests of the distance tables and their disk cache (warehouse_env.world.distances)."""

from __future__ import annotations

import gc
import json
import re
import tracemalloc
import warnings
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from tests.conftest import MAPS_DIR
from warehouse_env.types import NodeRole
from warehouse_env.world.distance_cache import cache_key, cache_paths
from warehouse_env.world.distances import DistanceTable, NodeDistances, default_cache_dir
from warehouse_env.world.layouts import LayoutConfig, generate_layout
from warehouse_env.world.mapfile import load_octile_map
from warehouse_env.world.placement import sector_anchors
from warehouse_env.world.roadmap import Roadmap
from warehouse_env.world.warehouse import Warehouse

SMALL_MAP = MAPS_DIR / "warehouse_small.map"


@pytest.fixture(scope="module")
def small_map() -> Roadmap:
    if not SMALL_MAP.exists():
        pytest.skip(f"{SMALL_MAP} not found")
    return load_octile_map(SMALL_MAP)


@pytest.fixture(scope="module")
def directed() -> Roadmap:
    """A small generated layout with two one-way highway lanes (so d(u, v) != d(v, u))."""
    cfg = LayoutConfig(
        block_cols=4,
        block_rows=2,
        block_w=2,
        block_h=4,
        highway_lanes=2,
        stations_per_side=2,
        diagonal_aisles=True,
    )
    return generate_layout(cfg, name="directed").roadmap


def targets_of(roadmap: Roadmap) -> np.ndarray:
    return np.concatenate([roadmap.storage_nodes, roadmap.station_nodes])


@pytest.fixture(scope="module")
def small_table(small_map: Roadmap) -> DistanceTable:
    return DistanceTable.build(small_map, targets_of(small_map), cache_dir=False)


# ---------------------------------------------------------------------- values
def test_distances__equal_networkx_on_random_pairs_of_small_map(
    small_map: Roadmap, small_table: DistanceTable
) -> None:
    graph = small_map.to_networkx()
    rng = np.random.default_rng(0)
    origins = rng.integers(0, small_map.num_nodes, size=40)
    targets = rng.choice(small_table.targets, size=40)
    got = small_table.between(origins, targets)
    expected = [
        nx.shortest_path_length(graph, int(o), int(t), weight="length")
        for o, t in zip(origins, targets, strict=True)
    ]
    np.testing.assert_allclose(got, expected)
    assert got.dtype == np.float64


def test_distances__rows_equal_scipy_reference(
    small_map: Roadmap, small_table: DistanceTable
) -> None:
    some = small_table.targets[::37]
    reference = dijkstra(small_map.csr.T, directed=True, indices=some)
    rows = small_table.rows(some)
    assert rows.shape == (some.size, small_map.num_nodes)
    assert rows.dtype == np.float32
    np.testing.assert_allclose(rows, reference)
    assert np.isfinite(rows).all()  # the small map is connected


def test_distances__directed_graph_distances_run_from_node_to_target(directed: Roadmap) -> None:
    table = DistanceTable.build(directed, targets_of(directed), cache_dir=False)
    graph = directed.to_networkx()
    rng = np.random.default_rng(1)
    origins = rng.integers(0, directed.num_nodes, size=30)
    targets = rng.choice(table.targets, size=30)
    expected = [
        nx.shortest_path_length(graph, int(o), int(t), weight="length")
        for o, t in zip(origins, targets, strict=True)
    ]
    np.testing.assert_allclose(table.between(origins, targets), expected, rtol=1e-6)
    # The highway makes some distances asymmetric; the table must not have mixed them up.
    stations = directed.station_nodes
    there = table.matrix(stations, stations)
    assert not np.allclose(there, there.T)
    forward = dijkstra(directed.csr, directed=True, indices=stations)[:, stations]
    np.testing.assert_allclose(there, forward, rtol=1e-6)


def test_distances__matrix_and_between_agree(
    small_map: Roadmap, small_table: DistanceTable
) -> None:
    origins = np.array([0, 5, 100, 900])
    dests = small_map.station_nodes[:3]
    block = small_table.matrix(origins, dests)
    assert block.shape == (4, 3)
    assert block.dtype == np.float64
    for i, o in enumerate(origins.tolist()):
        for j, d in enumerate(dests.tolist()):
            assert block[i, j] == small_table.between(o, d)
    assert small_table.matrix(np.array([], dtype=int), dests).shape == (0, 3)
    assert float(small_table.between(int(dests[0]), int(dests[0]))) == 0.0


def test_distances__path_is_a_valid_edge_sequence_of_the_right_length(
    small_map: Roadmap, small_table: DistanceTable, directed: Roadmap
) -> None:
    rng = np.random.default_rng(2)
    for roadmap, table in (
        (small_map, small_table),
        (directed, DistanceTable.build(directed, targets_of(directed), cache_dir=False)),
    ):
        edges = {
            (u, v): w
            for u, v, w in zip(
                roadmap.edge_sources.tolist(),
                roadmap.indices.tolist(),
                roadmap.length.tolist(),
                strict=True,
            )
        }
        for _ in range(15):
            origin = int(rng.integers(0, roadmap.num_nodes))
            target = int(rng.choice(table.targets))
            nodes, cum = table.path(origin, target)
            assert nodes[0] == origin and nodes[-1] == target
            assert cum[0] == 0.0
            assert nodes.size == cum.size
            steps = [
                edges[(u, v)] for u, v in zip(nodes[:-1].tolist(), nodes[1:].tolist(), strict=True)
            ]
            np.testing.assert_allclose(np.diff(cum), steps)
            assert cum[-1] == pytest.approx(float(table.between(origin, target)), rel=1e-5)


def test_distances__path_to_itself_and_unreachable_path() -> None:
    # 0 station <-> 1 storage; 2 aisle -> 0 only (nobody reaches 2).
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    role = np.array([NodeRole.STATION, NodeRole.STORAGE, NodeRole.AISLE])
    roadmap = Roadmap.from_edges(xy, role, np.array([0, 1, 2]), np.array([1, 0, 0]))
    table = DistanceTable.build(roadmap, [0, 2], cache_dir=False)
    nodes, cum = table.path(1, 1 - 1)
    np.testing.assert_array_equal(nodes, [1, 0])
    np.testing.assert_allclose(cum, [0.0, 1.0])
    nodes, cum = table.path(0, 0)
    np.testing.assert_array_equal(nodes, [0])
    np.testing.assert_array_equal(cum, [0.0])
    assert np.isinf(table.between(0, 2))
    with pytest.raises(
        ValueError, match=r"node 0 \(station, x=0 y=0\) cannot reach 2 \(aisle, x=0 y=1\)"
    ):
        table.path(0, 2)


def test_distances__targets_are_unique_and_sorted(small_map: Roadmap) -> None:
    table = DistanceTable.build(small_map, [50, 3, 50, 7, 3], cache_dir=False)
    np.testing.assert_array_equal(table.targets, [3, 7, 50])
    assert table.num_targets == 3
    np.testing.assert_array_equal(table.row_of[[3, 7, 50, 4]], [0, 1, 2, -1])


def test_distances__build_rejects_no_targets_and_out_of_range(small_map: Roadmap) -> None:
    with pytest.raises(ValueError, match="needs at least one target node"):
        DistanceTable.build(small_map, [], cache_dir=False)
    with pytest.raises(ValueError, match=r"target nodes must lie in 0\.\.1276; got 0\.\.1277"):
        DistanceTable.build(small_map, [0, 1277], cache_dir=False)
    with pytest.raises(ValueError, match=r"0\.\.1276; got -1\.\.5"):
        DistanceTable.build(small_map, [-1, 5], cache_dir=False)


@pytest.mark.parametrize("lazy", [False, True], ids=["dense", "lazy"])
def test_distances__non_target_raises_key_error_naming_it(small_map: Roadmap, lazy: bool) -> None:
    table = DistanceTable.build(
        small_map,
        small_map.station_nodes,
        cache_dir=False,
        max_dense_bytes=1 if lazy else 1 << 30,
    )
    assert table.is_lazy == lazy
    not_target = int(small_map.storage_nodes[0])
    station = int(small_map.station_nodes[0])
    pattern = rf"node\(s\) \[{not_target}\] are not targets of this distance table"
    with pytest.raises(KeyError, match=pattern):
        table.rows([not_target])
    with pytest.raises(KeyError, match=pattern):
        table.between(station, not_target)
    with pytest.raises(KeyError, match=pattern):
        table.matrix(np.array([station]), np.array([station, not_target]))
    with pytest.raises(KeyError, match=pattern):
        table.path(station, not_target)


@pytest.mark.parametrize("lazy", [False, True], ids=["dense", "lazy"])
def test_distances__added_targets_answer_like_a_table_built_with_them(
    small_map: Roadmap, lazy: bool
) -> None:
    table = DistanceTable.build(
        small_map, small_map.station_nodes, cache_dir=False, max_dense_bytes=1 if lazy else 1 << 30
    )
    extra = small_map.storage_nodes[:3]
    reference = DistanceTable.build(
        small_map, np.concatenate([small_map.station_nodes, extra]), cache_dir=False
    )
    table.add_targets(extra)
    sources = np.arange(0, small_map.num_nodes, 7)
    station = small_map.station_nodes[:2]
    targets = np.concatenate([station, extra])
    np.testing.assert_array_equal(table.rows(targets), reference.rows(targets))
    np.testing.assert_array_equal(
        table.matrix(sources, targets), reference.matrix(sources, targets)
    )
    pairs = np.resize(targets, sources.size)
    np.testing.assert_array_equal(table.between(sources, pairs), reference.between(sources, pairs))
    assert table.dense_rows(extra) is None  # the motion model's fast path is for table targets
    with pytest.raises(ValueError, match="nodes must lie in"):
        table.add_targets([small_map.num_nodes])


def test_distances__from_rows_is_between_on_table_targets(small_table: DistanceTable) -> None:
    goals = small_table.targets[:4].astype(np.int64)
    rows = small_table.dense_rows(goals)
    assert rows is not None
    heads = np.arange(12).reshape(4, 3)
    np.testing.assert_array_equal(
        small_table.from_rows(rows, heads), small_table.between(heads, goals[:, None])
    )


# ---------------------------------------------------------------------- disk cache
def _build(roadmap: Roadmap, cache: Path, **kwargs: object) -> DistanceTable:
    return DistanceTable.build(roadmap, targets_of(roadmap), cache_dir=cache, **kwargs)  # type: ignore[arg-type]


def _paths(roadmap: Roadmap, cache: Path) -> tuple[Path, Path]:
    targets = np.unique(targets_of(roadmap)).astype(np.int64)
    return cache_paths(cache, cache_key(roadmap, targets))


def test_distances__second_build_loads_identical_data_from_cache(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    first = _build(small_map, cache)
    assert not first.built_from_cache
    data_path, meta_path = _paths(small_map, cache)
    assert data_path.exists() and meta_path.exists()
    assert sorted(p.name for p in cache.iterdir()) == sorted([data_path.name, meta_path.name])
    meta = json.loads(meta_path.read_text())
    assert meta["shape"] == [small_table.num_targets, small_map.num_nodes]
    assert meta["dtype"] == "float32"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        second = _build(small_map, cache)
    assert second.built_from_cache
    assert not second.is_lazy
    np.testing.assert_array_equal(
        second.rows(second.targets), small_table.rows(small_table.targets)
    )
    np.testing.assert_array_equal(second.targets, first.targets)


def _assert_rebuilt(roadmap: Roadmap, cache: Path, reference: DistanceTable, pattern: str) -> None:
    data_path, _ = _paths(roadmap, cache)
    with pytest.warns(RuntimeWarning, match=re.escape(str(data_path)) + r".*" + pattern):
        table = _build(roadmap, cache)
    assert not table.built_from_cache
    np.testing.assert_array_equal(table.rows(table.targets), reference.rows(reference.targets))
    # The entry was rewritten and is trusted again.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = _build(roadmap, cache)
    assert again.built_from_cache
    np.testing.assert_array_equal(again.rows(again.targets), reference.rows(reference.targets))


def test_distances__corrupted_data_bytes_are_detected_and_rebuilt(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    _build(small_map, cache)
    data_path, _ = _paths(small_map, cache)
    raw = bytearray(data_path.read_bytes())
    for offset in (200, len(raw) // 2, len(raw) - 5):  # past the 128-byte .npy header
        raw[offset] ^= 0xFF
    data_path.write_bytes(bytes(raw))
    _assert_rebuilt(small_map, cache, small_table, "checksum does not match")


def test_distances__truncated_data_file_is_detected_and_rebuilt(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    _build(small_map, cache)
    data_path, _ = _paths(small_map, cache)
    raw = data_path.read_bytes()
    data_path.write_bytes(raw[: len(raw) // 2])
    _assert_rebuilt(small_map, cache, small_table, "unusable")


def test_distances__empty_and_missing_data_file_are_detected(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    _build(small_map, cache)
    data_path, _ = _paths(small_map, cache)
    data_path.write_bytes(b"")
    _assert_rebuilt(small_map, cache, small_table, "unusable")
    data_path.unlink()
    _assert_rebuilt(small_map, cache, small_table, "unusable")


def test_distances__deleted_meta_is_detected_and_rebuilt(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    _build(small_map, cache)
    _, meta_path = _paths(small_map, cache)
    meta_path.unlink()
    _assert_rebuilt(small_map, cache, small_table, "unusable")


@pytest.mark.parametrize("garbage", ["{not json", "[1, 2, 3]", "", '{"key": 5}'])
def test_distances__garbled_meta_is_detected_and_rebuilt(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path, garbage: str
) -> None:
    cache = tmp_path / "cache"
    _build(small_map, cache)
    _, meta_path = _paths(small_map, cache)
    meta_path.write_text(garbage)
    _assert_rebuilt(small_map, cache, small_table, "unusable")


def test_distances__meta_with_another_key_is_detected_and_rebuilt(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    _build(small_map, cache)
    _, meta_path = _paths(small_map, cache)
    meta = json.loads(meta_path.read_text())
    meta["key"] = "0" * 64
    meta_path.write_text(json.dumps(meta))
    _assert_rebuilt(small_map, cache, small_table, "belongs to another map")


def test_distances__meta_with_another_shape_is_detected_and_rebuilt(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    _build(small_map, cache)
    _, meta_path = _paths(small_map, cache)
    meta = json.loads(meta_path.read_text())
    meta["shape"] = [meta["shape"][0] - 1, meta["shape"][1]]
    meta_path.write_text(json.dumps(meta))
    _assert_rebuilt(small_map, cache, small_table, "does not match")


def test_distances__data_of_another_shape_under_a_matching_meta_is_detected(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    _build(small_map, cache)
    data_path, _ = _paths(small_map, cache)
    np.save(data_path, np.zeros((3, 3), dtype=np.float32))
    _assert_rebuilt(small_map, cache, small_table, r"the data file holds float32 \(3, 3\)")


def test_distances__a_different_graph_never_reads_another_graphs_cache(
    small_map: Roadmap, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    _build(small_map, cache)
    # Same nodes, targets and edges, but every edge 2 m long: a different graph.
    longer = Roadmap.from_edges(
        small_map.xy,
        small_map.role,
        small_map.edge_sources,
        small_map.indices,
        small_map.length * 2.0,
        cell=small_map.cell,
    )
    assert longer.graph_hash != small_map.graph_hash
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = _build(longer, cache)
    assert not table.built_from_cache
    reference = dijkstra(longer.csr.T, directed=True, indices=table.targets[:5])
    np.testing.assert_allclose(table.rows(table.targets[:5]), reference)
    assert len(list(cache.glob("*.npy"))) == 2
    # A different target list of the same graph is another entry too.
    other = DistanceTable.build(small_map, small_map.station_nodes, cache_dir=cache)
    assert not other.built_from_cache
    assert len(list(cache.glob("*.npy"))) == 3
    # Sector labels do not change distances: a relabelled roadmap shares the entry.
    labels = np.where(small_map.role == NodeRole.STORAGE, 0, -1)
    relabelled = _build(small_map.with_sectors(labels), cache)
    assert relabelled.built_from_cache


def test_distances__cache_dir_false_writes_nothing(
    small_map: Roadmap, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("WAREHOUSE_ENV_CACHE", str(tmp_path / "env-cache"))
    DistanceTable.build(small_map, small_map.station_nodes, cache_dir=False)
    assert not (tmp_path / "env-cache").exists()


def test_distances__default_cache_dir_follows_the_environment(
    small_map: Roadmap, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("WAREHOUSE_ENV_CACHE", str(tmp_path / "env-cache"))
    assert default_cache_dir() == tmp_path / "env-cache" / "distances"
    table = DistanceTable.build(small_map, small_map.station_nodes)
    assert not table.built_from_cache
    assert len(list((tmp_path / "env-cache" / "distances").glob("dist-*.npy"))) == 1
    assert DistanceTable.build(small_map, small_map.station_nodes).built_from_cache


# ---------------------------------------------------------------------- lazy mode
def test_distances__lazy_table_gives_the_dense_values(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path
) -> None:
    budget_rows = 4
    lazy = DistanceTable.build(
        small_map,
        targets_of(small_map),
        cache_dir=tmp_path / "cache",
        max_dense_bytes=budget_rows * 4 * small_map.num_nodes,
    )
    assert lazy.is_lazy
    assert not (tmp_path / "cache").exists()  # lazy tables are never cached on disk
    rng = np.random.default_rng(3)
    origins = rng.integers(0, small_map.num_nodes, size=300)
    dests = rng.choice(small_table.targets, size=300)
    np.testing.assert_array_equal(lazy.between(origins, dests), small_table.between(origins, dests))
    some = small_table.targets[[0, 10, 100, 381]]
    np.testing.assert_array_equal(lazy.rows(some), small_table.rows(some))
    np.testing.assert_array_equal(
        lazy.matrix(origins[:20], some), small_table.matrix(origins[:20], some)
    )
    assert lazy.between(int(origins[0]), int(dests[0])) == small_table.between(
        int(origins[0]), int(dests[0])
    )
    for o, t in zip(origins[:5].tolist(), dests[:5].tolist(), strict=True):
        nodes, cum = lazy.path(o, t)
        dense_nodes, dense_cum = small_table.path(o, t)
        np.testing.assert_array_equal(nodes, dense_nodes)
        np.testing.assert_array_equal(cum, dense_cum)


def test_distances__lazy_lru_holds_at_most_the_budget_rows(small_map: Roadmap) -> None:
    budget_rows = 3
    lazy = DistanceTable.build(
        small_map,
        targets_of(small_map),
        cache_dir=False,
        max_dense_bytes=budget_rows * 4 * small_map.num_nodes,
    )
    rng = np.random.default_rng(4)
    for target in rng.choice(lazy.targets, size=60).tolist():
        lazy.rows([target])
        assert len(lazy._lazy) <= budget_rows
    for _ in range(10):
        lazy.between(
            rng.integers(0, small_map.num_nodes, size=(5, 1)), rng.choice(lazy.targets, size=2)
        )
        assert len(lazy._lazy) <= budget_rows
    # A query that needs more rows than the budget keeps them only until the next query.
    many = lazy.targets[:50]
    lazy.matrix(np.arange(10), many)
    lazy.rows([int(lazy.targets[-1])])
    assert len(lazy._lazy) <= budget_rows
    # The most recently used row stays.
    assert int(lazy.targets[-1]) in lazy._lazy


def test_distances__lazy_memory_stays_within_budget_after_a_big_query(small_map: Roadmap) -> None:
    budget_rows = 3
    row_bytes = 4 * small_map.num_nodes
    lazy = DistanceTable.build(
        small_map, targets_of(small_map), cache_dir=False, max_dense_bytes=budget_rows * row_bytes
    )
    lazy.rows([int(lazy.targets[0])])  # warm up the cached CSR views
    gc.collect()
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        lazy.between(np.zeros(200, dtype=np.int64), lazy.targets[:200])  # 200 rows at once
        lazy.rows([int(lazy.targets[300])])
        gc.collect()
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert len(lazy._lazy) <= budget_rows
    # Rows kept in the LRU must not pin the 200-row block they were computed in (~1 MB).
    assert held < budget_rows * row_bytes + 100_000


# ---------------------------------------------------------------------- compact tables
def _compact_budget(roadmap: Roadmap) -> int:
    """A budget that a float32 table of ``targets_of(roadmap)`` exceeds and a uint16 one fits."""
    return np.unique(targets_of(roadmap)).size * roadmap.num_nodes * 3


def test_distances__compact_table_reads_bit_for_bit_as_the_float_table(
    small_map: Roadmap, small_table: DistanceTable
) -> None:
    compact = DistanceTable.build(
        small_map,
        targets_of(small_map),
        cache_dir=False,
        max_dense_bytes=_compact_budget(small_map),
    )
    assert not compact.is_lazy and compact.unit == 1.0 and small_table.unit is None
    rng = np.random.default_rng(4)
    origins = rng.integers(0, small_map.num_nodes, size=300)
    dests = rng.choice(small_table.targets, size=300)
    for got, want in (
        (compact.between(origins, dests), small_table.between(origins, dests)),
        (compact.rows(dests[:7]), small_table.rows(dests[:7])),
        (compact.matrix(origins[:30], dests[:9]), small_table.matrix(origins[:30], dests[:9])),
    ):
        assert got.dtype == want.dtype
        np.testing.assert_array_equal(got, want)
    scalar = compact.between(int(origins[0]), int(dests[0]))
    assert np.ndim(scalar) == 0 and scalar == small_table.between(int(origins[0]), int(dests[0]))
    rows = compact.dense_rows(dests[:5])
    heads = origins[:15].reshape(5, 3)
    got = compact.from_rows(rows, heads)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(
        got, small_table.from_rows(small_table.dense_rows(dests[:5]), heads)
    )
    nodes, cum = compact.path(int(origins[1]), int(dests[1]))
    dense_nodes, dense_cum = small_table.path(int(origins[1]), int(dests[1]))
    np.testing.assert_array_equal(nodes, dense_nodes)
    np.testing.assert_array_equal(cum, dense_cum)


def test_distances__compact_table_keeps_no_path_as_inf(tmp_path: Path) -> None:
    # 0 <-> 1 -> 2: node 2 cannot get back to 0.
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    role = np.array([NodeRole.STATION, NodeRole.AISLE, NodeRole.STORAGE])
    roadmap = Roadmap.from_edges(xy, role, np.array([0, 1, 1]), np.array([1, 0, 2]), name="oneway")
    table = DistanceTable.build(roadmap, [0, 2], cache_dir=tmp_path, max_dense_bytes=12)
    assert table.unit == 1.0
    np.testing.assert_array_equal(table.rows([0, 2]), [[0.0, 1.0, np.inf], [2.0, 1.0, 0.0]])
    assert table.between(2, 0) == np.inf


def test_distances__compact_table_is_cached_as_uint16_and_checked(
    small_map: Roadmap, small_table: DistanceTable, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    budget = _compact_budget(small_map)
    first = _build(small_map, cache, max_dense_bytes=budget)
    targets = np.unique(targets_of(small_map)).astype(np.int64)
    data_path, meta_path = cache_paths(cache, cache_key(small_map, targets, "uint16"))
    assert json.loads(meta_path.read_text())["dtype"] == "uint16"
    assert not _paths(small_map, cache)[0].exists()  # not the float32 entry's name
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        second = _build(small_map, cache, max_dense_bytes=budget)
    assert second.built_from_cache and second.unit == 1.0 and not first.built_from_cache
    np.testing.assert_array_equal(
        second.rows(second.targets), small_table.rows(small_table.targets)
    )
    raw = bytearray(data_path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    data_path.write_bytes(bytes(raw))
    with pytest.warns(RuntimeWarning, match="checksum does not match"):
        third = _build(small_map, cache, max_dense_bytes=budget)
    assert not third.built_from_cache
    np.testing.assert_array_equal(third.rows(third.targets), small_table.rows(small_table.targets))


def test_distances__irregular_graph_too_large_for_float32_is_lazy(tmp_path: Path) -> None:
    roadmap = load_octile_map(SMALL_MAP, connectivity=8)  # sqrt(2) diagonals: no compact rows
    table = DistanceTable.build(
        roadmap, targets_of(roadmap), cache_dir=tmp_path, max_dense_bytes=_compact_budget(roadmap)
    )
    assert table.is_lazy and table.unit is None


def test_distances__matrix_has_one_memory_layout_dense_lazy_or_compact(
    small_map: Roadmap, small_table: DistanceTable
) -> None:
    """A sum over a matrix rounds by its memory layout: every storage form gives the same one,
    so an allocator's reductions (placement's p-median scores) do not depend on it."""
    lazy = DistanceTable.build(small_map, targets_of(small_map), cache_dir=False, max_dense_bytes=1)
    compact = DistanceTable.build(
        small_map,
        targets_of(small_map),
        cache_dir=False,
        max_dense_bytes=_compact_budget(small_map),
    )
    nodes = small_table.targets[:50]
    for table in (small_table, lazy, compact):
        block = table.matrix(nodes, nodes)
        assert block.flags.f_contiguous
        np.testing.assert_array_equal(
            block.sum(axis=1), small_table.matrix(nodes, nodes).sum(axis=1)
        )
    # Extra targets (pre-positioning nodes that are not table targets) keep that layout.
    aisle = np.setdiff1d(np.arange(small_map.num_nodes), small_table.targets)[:3]
    for table in (compact, lazy):
        table.add_targets(aisle)
        mixed = np.concatenate([nodes[:5], aisle])
        block = table.matrix(nodes, mixed)
        assert block.flags.f_contiguous
        np.testing.assert_array_equal(block, table.between(nodes[:, None], mixed[None, :]))


def test_distances__matrix_of_many_unsorted_origins_equals_between(
    small_map: Roadmap, small_table: DistanceTable
) -> None:
    """From 64 origins on, a dense matrix reads rows in node order: the same values, in the
    caller's order, duplicates included."""
    rng = np.random.default_rng(5)
    origins = rng.integers(0, small_map.num_nodes, size=300)
    origins[10] = origins[200]  # a duplicate
    dests = small_table.targets[rng.choice(small_table.num_targets, size=12, replace=False)]
    got = small_table.matrix(origins, dests)
    np.testing.assert_array_equal(got, small_table.between(origins[:, None], dests[None, :]))
    assert got.flags.f_contiguous and got.dtype == np.float64


def test_distances__warehouse_from_file_caps_the_table_memory() -> None:
    from warehouse_env.world.warehouse import Warehouse

    whole = Warehouse.from_file("warehouse_small", cache_dir=False)
    capped = Warehouse.from_file("warehouse_small", cache_dir=False, max_dense_bytes=1 << 16)
    assert not whole.distances.is_lazy and capped.distances.is_lazy
    nodes = whole.distances.targets[::9]
    np.testing.assert_array_equal(
        capped.distances.matrix(nodes, nodes), whole.distances.matrix(nodes, nodes)
    )


def test_node_distances__equal_the_distance_table_for_targets_and_others() -> None:
    warehouse = Warehouse.from_preset("small")
    anchors = sector_anchors(warehouse, 3).nodes  # (λ, 3)
    table = NodeDistances(warehouse.distances, anchors)
    rng = np.random.default_rng(0)
    robots = rng.integers(0, warehouse.roadmap.num_nodes, 40)
    others = warehouse.roadmap.storage_nodes[~np.isin(warehouse.roadmap.storage_nodes, anchors)]
    np.testing.assert_array_equal(
        table.matrix(robots, others[:7]), warehouse.distances.matrix(robots, others[:7])
    )
    assert table.matrix(robots, others[:0]).shape == (40, 0)
    assert not table.built  # reads of other nodes never build it (clairvoyant-km's pickups)
    repeated = np.concatenate([table.targets[::-1], table.targets[:3]])  # the env's may repeat
    for targets in (table.targets[::2], repeated, others[:7]):
        np.testing.assert_array_equal(
            table.matrix(robots, targets), warehouse.distances.matrix(robots, targets)
        )
    assert table.built
    assert table.block.shape == (warehouse.roadmap.num_nodes, np.unique(anchors).size)


def test_node_distances__reads_the_given_targets_in_their_order_with_repeats() -> None:
    warehouse = Warehouse.from_preset("small")
    centres = warehouse.sectors.centre
    given = np.concatenate([centres[::-1], centres[:2], [centres[0]]])  # unsorted, repeated
    table = NodeDistances(warehouse.distances, given)
    robots = np.random.default_rng(1).integers(0, warehouse.roadmap.num_nodes, 25)
    read = table.to_given_targets(robots)
    assert read.shape == (25, given.size) and table.targets.size < given.size
    np.testing.assert_array_equal(read, warehouse.distances.matrix(robots, given))
