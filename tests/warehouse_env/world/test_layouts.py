"""Tests of the parametric layouts and the Table I presets (warehouse_env.world.layouts)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from warehouse_env.types import NodeRole
from warehouse_env.world.layouts import (
    PRESETS,
    GeneratedLayout,
    LayoutConfig,
    generate_layout,
    preset,
)
from warehouse_env.world.roadmap import Roadmap
from warehouse_env.world.warehouse import Warehouse

PAPER_TABLE_I = {
    "small": (2_745, 9_129, 6),
    "middle": (5_862, 23_553, 19),
    "large": (10_155, 34_616, 29),
}
TINY = LayoutConfig(
    block_cols=2,
    block_rows=1,
    block_w=1,
    block_h=2,
    aisle_w=1,
    cross_w=1,
    margin=1,
    highway_lanes=1,
    stations_per_side=1,
)


@pytest.fixture(scope="module")
def layouts() -> dict[str, GeneratedLayout]:
    return {name: generate_layout(spec.layout, name=name) for name, spec in PRESETS.items()}


@pytest.fixture(scope="module")
def warehouses(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Warehouse]:
    """Each preset's warehouse, built once for the module (middle and large take ~1-3 s each)."""
    cache = tmp_path_factory.mktemp("layout-cache")
    return {name: Warehouse.from_preset(name, cache_dir=cache) for name in PRESETS}


def lane_of(roadmap: Roadmap) -> np.ndarray:
    """Lane index of each highway node (ring k is k cells in from the grid's side), -1 elsewhere."""
    cell = roadmap.cell
    height, width = cell[:, 0].max() + 1, cell[:, 1].max() + 1
    r, c = cell[:, 0], cell[:, 1]
    ring = np.minimum.reduce([r - 1, height - 2 - r, c, width - 1 - c])
    return np.where(roadmap.role == NodeRole.HIGHWAY, ring, -1)


# ---------------------------------------------------------------------- presets vs. Table I
def test_layouts__presets_carry_table_i_numbers() -> None:
    assert set(PRESETS) == {"small", "middle", "large"}
    for name, (nodes, edges, sectors) in PAPER_TABLE_I.items():
        spec = PRESETS[name]
        assert (spec.paper_nodes, spec.paper_edges, spec.sectors) == (nodes, edges, sectors)
        assert spec.name == name
    assert (PRESETS["small"].robots, PRESETS["small"].tasks) == (30, 6_398)
    assert (PRESETS["middle"].robots, PRESETS["middle"].tasks) == (20, 3_601)
    assert (PRESETS["large"].robots, PRESETS["large"].tasks) == (50, 12_793)


@pytest.mark.parametrize("name", list(PRESETS))
def test_layouts__preset_node_and_edge_counts_within_5_percent_of_table_i(
    layouts: dict[str, GeneratedLayout], name: str
) -> None:
    counts = layouts[name].roadmap.counts()
    spec = PRESETS[name]
    assert abs(counts["nodes"] / spec.paper_nodes - 1) <= 0.05, counts
    assert abs(counts["edges"] / spec.paper_edges - 1) <= 0.05, counts


def test_layouts__preset_counts_are_the_measured_ones(layouts: dict[str, GeneratedLayout]) -> None:
    # Measured when the presets were calibrated; a change here changes every benchmark number.
    got = {name: (lay.roadmap.num_nodes, lay.roadmap.num_edges) for name, lay in layouts.items()}
    assert got == {"small": (2_705, 9_248), "middle": (5_792, 23_644), "large": (10_212, 34_828)}


@pytest.mark.parametrize("name", list(PRESETS))
def test_layouts__preset_warehouse_has_table_i_sector_count(
    warehouses: dict[str, Warehouse], name: str
) -> None:
    warehouse = warehouses[name]
    expected = PAPER_TABLE_I[name][2]
    assert warehouse.roadmap.num_sectors == expected
    assert warehouse.sectors.num_sectors == expected
    assert warehouse.name == name
    sizes = np.bincount(warehouse.roadmap.sector[warehouse.roadmap.storage_nodes])
    assert sizes.size == expected
    assert sizes.min() > 0


def test_layouts__preset_warehouse_table_covers_storage_and_stations(
    warehouses: dict[str, Warehouse],
) -> None:
    table = warehouses["small"].distances
    assert not table.is_lazy
    roadmap = warehouses["small"].roadmap
    np.testing.assert_array_equal(
        np.isin(np.concatenate([roadmap.storage_nodes, roadmap.station_nodes]), table.targets), True
    )


# ---------------------------------------------------------------------- structure
@pytest.mark.parametrize("name", ["small", "large"])
def test_layouts__highway_lanes_are_one_way_loops(
    layouts: dict[str, GeneratedLayout], name: str
) -> None:
    roadmap = layouts[name].roadmap
    lanes = lane_of(roadmap)
    src, dst = roadmap.edge_sources, roadmap.indices
    along = (lanes[src] >= 0) & (lanes[src] == lanes[dst])
    assert along.any()
    edge_set = set(zip(src.tolist(), dst.tolist(), strict=True))
    reversed_present = [
        (v, u) in edge_set for u, v in zip(src[along].tolist(), dst[along].tolist(), strict=True)
    ]
    assert not any(reversed_present)
    # Each highway node has exactly one successor and one predecessor on its own lane.
    highway = np.flatnonzero(lanes >= 0)
    np.testing.assert_array_equal(np.bincount(src[along], minlength=roadmap.num_nodes)[highway], 1)
    np.testing.assert_array_equal(np.bincount(dst[along], minlength=roadmap.num_nodes)[highway], 1)
    assert set(np.unique(lanes[highway]).tolist()) == set(range(PRESETS[name].layout.highway_lanes))


def test_layouts__outer_lane_counter_clockwise_next_lane_clockwise(
    layouts: dict[str, GeneratedLayout],
) -> None:
    roadmap = layouts["small"].roadmap
    lanes = lane_of(roadmap)
    cell = roadmap.cell
    src, dst = roadmap.edge_sources, roadmap.indices
    along = (lanes[src] >= 0) & (lanes[src] == lanes[dst])
    for lane, direction in ((0, 1), (1, -1)):
        # On the left side of ring `lane` (column == lane, away from the corners) rows go
        # down (+1) on the counter-clockwise lane and up (-1) on the clockwise one.
        left = along & (lanes[src] == lane) & (cell[src, 1] == lane) & (cell[dst, 1] == lane)
        assert left.sum() > 10
        np.testing.assert_array_equal(cell[dst[left], 0] - cell[src[left], 0], direction)


@pytest.mark.parametrize("name", list(PRESETS))
def test_layouts__stations_attach_to_the_outer_lane_both_ways(
    layouts: dict[str, GeneratedLayout], name: str
) -> None:
    roadmap = layouts[name].roadmap
    spec = PRESETS[name]
    stations = roadmap.station_nodes
    assert stations.size == 2 * spec.layout.stations_per_side
    height = roadmap.cell[:, 0].max() + 1
    assert set(roadmap.cell[stations, 0].tolist()) == {0, height - 1}
    lanes = lane_of(roadmap)
    dense_out = roadmap.csr
    for station in stations.tolist():
        heads, lengths = roadmap.out_edges(station)
        assert heads.size == 1
        assert lanes[heads[0]] == 0
        np.testing.assert_allclose(lengths, spec.layout.cell_size_m)
        assert dense_out[heads[0], station] > 0  # and back
        tails = roadmap.edge_sources[roadmap.indices == station]
        assert tails.tolist() == heads.tolist()


def test_layouts__stations_attach_to_the_margin_without_a_loop() -> None:
    roadmap = generate_layout(replace(TINY, highway_lanes=0)).roadmap
    assert roadmap.counts()["highway"] == 0
    for station in roadmap.station_nodes.tolist():
        heads, _ = roadmap.out_edges(station)
        assert roadmap.role[heads].tolist() == [NodeRole.AISLE]


def test_layouts__tiny_layout_has_the_hand_counted_nodes() -> None:
    layout = generate_layout(TINY, name="tiny")
    # interior 5 x 4 (4 storage), a 7 x 6 highway ring (22 cells) and 2 stations
    assert layout.roadmap.counts() == {
        "nodes": 44,
        "edges": layout.roadmap.num_edges,
        "sectors": 0,
        "stations": 2,
        "storage": 4,
        "aisle": 16,
        "highway": 22,
    }
    np.testing.assert_array_equal(layout.block_origin, [[3, 2], [3, 4]])
    storage = layout.roadmap.storage_nodes
    np.testing.assert_array_equal(layout.block_of[storage], [0, 1, 0, 1])
    np.testing.assert_array_equal(layout.block_of[layout.roadmap.role != NodeRole.STORAGE], -1)


def test_layouts__aisle_access_never_drives_through_shelves(
    layouts: dict[str, GeneratedLayout],
) -> None:
    roadmap = layouts["small"].roadmap
    src, dst = roadmap.edge_sources, roadmap.indices
    touches_storage = (roadmap.role[src] == NodeRole.STORAGE) | (
        roadmap.role[dst] == NodeRole.STORAGE
    )
    other = np.where(roadmap.role[src] == NodeRole.STORAGE, roadmap.role[dst], roadmap.role[src])
    np.testing.assert_array_equal(other[touches_storage], NodeRole.AISLE)


def test_layouts__through_access_and_diagonal_aisles_on_middle(
    layouts: dict[str, GeneratedLayout],
) -> None:
    roadmap = layouts["middle"].roadmap
    src, dst = roadmap.edge_sources, roadmap.indices
    storage_pair = (roadmap.role[src] == NodeRole.STORAGE) & (roadmap.role[dst] == NodeRole.STORAGE)
    assert storage_pair.sum() > 0
    diagonal = np.abs(roadmap.cell[src] - roadmap.cell[dst]).sum(axis=1) == 2
    assert diagonal.sum() > 0
    np.testing.assert_allclose(roadmap.length[diagonal], math.sqrt(2.0))
    np.testing.assert_array_equal(roadmap.role[src[diagonal]], NodeRole.AISLE)
    np.testing.assert_array_equal(roadmap.role[dst[diagonal]], NodeRole.AISLE)
    np.testing.assert_allclose(roadmap.length[~diagonal], 1.0)


def test_layouts__edges_join_grid_neighbours_with_cell_size_lengths() -> None:
    roadmap = generate_layout(replace(TINY, cell_size_m=2.5)).roadmap
    steps = np.abs(roadmap.cell[roadmap.indices] - roadmap.cell[roadmap.edge_sources]).sum(axis=1)
    np.testing.assert_array_equal(steps, 1)
    np.testing.assert_allclose(roadmap.length, 2.5)
    np.testing.assert_allclose(roadmap.xy, roadmap.cell[:, ::-1] * 2.5)


@pytest.mark.parametrize("name", list(PRESETS))
def test_layouts__presets_are_strongly_connected_on_storage_and_stations(
    layouts: dict[str, GeneratedLayout], name: str
) -> None:
    roadmap = layouts[name].roadmap
    roadmap.check_connectivity()
    assert roadmap.core_mask.all()


def test_layouts__blocks_hold_block_w_by_block_h_storage_cells(
    layouts: dict[str, GeneratedLayout],
) -> None:
    for name, layout in layouts.items():
        cfg = PRESETS[name].layout
        storage = layout.roadmap.storage_nodes
        sizes = np.bincount(layout.block_of[storage])
        assert sizes.size == cfg.num_blocks
        np.testing.assert_array_equal(sizes, cfg.block_w * cfg.block_h)
        assert layout.block_origin.shape == (cfg.num_blocks, 2)


def test_layouts__generation_is_deterministic() -> None:
    cfg = PRESETS["small"].layout
    first, second = generate_layout(cfg, name="a"), generate_layout(cfg, name="a")
    assert first.roadmap.content_hash == second.roadmap.content_hash
    assert first.roadmap.graph_hash == second.roadmap.graph_hash
    np.testing.assert_array_equal(first.roadmap.cell, second.roadmap.cell)
    np.testing.assert_array_equal(first.block_of, second.block_of)


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("changes", "pattern"),
    [
        ({"block_cols": 0}, r"LayoutConfig\.block_cols must be >= 1; got 0"),
        ({"block_h": -1}, r"LayoutConfig\.block_h must be >= 1; got -1"),
        ({"aisle_w": 0}, r"LayoutConfig\.aisle_w must be >= 1"),
        ({"cross_w": 0}, r"LayoutConfig\.cross_w must be >= 1"),
        ({"margin": 0}, r"LayoutConfig\.margin must be >= 1; got 0"),
        ({"highway_lanes": -1}, r"LayoutConfig\.highway_lanes must be >= 0; got -1"),
        ({"stations_per_side": 0}, r"LayoutConfig\.stations_per_side must be >= 1; got 0"),
        (
            {"storage_access": "drive"},
            r"LayoutConfig\.storage_access must be 'aisle' or 'through'; got 'drive'",
        ),
        (
            {"block_w": 3},
            r"block_w > 2 with storage_access='aisle' leaves inner shelf cells unreachable",
        ),
        ({"cell_size_m": 0.0}, r"LayoutConfig\.cell_size_m must be > 0; got 0\.0"),
        ({"cell_size_m": float("nan")}, r"LayoutConfig\.cell_size_m must be > 0; got nan"),
    ],
)
def test_layouts__layout_config_validation_errors(changes: dict[str, object], pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        LayoutConfig(**changes)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=pattern):
        replace(TINY, **changes)


def test_layouts__wide_shelves_allowed_when_driving_through() -> None:
    cfg = LayoutConfig(block_w=3, storage_access="through")
    assert generate_layout(cfg).roadmap.counts()["storage"] == cfg.num_blocks * 3 * cfg.block_h


def test_layouts__too_many_stations_do_not_fit() -> None:
    with pytest.raises(ValueError, match="30 stations per side do not fit a layout 7 cells wide"):
        generate_layout(replace(TINY, stations_per_side=30))


def test_layouts__preset_lookup_and_unknown_name_lists_the_known_ones() -> None:
    assert preset("middle") is PRESETS["middle"]
    with pytest.raises(
        ValueError, match=r"unknown preset 'huge'; known presets: small, middle, large"
    ):
        preset("huge")
    with pytest.raises(ValueError, match="known presets: small, middle, large"):
        Warehouse.from_preset("Small", cache_dir=False)


def test_layouts__from_preset_reuses_its_distance_cache(tmp_path: Path) -> None:
    warehouse = Warehouse.from_preset("small", cache_dir=tmp_path / "cache")
    assert len(list((tmp_path / "cache").glob("*.npy"))) == 1
    again = Warehouse.from_preset("small", cache_dir=tmp_path / "cache")
    assert again.distances.built_from_cache
    assert again.roadmap.content_hash == warehouse.roadmap.content_hash
