"""Tests of the CSR roadmap (warehouse_env.world.roadmap): construction, validation, connectivity,
JSON and the networkx view."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from warehouse_env.types import NodeRole
from warehouse_env.world.distances import DistanceTable
from warehouse_env.world.layouts import LayoutConfig, generate_layout
from warehouse_env.world.roadmap import Roadmap, RoadmapError
from warehouse_env.world.roadmap_json import JSON_FORMAT
from warehouse_env.world.sectors import partition_storage

A, S, T, H = NodeRole.AISLE, NodeRole.STORAGE, NodeRole.STATION, NodeRole.HIGHWAY

# A 3 m x 4 m rectangle:  0 (0,0) station, 1 (3,0) aisle, 2 (3,4) storage, 3 (0,4) aisle.
SQUARE_XY = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0], [0.0, 4.0]])
SQUARE_ROLE = np.array([T, A, S, A])
# Deliberately unsorted; sorted by (tail, head): 0-1, 1-0, 1-2, 2-1, 2-3, 3-0.
SQUARE_SRC = np.array([2, 0, 1, 3, 1, 2])
SQUARE_DST = np.array([1, 1, 2, 0, 0, 3])


def square(**kwargs: object) -> Roadmap:
    return Roadmap.from_edges(SQUARE_XY, SQUARE_ROLE, SQUARE_SRC, SQUARE_DST, **kwargs)  # type: ignore[arg-type]


def small_layout_roadmap() -> Roadmap:
    """A small directed layout (two one-way highway lanes), partitioned into 3 sectors."""
    layout = generate_layout(
        LayoutConfig(
            block_cols=3, block_rows=2, block_w=1, block_h=3, highway_lanes=2, stations_per_side=2
        ),
        name="tiny",
    )
    labels = partition_storage(layout.roadmap, 3, groups=layout.block_of)
    return layout.roadmap.with_sectors(labels)


# ---------------------------------------------------------------------- construction
def test_roadmap__builds_csr_arrays_sorted_by_tail_then_head() -> None:
    roadmap = square(name="square")
    np.testing.assert_array_equal(roadmap.indptr, [0, 1, 3, 5, 6])
    np.testing.assert_array_equal(roadmap.indices, [1, 0, 2, 1, 3, 0])
    np.testing.assert_array_equal(roadmap.edge_sources, [0, 1, 1, 2, 2, 3])
    assert roadmap.indptr.dtype == np.int64
    assert roadmap.indices.dtype == np.int32
    assert roadmap.role.dtype == np.int8
    assert roadmap.num_nodes == 4
    assert roadmap.num_edges == 6
    assert roadmap.name == "square"


def test_roadmap__edge_lengths_default_to_euclidean() -> None:
    roadmap = square()
    # 0->1: 3, 1->0: 3, 1->2: 4, 2->1: 4, 2->3: 3, 3->0: 4
    np.testing.assert_allclose(roadmap.length, [3.0, 3.0, 4.0, 4.0, 3.0, 4.0])
    heads, lengths = roadmap.out_edges(2)
    np.testing.assert_array_equal(heads, [1, 3])
    np.testing.assert_allclose(lengths, [4.0, 3.0])
    heads, lengths = roadmap.out_edges(0)
    np.testing.assert_array_equal(heads, [1])
    np.testing.assert_allclose(lengths, [3.0])


def test_roadmap__explicit_lengths_follow_their_edges_through_sorting() -> None:
    roadmap = square(length=np.array([21.0, 1.0, 12.0, 30.0, 10.0, 23.0]))
    # edge (2,1)=21, (0,1)=1, (1,2)=12, (3,0)=30, (1,0)=10, (2,3)=23
    np.testing.assert_allclose(roadmap.length, [1.0, 10.0, 12.0, 21.0, 23.0, 30.0])


def test_roadmap__counts_roles_edges_and_sectors() -> None:
    roadmap = square(sector=np.array([-1, -1, 0, -1]))
    assert roadmap.counts() == {
        "nodes": 4,
        "edges": 6,
        "sectors": 1,
        "stations": 1,
        "storage": 1,
        "aisle": 2,
        "highway": 0,
    }
    np.testing.assert_array_equal(roadmap.storage_nodes, [2])
    np.testing.assert_array_equal(roadmap.station_nodes, [0])
    np.testing.assert_array_equal(roadmap.sector_nodes(0), [2])


def test_roadmap__arrays_are_read_only() -> None:
    roadmap = square()
    for array in (roadmap.xy, roadmap.role, roadmap.indptr, roadmap.indices, roadmap.length):
        with pytest.raises(ValueError):
            array[0] = 0


def test_roadmap__csr_matrix_matches_edges() -> None:
    roadmap = square()
    dense = roadmap.csr.toarray()
    assert dense[2, 3] == 3.0
    assert dense[3, 2] == 0.0
    np.testing.assert_array_equal(roadmap.csr_reversed.toarray(), dense.T)


def test_roadmap__describe_node_names_role_and_cell_or_coordinates() -> None:
    assert square().describe_node(2) == "2 (storage, x=3 y=4)"
    cell = np.array([[0, 0], [0, 3], [4, 3], [4, 0]])
    assert square(cell=cell).describe_node(2) == "2 (storage, row 4 col 3)"


# ---------------------------------------------------------------------- malformed input
@pytest.mark.parametrize(
    ("xy", "pattern"),
    [
        (np.zeros((4, 3)), r"node coordinates must have shape \(num_nodes, 2\); got \(4, 3\)"),
        (np.zeros(8), r"node coordinates must have shape \(num_nodes, 2\); got \(8,\)"),
    ],
)
def test_roadmap__rejects_bad_xy_shape(xy: np.ndarray, pattern: str) -> None:
    with pytest.raises(RoadmapError, match=pattern):
        Roadmap.from_edges(xy, SQUARE_ROLE, SQUARE_SRC, SQUARE_DST)


def test_roadmap__rejects_non_finite_coordinates() -> None:
    xy = SQUARE_XY.copy()
    xy[3, 1] = np.nan
    with pytest.raises(RoadmapError, match=r"node coordinates at \(3, 1\) is not finite"):
        Roadmap.from_edges(xy, SQUARE_ROLE, SQUARE_SRC, SQUARE_DST)


def test_roadmap__rejects_empty_roadmap() -> None:
    with pytest.raises(RoadmapError, match="no nodes"):
        Roadmap.from_edges(np.zeros((0, 2)), np.zeros(0), np.zeros(0, int), np.zeros(0, int))


def test_roadmap__rejects_unknown_role() -> None:
    role = np.array([T, A, 9, A])
    with pytest.raises(
        RoadmapError, match=r"node 2 has role 9; expected one of \[0, 1, 2, 3\]"
    ) as info:
        Roadmap.from_edges(SQUARE_XY, role, SQUARE_SRC, SQUARE_DST)
    np.testing.assert_array_equal(info.value.nodes, [2])


def test_roadmap__rejects_role_of_wrong_length() -> None:
    with pytest.raises(RoadmapError, match=r"role has shape \(3,\); expected \(4,\)"):
        Roadmap.from_edges(SQUARE_XY, SQUARE_ROLE[:3], SQUARE_SRC, SQUARE_DST)


@pytest.mark.parametrize(
    ("src", "dst", "pattern"),
    [
        ([0, 1, 2], [1, 7, 3], r"edge 1 has target 7, not a node index \(0\.\.3\)"),
        ([0, -1, 2], [1, 2, 3], r"edge 1 has source -1, not a node index \(0\.\.3\)"),
        ([0, 1, 4], [1, 2, 3], r"edge 2 has source 4, not a node index"),
    ],
)
def test_roadmap__rejects_edge_end_out_of_range(
    src: list[int], dst: list[int], pattern: str
) -> None:
    with pytest.raises(RoadmapError, match=pattern):
        Roadmap.from_edges(SQUARE_XY, SQUARE_ROLE, np.array(src), np.array(dst))


def test_roadmap__rejects_non_integer_edge_ends() -> None:
    with pytest.raises(RoadmapError, match="edge targets must be integers; got dtype float64"):
        Roadmap.from_edges(SQUARE_XY, SQUARE_ROLE, np.array([0, 1]), np.array([1.0, 2.0]))


def test_roadmap__rejects_mismatched_edge_arrays() -> None:
    with pytest.raises(RoadmapError, match="must be 1-D of equal length"):
        Roadmap.from_edges(SQUARE_XY, SQUARE_ROLE, np.array([0, 1, 2]), np.array([1, 2]))


def test_roadmap__rejects_self_loop() -> None:
    with pytest.raises(RoadmapError, match="edge 2 is a self-loop at node 1"):
        Roadmap.from_edges(SQUARE_XY, SQUARE_ROLE, np.array([0, 1, 1]), np.array([1, 0, 1]))


@pytest.mark.parametrize(
    ("bad_length", "shown"), [(0.0, "0.0"), (-2.0, "-2.0"), (np.nan, "nan"), (np.inf, "inf")]
)
def test_roadmap__rejects_non_positive_or_non_finite_length(bad_length: float, shown: str) -> None:
    length = np.array([1.0, bad_length, 1.0])
    with pytest.raises(
        RoadmapError, match=rf"edge 1 \(1 -> 2\) has length {shown}; lengths must be finite and > 0"
    ):
        Roadmap.from_edges(SQUARE_XY, SQUARE_ROLE, np.array([0, 1, 2]), np.array([1, 2, 3]), length)


def test_roadmap__rejects_length_of_wrong_shape() -> None:
    with pytest.raises(RoadmapError, match=r"length has shape \(2,\); expected \(3,\)"):
        Roadmap.from_edges(
            SQUARE_XY, SQUARE_ROLE, np.array([0, 1, 2]), np.array([1, 2, 3]), np.ones(2)
        )


def test_roadmap__rejects_duplicate_edges() -> None:
    with pytest.raises(RoadmapError, match="the edge 2 -> 3 is listed more than once"):
        Roadmap.from_edges(SQUARE_XY, SQUARE_ROLE, np.array([2, 0, 2, 1]), np.array([3, 1, 3, 2]))


def test_roadmap__rejects_sector_label_on_non_storage_node() -> None:
    with pytest.raises(
        RoadmapError, match=r"node 1 \(aisle, x=3 y=0\) has sector 0 but only storage nodes"
    ) as info:
        square(sector=np.array([-1, 0, 0, -1]))
    np.testing.assert_array_equal(info.value.nodes, [1])


def test_roadmap__rejects_gaps_in_sector_labels() -> None:
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    role = np.array([T, S, S, S])
    src, dst = np.array([0, 1, 2]), np.array([1, 2, 3])
    with pytest.raises(
        RoadmapError, match=r"sector labels must be 0\.\.K-1 with no gaps; missing \[1\]"
    ):
        Roadmap.from_edges(xy, role, src, dst, sector=np.array([-1, 0, 2, 2]))
    with pytest.raises(RoadmapError, match=r"missing \[0, 1\]"):
        Roadmap.from_edges(xy, role, src, dst, sector=np.array([-1, 2, 2, 3]))


def test_roadmap__rejects_partly_labelled_storage() -> None:
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    with pytest.raises(RoadmapError, match=r"storage node 2 .* has no sector") as info:
        Roadmap.from_edges(
            xy,
            np.array([T, S, S]),
            np.array([0, 1]),
            np.array([1, 2]),
            sector=np.array([-1, 0, -1]),
        )
    np.testing.assert_array_equal(info.value.nodes, [2])


def test_roadmap__rejects_sector_below_minus_one() -> None:
    # Caught even when no node is in a sector yet (regression: -2 used to pass silently).
    with pytest.raises(RoadmapError, match="node 2 has sector -2"):
        square(sector=np.array([-1, -1, -2, -1]))


def test_roadmap__rejects_sector_array_of_wrong_shape() -> None:
    with pytest.raises(RoadmapError, match=r"sector has shape \(3,\); expected \(4,\)"):
        square(sector=np.array([-1, -1, 0]))


def test_roadmap__rejects_cell_array_of_wrong_shape() -> None:
    with pytest.raises(RoadmapError, match=r"cell has shape \(4, 3\); expected \(4, 2\)"):
        square(cell=np.zeros((4, 3)))


def test_roadmap__error_messages_start_with_the_source() -> None:
    with pytest.raises(RoadmapError, match=r"^my-file\.json: edge 2 is a self-loop"):
        Roadmap.from_edges(
            SQUARE_XY, SQUARE_ROLE, np.array([0, 1, 1]), np.array([1, 0, 1]), source="my-file.json"
        )


def test_roadmap__with_sectors_relabels_a_copy() -> None:
    roadmap = square()
    labelled = roadmap.with_sectors(np.array([-1, -1, 0, -1]))
    assert labelled.num_sectors == 1
    assert roadmap.num_sectors == 0
    assert labelled.indices is roadmap.indices
    assert labelled.graph_hash == roadmap.graph_hash
    assert labelled.content_hash != roadmap.content_hash
    with pytest.raises(RoadmapError, match="only storage nodes belong to sectors"):
        roadmap.with_sectors(np.array([0, -1, 0, -1]))
    with pytest.raises(RoadmapError, match=r"sector has shape \(2,\); expected \(4,\)"):
        roadmap.with_sectors(np.array([0, 0]))


# ---------------------------------------------------------------------- connectivity
def dead_end_roadmap() -> Roadmap:
    """0 station <-> 1 aisle <-> 2 storage; 1 -> 3 storage (one-way dead end); 4 station -> 1."""
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 1.0], [1.0, -1.0]])
    role = np.array([T, A, S, S, T])
    src = np.array([0, 1, 1, 2, 1, 4])
    dst = np.array([1, 0, 2, 1, 3, 1])
    return Roadmap.from_edges(xy, role, src, dst, source="dead-end")


def test_roadmap__check_connectivity_names_unreachable_storage_and_stations() -> None:
    roadmap = dead_end_roadmap()
    with pytest.raises(RoadmapError) as info:
        roadmap.check_connectivity()
    message = str(info.value)
    assert message.startswith("dead-end: 2 storage/station node(s) cannot reach or be reached")
    assert "3 (storage, x=1 y=1)" in message
    assert "4 (station, x=1 y=-1)" in message
    assert "0 (station" not in message
    np.testing.assert_array_equal(info.value.nodes, [3, 4])
    np.testing.assert_array_equal(np.flatnonzero(roadmap.core_mask), [0, 1, 2])


def test_roadmap__check_connectivity_passes_when_only_aisles_are_stray() -> None:
    # Node 3 (aisle) is reached by nobody, but it is neither storage nor station.
    square().check_connectivity()


def test_roadmap__check_connectivity_lists_ten_and_counts_the_rest() -> None:
    n = 14
    xy = np.stack([np.arange(n, dtype=float), np.zeros(n)], axis=1)
    role = np.array([T, S] + [S] * (n - 2))
    # 0 <-> 1 is the core; 2..13 are isolated storage nodes, each with a one-way edge in.
    src = np.array([0, 1] + [1] * (n - 2))
    dst = np.array([1, 0, *list(range(2, n))])
    roadmap = Roadmap.from_edges(xy, role, src, dst)
    with pytest.raises(RoadmapError, match=r"12 storage/station node\(s\).* and 2 more$") as info:
        roadmap.check_connectivity()
    np.testing.assert_array_equal(info.value.nodes, np.arange(2, n))


def test_roadmap__check_connectivity_requires_storage() -> None:
    xy = np.array([[0.0, 0.0], [1.0, 0.0]])
    roadmap = Roadmap.from_edges(xy, np.array([T, A]), np.array([0, 1]), np.array([1, 0]))
    with pytest.raises(RoadmapError, match="has no storage node"):
        roadmap.check_connectivity()


def test_roadmap__check_connectivity_requires_a_station() -> None:
    xy = np.array([[0.0, 0.0], [1.0, 0.0]])
    roadmap = Roadmap.from_edges(xy, np.array([S, A]), np.array([0, 1]), np.array([1, 0]))
    with pytest.raises(RoadmapError, match="has no station"):
        roadmap.check_connectivity()


def test_roadmap__strong_components_split_one_way_parts() -> None:
    labels = dead_end_roadmap().strong_components
    assert labels[0] == labels[1] == labels[2]
    assert len({labels[0], labels[3], labels[4]}) == 3


# ---------------------------------------------------------------------- JSON
def test_roadmap__json_round_trip_is_exact(tmp_path: Path) -> None:
    roadmap = small_layout_roadmap()
    path = tmp_path / "tiny.json"
    roadmap.save_json(path)
    loaded = Roadmap.load_json(path)
    for field in ("xy", "role", "indptr", "indices", "length", "sector", "cell"):
        original, back = getattr(roadmap, field), getattr(loaded, field)
        np.testing.assert_array_equal(back, original, err_msg=field)
        assert back.dtype == original.dtype, field
    assert loaded.graph_hash == roadmap.graph_hash
    assert loaded.content_hash == roadmap.content_hash
    assert loaded.name == "tiny"
    assert loaded.num_sectors == 3
    assert loaded.source == str(path)
    assert loaded.counts() == roadmap.counts()


def test_roadmap__json_round_trip_keeps_irrational_lengths_exact(tmp_path: Path) -> None:
    xy = np.array([[0.0, 0.0], [1.0, 1.0], [math.pi, 0.1]])
    roadmap = Roadmap.from_edges(xy, np.array([T, S, A]), np.array([0, 1, 2]), np.array([1, 2, 0]))
    path = tmp_path / "irr.json"
    roadmap.save_json(path)
    loaded = Roadmap.load_json(path)
    np.testing.assert_array_equal(loaded.length, roadmap.length)
    np.testing.assert_array_equal(loaded.xy, roadmap.xy)
    assert loaded.cell is None
    assert loaded.content_hash == roadmap.content_hash


def test_roadmap__json_without_lengths_or_sectors_uses_defaults(tmp_path: Path) -> None:
    data = {
        "format": JSON_FORMAT,
        "version": 1,
        "nodes": {"x": [0, 3, 3], "y": [0, 0, 4], "role": ["station", "aisle", "storage"]},
        "edges": {"source": [0, 1, 1, 2], "target": [1, 0, 2, 1]},
    }
    path = tmp_path / "hand-written.json"
    path.write_text(json.dumps(data))
    loaded = Roadmap.load_json(path)
    np.testing.assert_allclose(loaded.length, [3.0, 3.0, 4.0, 4.0])
    np.testing.assert_array_equal(loaded.sector, [-1, -1, -1])
    assert loaded.name == "hand-written"
    loaded.check_connectivity()


def _valid_json() -> dict:
    return square(sector=np.array([-1, -1, 0, -1])).to_json_dict()


def _corrupt(data: dict, change: str) -> object:
    if change == "format":
        data["format"] = "networkx"
    elif change == "version":
        data["version"] = 2
    elif change == "no-edges":
        del data["edges"]
    elif change == "no-nodes":
        data["nodes"] = [1, 2]
    elif change == "role":
        data["nodes"]["role"][1] = "shelf"
    elif change == "target":
        data["edges"]["target"][2] = 1.5
    elif change == "bool-source":
        data["edges"]["source"][0] = True
    elif change == "no-x":
        del data["nodes"]["x"]
    elif change == "short-y":
        data["nodes"]["y"] = data["nodes"]["y"][:3]
    elif change == "short-target":
        data["edges"]["target"] = data["edges"]["target"][:2]
    elif change == "string-length":
        data["edges"]["length"][0] = "3"
    elif change == "top-level-list":
        return [data]
    elif change == "self-loop":
        data["edges"]["target"][0] = data["edges"]["source"][0]
    return data


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ("format", r"'format' is 'networkx'; expected 'warehouse_env\.roadmap'"),
        ("version", r"'version' is 2; this package reads 1"),
        ("no-edges", r"missing object 'edges'"),
        ("no-nodes", r"missing object 'nodes'"),
        (
            "role",
            r"nodes\.role\[1\] is 'shelf'; "
            r"expected one of \['aisle', 'highway', 'station', 'storage'\]",
        ),
        ("target", r"edges\.target\[2\] is 1\.5; expected a int"),
        ("bool-source", r"edges\.source\[0\] is True; expected a int"),
        ("no-x", r"missing list nodes\.x"),
        ("short-y", r"nodes\.y has 3 entries; nodes\.x has 4"),
        ("short-target", r"edges\.target has 2 entries; expected 6"),
        ("string-length", r"edges\.length\[0\] is '3'; expected a float"),
        ("top-level-list", r"the top level must be an object"),
        ("self-loop", r"edge 0 is a self-loop at node 0"),
    ],
)
def test_roadmap__malformed_json_names_file_and_field(
    tmp_path: Path, change: str, pattern: str
) -> None:
    path = tmp_path / f"bad-{change}.json"
    path.write_text(json.dumps(_corrupt(_valid_json(), change)))
    with pytest.raises(RoadmapError, match="^" + re.escape(str(path)) + ": " + ".*" + pattern):
        Roadmap.load_json(path)


def test_roadmap__not_json_names_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "garbage.json"
    path.write_text('{"format": "warehouse_env.world.roadmap",\n  oops}')
    with pytest.raises(RoadmapError, match=re.escape(str(path)) + r": not valid JSON \(line 2\)"):
        Roadmap.load_json(path)


def test_roadmap__missing_json_file_names_it(tmp_path: Path) -> None:
    path = tmp_path / "absent.json"
    with pytest.raises(RoadmapError, match=re.escape(str(path)) + ": cannot read roadmap JSON"):
        Roadmap.load_json(path)


# ---------------------------------------------------------------------- networkx
def test_roadmap__to_networkx_has_same_nodes_edges_and_lengths() -> None:
    roadmap = square(sector=np.array([-1, -1, 0, -1]), name="square")
    graph = roadmap.to_networkx()
    assert isinstance(graph, nx.DiGraph)
    assert graph.graph["name"] == "square"
    assert sorted(graph.nodes) == [0, 1, 2, 3]
    assert graph.number_of_edges() == 6
    expected = {(0, 1): 3.0, (1, 0): 3.0, (1, 2): 4.0, (2, 1): 4.0, (2, 3): 3.0, (3, 0): 4.0}
    assert {(u, v): d["length"] for u, v, d in graph.edges(data=True)} == expected
    assert graph.nodes[2] == {"x": 3.0, "y": 4.0, "role": "storage", "sector": 0}
    assert graph.nodes[0]["role"] == "station"


def test_roadmap__networkx_shortest_paths_equal_distance_table() -> None:
    roadmap = small_layout_roadmap()
    graph = roadmap.to_networkx()
    assert graph.number_of_nodes() == roadmap.num_nodes
    assert graph.number_of_edges() == roadmap.num_edges
    for u, v in zip(roadmap.edge_sources.tolist(), roadmap.indices.tolist(), strict=True):
        assert graph.has_edge(u, v)
    targets = np.concatenate([roadmap.station_nodes, roadmap.storage_nodes[::7]])
    table = DistanceTable.build(roadmap, targets, cache_dir=False)
    for target in table.targets.tolist():
        # Distances *to* target: single-source on the reversed graph.
        reference = nx.single_source_dijkstra_path_length(
            graph.reverse(copy=False), target, weight="length"
        )
        row = table.rows([target])[0]
        assert set(reference) == set(np.flatnonzero(np.isfinite(row)).tolist())
        nodes = np.array(sorted(reference))
        np.testing.assert_allclose(row[nodes], [reference[n] for n in nodes.tolist()], rtol=1e-6)
