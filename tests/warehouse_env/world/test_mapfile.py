"""Tests of the octile grid-map loader (warehouse_env.world.mapfile) on the real
League-of-Robot-Runners maps and on small broken maps written to tmp_path."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import MAPS_DIR
from warehouse_env.types import NodeRole
from warehouse_env.world.distances import DistanceTable
from warehouse_env.world.mapfile import MapFormatError, load_octile_map
from warehouse_env.world.roadmap import RoadmapError
from warehouse_env.world.warehouse import Warehouse

MAPS = MAPS_DIR
SMALL_MAP = MAPS / "warehouse_small.map"
LARGE_MAP = MAPS / "warehouse_large.map"
needs_maps = pytest.mark.skipif(not SMALL_MAP.exists(), reason=f"real maps not found in {MAPS}")

ROLE_OF_CHAR = {".": NodeRole.AISLE, "S": NodeRole.STORAGE, "E": NodeRole.STATION}


def read_grid(path: Path) -> list[str]:
    """The map rows, read without the package."""
    lines = path.read_text().splitlines()
    height = int(lines[1].split()[1])
    return lines[4 : 4 + height]


def write_map(tmp_path: Path, text: str, name: str = "bad.map") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def octile(rows: list[str], height: int | None = None, width: int | None = None) -> str:
    height = len(rows) if height is None else height
    width = len(rows[0]) if width is None else width
    return f"type octile\nheight {height}\nwidth {width}\nmap\n" + "\n".join(rows) + "\n"


# ---------------------------------------------------------------------- the real maps
@needs_maps
@pytest.mark.parametrize(
    ("path", "width", "height", "aisle", "stations", "storage"),
    [(SMALL_MAP, 57, 33, 895, 40, 342), (LARGE_MAP, 500, 140, 12_985, 352, 25_249)],
    ids=["small", "large"],
)
def test_mapfile__real_maps_load_with_readme_cell_counts(
    path: Path, width: int, height: int, aisle: int, stations: int, storage: int
) -> None:
    roadmap = load_octile_map(path)
    counts = roadmap.counts()
    assert counts["aisle"] == aisle
    assert counts["stations"] == stations
    assert counts["storage"] == storage
    assert counts["highway"] == 0
    assert counts["nodes"] == aisle + stations + storage
    assert counts["sectors"] == 0
    assert roadmap.name == path.stem
    assert roadmap.cell is not None
    assert roadmap.cell[:, 0].max() < height
    assert roadmap.cell[:, 1].max() < width
    rows = read_grid(path)
    assert len(rows) == height
    assert {len(row) for row in rows} == {width}


@needs_maps
def test_mapfile__node_count_of_real_maps() -> None:
    assert load_octile_map(SMALL_MAP).num_nodes == 1_277
    assert load_octile_map(LARGE_MAP).num_nodes == 38_586


@needs_maps
@pytest.mark.parametrize("path", [SMALL_MAP, LARGE_MAP], ids=["small", "large"])
def test_mapfile__node_coordinates_and_roles_match_cells(path: Path) -> None:
    roadmap = load_octile_map(path)
    rows = read_grid(path)
    cell = roadmap.cell
    np.testing.assert_array_equal(roadmap.xy, cell[:, ::-1].astype(float))
    chars = np.array([rows[r][c] for r, c in cell.tolist()])
    expected_role = np.array([ROLE_OF_CHAR[ch] for ch in chars.tolist()])
    np.testing.assert_array_equal(roadmap.role, expected_role)
    # Nodes are numbered row-major over the free cells.
    free_cells = [
        (r, c) for r, row in enumerate(rows) for c, ch in enumerate(row) if ch in ROLE_OF_CHAR
    ]
    np.testing.assert_array_equal(cell, np.array(free_cells))


@needs_maps
def test_mapfile__small_map_edge_count_equals_independent_grid_count() -> None:
    rows = read_grid(SMALL_MAP)
    free = {(r, c) for r, row in enumerate(rows) for c, ch in enumerate(row) if ch in ROLE_OF_CHAR}
    pairs = 0
    for r, c in free:
        pairs += (r, c + 1) in free
        pairs += (r + 1, c) in free
    roadmap = load_octile_map(SMALL_MAP)
    assert roadmap.num_edges == 2 * pairs == 4_208
    np.testing.assert_array_equal(roadmap.length, 1.0)
    # Every edge joins 4-neighbours and has its reverse.
    cell = roadmap.cell
    steps = np.abs(cell[roadmap.indices] - cell[roadmap.edge_sources]).sum(axis=1)
    np.testing.assert_array_equal(steps, 1)
    dense = roadmap.csr.toarray()
    np.testing.assert_array_equal(dense, dense.T)


@needs_maps
def test_mapfile__small_map_is_connected_and_cell_size_scales_it() -> None:
    roadmap = load_octile_map(SMALL_MAP, cell_size_m=1.5, name="lorr-small")
    roadmap.check_connectivity()
    assert roadmap.name == "lorr-small"
    np.testing.assert_allclose(roadmap.length, 1.5)
    np.testing.assert_allclose(roadmap.xy, roadmap.cell[:, ::-1] * 1.5)


# ---------------------------------------------------------------------- connectivity options
# 8-connectivity on
#     S . .
#     . . .
#     . @ E
# diagonals: (0,0)-(1,1), (0,1)-(1,2), (0,1)-(1,0), (0,2)-(1,1); (1,1)-(2,2) and (1,1)-(2,0) would
# cut the blocked corner (2,1).
DIAGONAL_ROWS = ["S..", "...", ".@E"]


def test_mapfile__four_connectivity_on_tiny_map(tmp_path: Path) -> None:
    roadmap = load_octile_map(write_map(tmp_path, octile(DIAGONAL_ROWS), "tiny.map"))
    assert roadmap.num_nodes == 8
    assert roadmap.num_edges == 18  # 9 neighbouring pairs, both directions
    table = DistanceTable.build(roadmap, roadmap.station_nodes, cache_dir=False)
    assert table.between(0, int(roadmap.station_nodes[0])) == pytest.approx(4.0)


def test_mapfile__eight_connectivity_adds_diagonals_without_cutting_corners(tmp_path: Path) -> None:
    roadmap = load_octile_map(
        write_map(tmp_path, octile(DIAGONAL_ROWS), "tiny.map"), connectivity=8
    )
    assert roadmap.num_edges == 18 + 8
    cell = roadmap.cell
    node = {tuple(rc): i for i, rc in enumerate(cell.tolist())}
    diagonal = roadmap.length > 1.0
    np.testing.assert_allclose(roadmap.length[diagonal], math.sqrt(2.0))
    got = {
        (tuple(cell[u]), tuple(cell[v]))
        for u, v in zip(
            roadmap.edge_sources[diagonal].tolist(), roadmap.indices[diagonal].tolist(), strict=True
        )
    }
    expected_pairs = [((0, 0), (1, 1)), ((0, 1), (1, 2)), ((0, 1), (1, 0)), ((0, 2), (1, 1))]
    expected = {p for a, b in expected_pairs for p in ((a, b), (b, a))}
    assert got == expected
    heads, _ = roadmap.out_edges(node[(1, 1)])
    assert node[(2, 2)] not in heads.tolist()
    assert node[(2, 0)] not in heads.tolist()
    table = DistanceTable.build(roadmap, roadmap.station_nodes, cache_dir=False)
    # Best route S -> E is one diagonal and two straight steps, not two diagonals (corner cut).
    assert table.between(0, node[(2, 2)]) == pytest.approx(2.0 + math.sqrt(2.0), rel=1e-6)


def test_mapfile__blocked_and_alternative_free_characters(tmp_path: Path) -> None:
    roadmap = load_octile_map(write_map(tmp_path, octile(["SG.E", "@TOW"]), "chars.map"))
    assert roadmap.num_nodes == 4
    np.testing.assert_array_equal(
        roadmap.role, [NodeRole.STORAGE, NodeRole.AISLE, NodeRole.AISLE, NodeRole.STATION]
    )


def test_mapfile__rejects_bad_options(tmp_path: Path) -> None:
    path = write_map(tmp_path, octile(["S.E"]), "ok.map")
    with pytest.raises(ValueError, match="connectivity must be 4 or 8; got 6"):
        load_octile_map(path, connectivity=6)
    with pytest.raises(ValueError, match="cell_size_m must be > 0; got 0"):
        load_octile_map(path, cell_size_m=0)


def test_mapfile__trailing_blank_lines_and_crlf_are_accepted(tmp_path: Path) -> None:
    text = octile(["S..", "..E"]).replace("\n", "\r\n") + "\r\n\r\n"
    roadmap = load_octile_map(write_map(tmp_path, text, "crlf.map"))
    assert roadmap.num_nodes == 6
    assert roadmap.num_edges == 14


# ---------------------------------------------------------------------- broken maps
HEADER = "type octile\nheight 3\nwidth 4\nmap\n"
GOOD_ROWS = "S..E\n....\n....\n"


@pytest.mark.parametrize(
    ("text", "line", "column", "pattern"),
    [
        (HEADER + "S..E\n.X.Y\n....\n", 6, 2, r"unknown cell character 'X'"),
        (HEADER + "S..E\n....\n...\n", 7, None, r"map row 2 has 3 cells; the header says width 4"),
        (
            HEADER + "S..E\n.....\n....\n",
            6,
            None,
            r"map row 1 has 5 cells; the header says width 4",
        ),
        (
            "tipe octile\nheight 3\nwidth 4\nmap\n" + GOOD_ROWS,
            1,
            None,
            r"expected 'type octile', found 'tipe octile'",
        ),
        (
            "octile\nheight 3\nwidth 4\nmap\n" + GOOD_ROWS,
            1,
            None,
            r"expected 'type octile', found 'octile'",
        ),
        (
            "type hex\nheight 3\nwidth 4\nmap\n" + GOOD_ROWS,
            1,
            None,
            r"map type 'hex' is not supported",
        ),
        (
            "type octile\nwidth 4\nmap\n" + GOOD_ROWS,
            3,
            None,
            r"expected 'height H' or 'width W', found 'map'",
        ),
        (
            "type octile\nheight three\nwidth 4\nmap\n" + GOOD_ROWS,
            2,
            None,
            r"height must be a positive integer, found 'three'",
        ),
        (
            "type octile\nheight 0\nwidth 4\nmap\n" + GOOD_ROWS,
            2,
            None,
            r"height must be a positive integer, found 0",
        ),
        (
            "type octile\nheight 3\nwidth 4x\nmap\n" + GOOD_ROWS,
            3,
            None,
            r"width must be a positive integer, found '4x'",
        ),
        (
            "type octile\nheight 3\nwide 4\nmap\n" + GOOD_ROWS,
            3,
            None,
            r"expected 'height H' or 'width W', found 'wide 4'",
        ),
        ("type octile\nheight 3\nheight 4\nmap\n" + GOOD_ROWS, 3, None, r"'height' is given twice"),
        (
            "type octile\nheight 3\nwidth 4\n" + GOOD_ROWS,
            4,
            None,
            r"expected the line 'map', found 'S\.\.E'",
        ),
        (
            "type octile\nheight 3\nwidth 4\n",
            4,
            None,
            r"expected the line 'map', found 'the end of the file'",
        ),
        ("type octile\nheight 3\n", 3, None, r"the header ends early"),
        (
            "type octile\nheight 4\nwidth 4\nmap\n" + GOOD_ROWS,
            8,
            None,
            r"the header says height 4 but only 3 map row\(s\) follow",
        ),
        (
            "type octile\nheight 2\nwidth 4\nmap\n" + GOOD_ROWS,
            7,
            None,
            r"the header says height 2 but 3 map rows follow",
        ),
        ("", 1, None, r"the file is empty"),
    ],
    ids=[
        "unknown-char",
        "ragged-short",
        "ragged-long",
        "wrong-first-line",
        "no-type-word",
        "unsupported-type",
        "missing-height",
        "garbled-height",
        "zero-height",
        "garbled-width",
        "misspelt-width",
        "height-twice",
        "missing-map-line",
        "header-only",
        "header-ends-early",
        "too-few-rows",
        "too-many-rows",
        "empty-file",
    ],
)
def test_mapfile__bad_map_names_file_line_and_column(
    tmp_path: Path, text: str, line: int, column: int | None, pattern: str
) -> None:
    path = write_map(tmp_path, text)
    with pytest.raises(MapFormatError, match=pattern) as info:
        load_octile_map(path)
    error = info.value
    assert error.path == path
    assert error.line == line
    assert error.column == column
    where = f"{path} line {line}" + (f", column {column}" if column is not None else "")
    assert str(error).startswith(where + ": ")
    assert isinstance(error, RoadmapError)


@pytest.mark.parametrize(
    ("rows", "pattern"),
    [
        (["@@@", "TTT"], r"the map has no free cell"),
        (["...", "..E"], r"the map has no storage \('S'\) cell"),
        (["S..", "..."], r"the map has no station \('E'\) cell"),
    ],
    ids=["no-free-cell", "no-storage", "no-station"],
)
def test_mapfile__map_without_free_storage_or_station_cells(
    tmp_path: Path, rows: list[str], pattern: str
) -> None:
    path = write_map(tmp_path, octile(rows))
    with pytest.raises(MapFormatError, match="^" + re.escape(f"{path}: ") + pattern) as info:
        load_octile_map(path)
    assert info.value.line is None
    assert info.value.column is None
    assert info.value.path == path


def test_mapfile__walled_off_station_is_named_with_line_and_column(tmp_path: Path) -> None:
    # The station at row 1, col 4 is boxed in by '@'.
    rows = ["S...@.", "...@E@", "....@.", "E....."]
    path = write_map(tmp_path, octile(rows), "walled.map")
    with pytest.raises(MapFormatError) as info:
        load_octile_map(path)
    error = info.value
    assert error.line == 6
    assert error.column == 5
    message = str(error)
    assert message.startswith(f"{path} line 6, column 5: 1 storage/station node(s) cannot reach")
    assert "(station, row 1 col 4)" in message
    assert message.count(str(path)) == 1
    assert error.nodes.size == 1
    # The node index is that of the free cell (1, 4) in row-major order.
    free_before = sum(ch != "@" for ch in rows[0]) + sum(ch != "@" for ch in rows[1][:4])
    assert error.nodes.tolist() == [free_before]


def test_mapfile__walled_off_storage_cells_are_all_listed(tmp_path: Path) -> None:
    rows = ["S@S.", "@@..", "S..E"]
    path = write_map(tmp_path, octile(rows), "stray.map")
    with pytest.raises(MapFormatError) as info:
        load_octile_map(path)
    assert (info.value.line, info.value.column) == (5, 1)
    assert info.value.nodes.tolist() == [0]


def test_mapfile__missing_file_and_binary_file(tmp_path: Path) -> None:
    missing = tmp_path / "absent.map"
    with pytest.raises(
        MapFormatError, match=re.escape(str(missing)) + ": cannot read the map"
    ) as info:
        load_octile_map(missing)
    assert info.value.path == missing
    binary = tmp_path / "binary.map"
    binary.write_bytes(b"\xff\xfe\x00\x80" * 16)
    with pytest.raises(MapFormatError, match=re.escape(str(binary)) + ": not a text file"):
        load_octile_map(binary)


def test_bundled_maps__ship_with_the_package_and_resolve_by_name(tmp_path: Path) -> None:
    from warehouse_env.world.mapfile import BUNDLED_MAPS_DIR, bundled_maps, resolve_map_path

    assert bundled_maps() == ("warehouse_large", "warehouse_small")
    small = BUNDLED_MAPS_DIR / "warehouse_small.map"
    assert resolve_map_path("warehouse_small") == small
    assert resolve_map_path("warehouse_small.map") == small
    own = tmp_path / "warehouse_small.map"  # a path the user gives wins over a bundled name
    own.write_text(small.read_text())
    assert resolve_map_path(own) == own
    assert resolve_map_path("no_such_map") == Path("no_such_map")  # the loader names it


def test_load_octile_map__missing_file_lists_the_bundled_maps() -> None:
    with pytest.raises(MapFormatError, match=r"no_such\.map.*bundled maps: warehouse_large, "):
        load_octile_map("no_such.map")


def test_warehouse_from_file__takes_a_bundled_map_name() -> None:
    warehouse = Warehouse.from_file("warehouse_small", sectors=4, cache_dir=False)
    assert warehouse.name == "warehouse_small" and warehouse.sectors.num_sectors == 4


def test_bundled_maps__load_by_name_from_an_installed_wheel(tmp_path: Path) -> None:
    """The maps are package data: a wheel built from this tree carries them, and its
    ``warehouse_env`` (not the source tree's) finds ``warehouse_small`` by name. The wheel is
    built with pip's build isolation (setuptools from the package index, as a fresh venv lacks
    the ``wheel`` package)."""
    import os
    import subprocess
    import sys
    import zipfile

    root = Path(__file__).resolve().parents[3]
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
         str(root), "-w", str(wheels)],
        check=True, cwd=tmp_path, capture_output=True,
    )  # fmt: skip
    (wheel,) = wheels.glob("warehouse_prescheduling-*.whl")
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(site)
    probe = (
        "import warehouse_env, warehouse_env.world.mapfile as m;"
        "from warehouse_env.world.warehouse import Warehouse;"
        "w = Warehouse.from_file('warehouse_small', sectors=4);"
        "print(warehouse_env.__file__); print(m.resolve_map_path('warehouse_large'));"
        "print(w.roadmap.num_nodes)"
    )
    env = {**os.environ, "PYTHONPATH": str(site), "WAREHOUSE_ENV_CACHE": str(tmp_path / "cache")}
    out = subprocess.run(
        [sys.executable, "-c", probe], check=True, cwd=tmp_path, env=env,
        capture_output=True, text=True,
    ).stdout.split()  # fmt: skip
    assert out[0].startswith(str(site)) and out[1].startswith(str(site))
    assert out[1].endswith("warehouse_large.map") and int(out[2]) > 0
