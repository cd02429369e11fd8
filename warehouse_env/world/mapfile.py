"""Loader for grid maps in the MovingAI / League-of-Robot-Runners octile format.

The format::

    type octile
    height H
    width W
    map
    <H rows of W characters>

Cells: ``.`` and ``G`` are free aisle cells; ``S`` (service) cells are free storage cells, the
pickup locations; ``E`` (emitter / endpoint) cells are free station cells, the drop-offs; ``@``,
``T``, ``O`` and ``W`` are blocked. Every free cell becomes a roadmap node at
``(x, y) = (col, row) * cell_size_m`` (y grows downwards, as the rows are read). Neighbouring free
cells are joined in both directions: 4-connected by default (robots on a warehouse grid, as in the
League of Robot Runners), or 8-connected with diagonals of length sqrt(2) that never cut a
blocked corner.

Errors name the file, the line (1-based, as an editor shows it) and, for a cell, the column.

Two real maps ship with the package (``warehouse_env/world/maps/``, from the League of Robot Runners
2024 start kit): :func:`resolve_map_path` finds them by name (``"warehouse_small"``,
``"warehouse_large"``) wherever a map file is asked for.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from warehouse_env.types import NodeRole
from warehouse_env.world.roadmap import Roadmap, RoadmapError

FREE_ROLES = {
    ".": NodeRole.AISLE,
    "G": NodeRole.AISLE,
    "S": NodeRole.STORAGE,
    "E": NodeRole.STATION,
}
BLOCKED = frozenset("@TOW")
HEADER_LINES = 4
BUNDLED_MAPS_DIR = Path(__file__).resolve().parent / "maps"


def bundled_maps() -> tuple[str, ...]:
    """Names of the maps shipped with the package, e.g. ``("warehouse_large", ...)``."""
    return tuple(sorted(p.stem for p in BUNDLED_MAPS_DIR.glob("*.map")))


def resolve_map_path(path_or_name: str | Path) -> Path:
    """An existing file as given, else the bundled map of that name (with or without ``.map``).

    A name that is neither comes back unchanged, so the loader's error names what was asked for
    (and :class:`MapFormatError` lists the bundled names).
    """
    path = Path(path_or_name)
    if path.exists() or path.parent != Path("."):
        return path
    bundled = BUNDLED_MAPS_DIR / (path.name if path.suffix == ".map" else f"{path.name}.map")
    return bundled if bundled.is_file() else path


class MapFormatError(RoadmapError):
    """A grid map file that cannot be read.

    Attributes:
        path: The file.
        line: 1-based line number in the file, or None when the problem is not on one line.
        column: 1-based column of the offending cell, or None.
    """

    def __init__(
        self,
        path: str | Path,
        message: str,
        line: int | None = None,
        column: int | None = None,
        nodes: np.ndarray | None = None,
    ) -> None:
        where = str(path)
        if line is not None:
            where += f" line {line}"
            if column is not None:
                where += f", column {column}"
        super().__init__(f"{where}: {message}", nodes)
        self.path = Path(path)
        self.line = line
        self.column = column


def load_octile_map(
    path: str | Path, *, cell_size_m: float = 1.0, connectivity: int = 4, name: str | None = None
) -> Roadmap:
    """Reads an octile ``.map`` file into a (not yet partitioned) :class:`Roadmap`.

    Args:
        path: The ``.map`` file.
        cell_size_m: Side of a grid cell in metres.
        connectivity: 4 (default) or 8 (diagonal moves, no corner cutting).
        name: Roadmap name; the file stem when None.

    Raises:
        MapFormatError: For a missing or wrong header, ragged rows, an unknown character, no free
            cell, no storage or station cell, or storage/stations that cannot reach each other.
    """
    path = Path(path)
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8; got {connectivity}")
    if not cell_size_m > 0:
        raise ValueError(f"cell_size_m must be > 0; got {cell_size_m}")
    try:
        text = path.read_text()
    except UnicodeDecodeError as exc:
        raise MapFormatError(path, f"not a text file ({exc.reason})") from exc
    except OSError as exc:
        hint = f" (bundled maps: {', '.join(bundled_maps())})" if not path.exists() else ""
        raise MapFormatError(path, f"cannot read the map: {exc.strerror or exc}{hint}") from exc
    lines = text.splitlines()
    height, width = _parse_header(path, lines)
    rows = lines[HEADER_LINES:]
    while len(rows) > height and not rows[-1].strip():
        rows.pop()  # trailing blank lines are harmless
    if len(rows) < height:
        raise MapFormatError(
            path,
            f"the header says height {height} but only {len(rows)} map row(s) follow",
            line=HEADER_LINES + len(rows) + 1,
        )
    if len(rows) > height:
        raise MapFormatError(
            path,
            f"the header says height {height} but {len(rows)} map rows follow",
            line=HEADER_LINES + height + 1,
        )
    grid = np.empty((height, width), dtype="<U1")
    for r, raw in enumerate(rows):
        row_text = raw.rstrip("\r\n")
        line_no = HEADER_LINES + r + 1
        if len(row_text) != width:
            raise MapFormatError(
                path,
                f"map row {r} has {len(row_text)} cells; the header says width {width}",
                line=line_no,
            )
        grid[r] = list(row_text)
    known = np.isin(grid, list(FREE_ROLES) + list(BLOCKED))
    if not known.all():
        r, c = np.argwhere(~known)[0]
        raise MapFormatError(
            path,
            f"unknown cell character {str(grid[r, c])!r}; expected free '.', 'G', 'S' (storage), "
            f"'E' (station) or blocked '@', 'T', 'O', 'W'",
            line=HEADER_LINES + int(r) + 1,
            column=int(c) + 1,
        )
    free = np.isin(grid, list(FREE_ROLES))
    if not free.any():
        raise MapFormatError(path, "the map has no free cell")
    for char, label in (("S", "storage ('S')"), ("E", "station ('E')")):
        if not (grid == char).any():
            raise MapFormatError(path, f"the map has no {label} cell")

    node_of = np.full((height, width), -1, dtype=np.int64)
    cells = np.argwhere(free)  # row-major order
    node_of[free] = np.arange(cells.shape[0])
    role = np.zeros(cells.shape[0], dtype=np.int8)
    for char, node_role in FREE_ROLES.items():
        role[grid[free] == char] = node_role
    src_parts: list[np.ndarray] = []
    dst_parts: list[np.ndarray] = []
    len_parts: list[np.ndarray] = []
    steps = [(0, 1, 1.0), (1, 0, 1.0)]
    if connectivity == 8:
        steps += [(1, 1, np.sqrt(2.0)), (1, -1, np.sqrt(2.0))]
    for dr, dc, unit in steps:
        a, b = _shifted_pairs(free, dr, dc)
        if connectivity == 8 and dr and dc:
            # No corner cutting: both orthogonal neighbours must be free as well.
            ok = free[a[:, 0], a[:, 1] + dc] & free[a[:, 0] + dr, a[:, 1]]
            a, b = a[ok], b[ok]
        u = node_of[a[:, 0], a[:, 1]]
        v = node_of[b[:, 0], b[:, 1]]
        src_parts += [u, v]
        dst_parts += [v, u]
        len_parts += [np.full(u.size * 2, unit * cell_size_m)]
    src = np.concatenate(src_parts)
    dst = np.concatenate(dst_parts)
    length = np.concatenate(len_parts)
    xy = cells[:, ::-1].astype(np.float64) * cell_size_m
    roadmap = Roadmap.from_edges(
        xy,
        role,
        src,
        dst,
        length,
        name=name or path.stem,
        cell=cells.astype(np.int32),
        source=str(path),
    )
    try:
        roadmap.check_connectivity()
    except RoadmapError as exc:
        first = int(exc.nodes[0]) if exc.nodes.size else None
        line = column = None
        if first is not None:
            line = HEADER_LINES + int(cells[first, 0]) + 1
            column = int(cells[first, 1]) + 1
        detail = str(exc).split(": ", 1)[-1]
        raise MapFormatError(path, detail, line=line, column=column, nodes=exc.nodes) from None
    return roadmap


def _parse_header(path: Path, lines: list[str]) -> tuple[int, int]:
    """Returns (height, width) from the four header lines, or raises naming the bad line."""
    if not lines:
        raise MapFormatError(path, "the file is empty; expected the header 'type octile'", line=1)
    first = lines[0].split()
    if len(first) != 2 or first[0].lower() != "type":
        raise MapFormatError(path, f"expected 'type octile', found {lines[0]!r}", line=1)
    if first[1].lower() != "octile":
        raise MapFormatError(
            path, f"map type {first[1]!r} is not supported; expected 'type octile'", line=1
        )
    sizes: dict[str, int] = {}
    for i in (1, 2):
        line_no = i + 1
        if i >= len(lines):
            raise MapFormatError(
                path, "the header ends early; expected 'height H' and 'width W'", line=line_no
            )
        parts = lines[i].split()
        if len(parts) != 2 or parts[0].lower() not in ("height", "width"):
            raise MapFormatError(
                path, f"expected 'height H' or 'width W', found {lines[i]!r}", line=line_no
            )
        key = parts[0].lower()
        if key in sizes:
            raise MapFormatError(path, f"{key!r} is given twice", line=line_no)
        try:
            value = int(parts[1])
        except ValueError:
            raise MapFormatError(
                path, f"{key} must be a positive integer, found {parts[1]!r}", line=line_no
            ) from None
        if value <= 0:
            raise MapFormatError(
                path, f"{key} must be a positive integer, found {value}", line=line_no
            )
        sizes[key] = value
    if len(lines) < 4 or lines[3].strip().lower() != "map":
        found = lines[3] if len(lines) > 3 else "the end of the file"
        raise MapFormatError(path, f"expected the line 'map', found {found!r}", line=4)
    return sizes["height"], sizes["width"]


def _shifted_pairs(free: np.ndarray, dr: int, dc: int) -> tuple[np.ndarray, np.ndarray]:
    """Cell pairs ((r, c), (r + dr, c + dc)) where both cells are free."""
    height, width = free.shape
    r0, r1 = 0, height - dr
    c0, c1 = max(0, -dc), width - max(0, dc)
    both = free[r0:r1, c0:c1] & free[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
    a = np.argwhere(both) + np.array([r0, c0])
    return a, a + np.array([dr, dc])
