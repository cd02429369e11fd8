"""Parametric warehouse layouts and the presets calibrated to the paper's Table I.

A generated layout is a grid of square cells (``cell_size_m`` metres):

* shelf **blocks** of storage cells (``block_w`` x ``block_h``), ``block_cols`` x ``block_rows``
  of them, separated by vertical **aisles** (``aisle_w`` cells) and horizontal **cross-aisles**
  (``cross_w`` cells), with an aisle **margin** around the shelf area;
* a one-way **highway loop** of ``highway_lanes`` lanes around it (the outer lane runs
  counter-clockwise, the next one clockwise, and so on; robots may change lane and enter or leave
  the loop to the aisle margin sideways);
* **stations** outside the loop on the top and bottom border, each joined to the loop both ways.

Aisle cells are joined to their four neighbours in both directions (and diagonally when
``diagonal_aisles``). Storage cells are joined both ways to the aisle cells beside them
(``storage_access="aisle"``: robots pick from the aisle face of a shelf and never drive through
it) or to all four neighbours (``"through"``: robots drive under the shelves, as Kiva-style pods).

The presets reproduce the node, edge and sector counts of the paper's Table I within 5 %; the
robots and tasks follow the header of its Table III (DESIGN 3.1). ``tests`` check the counts.

**Loads** (DESIGN 3.4). A scenario's load is named by the utilisation classic-km reaches on it
(the share of robot-time spent moving or servicing): ``light`` about 60 %, ``moderate`` about
75 % (the default: real warehouses keep headroom for peaks, and it is where foresight has room
to act), ``heavy`` about 90 % and ``saturated`` about 95 % (the first calibration, where
classic-km's ERR lands in the paper's 30-40 % band). Each preset keeps its robots and tasks and
publishes them over the arrival window of the load. The windows were measured with
``python -m benchmarks.studies.load_calibration --loads`` (classic-km, scenario seeds 0-4): away
from saturation utilisation is inversely proportional to the window (``u * window`` is constant
within 1 %), so each window is that constant over the target utilisation; see README.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from warehouse_env.types import NodeRole
from warehouse_env.world.roadmap import Roadmap


@dataclass(frozen=True)
class LayoutConfig:
    """Parameters of a generated warehouse layout (see the module docstring)."""

    block_cols: int = 6
    block_rows: int = 3
    block_w: int = 2
    block_h: int = 8
    aisle_w: int = 2
    cross_w: int = 2
    margin: int = 2
    highway_lanes: int = 1
    stations_per_side: int = 4
    storage_access: Literal["aisle", "through"] = "aisle"
    diagonal_aisles: bool = False
    cell_size_m: float = 1.0

    def __post_init__(self) -> None:
        for name in ("block_cols", "block_rows", "block_w", "block_h", "aisle_w", "cross_w"):
            if getattr(self, name) < 1:
                raise ValueError(f"LayoutConfig.{name} must be >= 1; got {getattr(self, name)}")
        if self.margin < 1:
            raise ValueError(f"LayoutConfig.margin must be >= 1; got {self.margin}")
        if self.highway_lanes < 0:
            raise ValueError(f"LayoutConfig.highway_lanes must be >= 0; got {self.highway_lanes}")
        if self.stations_per_side < 1:
            raise ValueError(
                f"LayoutConfig.stations_per_side must be >= 1; got {self.stations_per_side}"
            )
        if self.storage_access not in ("aisle", "through"):
            raise ValueError(
                "LayoutConfig.storage_access must be 'aisle' or 'through'; "
                f"got {self.storage_access!r}"
            )
        if self.storage_access == "aisle" and self.block_w > 2:
            raise ValueError(
                "LayoutConfig.block_w > 2 with storage_access='aisle' leaves inner shelf cells "
                "unreachable; use block_w <= 2 or storage_access='through'"
            )
        if not self.cell_size_m > 0:
            raise ValueError(f"LayoutConfig.cell_size_m must be > 0; got {self.cell_size_m}")

    @property
    def num_blocks(self) -> int:
        return self.block_cols * self.block_rows


LOADS: dict[str, float] = {"light": 0.60, "moderate": 0.75, "heavy": 0.90, "saturated": 0.95}
"""Load name -> the classic-km utilisation it stands for."""
DEFAULT_LOAD = "moderate"


def check_load(load: str) -> str:
    """``load`` itself when it is a known load name; a ValueError listing the valid ones."""
    if load not in LOADS:
        known = ", ".join(f"{k} (~{100 * v:.0f} % utilisation)" for k, v in LOADS.items())
        raise ValueError(f"unknown load {load!r}; valid loads: {known}")
    return load


@dataclass(frozen=True)
class Preset:
    """A calibrated scenario size: layout, sectors, fleet, tasks and load.

    Attributes:
        name: ``small``, ``middle`` or ``large``.
        layout: The layout parameters.
        sectors: Number of sectors (Table I).
        robots: Fleet size (Table III header).
        tasks: Tasks in an episode (Table III header).
        arrival_window_s: Time over which the episode's tasks are published at the
            ``saturated`` load, chosen so that classic-km's ERR lands between 30 % and 40 %.
        load_windows_s: The arrival window of each load of :data:`LOADS` (module docstring).
        paper_nodes: Node count in the paper's Table I.
        paper_edges: Edge count in the paper's Table I.
    """

    name: str
    layout: LayoutConfig
    sectors: int
    robots: int
    tasks: int
    arrival_window_s: float
    paper_nodes: int
    paper_edges: int
    load_windows_s: tuple[tuple[str, float], ...] = ()

    def window_s(self, load: str = DEFAULT_LOAD) -> float:
        """The arrival window of ``load`` (a name of :data:`LOADS`)."""
        check_load(load)
        return dict(self.load_windows_s).get(load, self.arrival_window_s)


def _windows(**hours: float) -> tuple[tuple[str, float], ...]:
    return tuple((load, h * 3600.0) for load, h in hours.items())


PRESETS: dict[str, Preset] = {
    "small": Preset(
        name="small",
        layout=LayoutConfig(
            block_cols=27,
            block_rows=4,
            block_w=1,
            block_h=5,
            aisle_w=2,
            cross_w=1,
            margin=2,
            highway_lanes=2,
            stations_per_side=4,
        ),
        sectors=6,
        robots=30,
        tasks=6398,
        arrival_window_s=4.5 * 3600.0,
        paper_nodes=2745,
        paper_edges=9129,
        load_windows_s=_windows(light=7.75, moderate=6.2, heavy=5.1, saturated=4.5),
    ),
    "middle": Preset(
        name="middle",
        # A pod floor: robots drive under the shelves, with diagonal moves in the aisles.
        layout=LayoutConfig(
            block_cols=28,
            block_rows=6,
            block_w=1,
            block_h=14,
            aisle_w=1,
            cross_w=2,
            margin=1,
            highway_lanes=1,
            stations_per_side=5,
            storage_access="through",
            diagonal_aisles=True,
        ),
        sectors=19,
        robots=20,
        tasks=3601,
        arrival_window_s=5.75 * 3600.0,
        paper_nodes=5862,
        paper_edges=23553,
        load_windows_s=_windows(light=9.75, moderate=7.8, heavy=6.45, saturated=5.75),
    ),
    "large": Preset(
        name="large",
        layout=LayoutConfig(
            block_cols=32,
            block_rows=5,
            block_w=1,
            block_h=16,
            aisle_w=2,
            cross_w=3,
            margin=2,
            highway_lanes=2,
            stations_per_side=6,
        ),
        sectors=29,
        robots=50,
        tasks=12793,
        arrival_window_s=9.5 * 3600.0,
        paper_nodes=10155,
        paper_edges=34616,
        load_windows_s=_windows(light=16.2, moderate=12.9, heavy=10.5, saturated=9.5),
    ),
}


def preset(name: str) -> Preset:
    """The preset called ``name``; a ValueError listing the known names otherwise."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known presets: {', '.join(PRESETS)}")
    return PRESETS[name]


@dataclass(frozen=True, eq=False)
class GeneratedLayout:
    """A generated roadmap plus what the generator knows about it.

    Attributes:
        roadmap: The roadmap (not yet partitioned into sectors).
        block_of: Shelf block of each node, -1 for non-storage. # (num_nodes,) int32
        block_origin: Top-left grid cell (row, col) of each block. # (num_blocks, 2) int32
    """

    roadmap: Roadmap
    block_of: np.ndarray  # (num_nodes,)
    block_origin: np.ndarray  # (num_blocks, 2)


def generate_layout(config: LayoutConfig, name: str = "generated") -> GeneratedLayout:
    """Builds the roadmap of a parametric warehouse (see the module docstring)."""
    c = config
    lanes = c.highway_lanes
    inner_w = 2 * c.margin + c.block_cols * c.block_w + (c.block_cols - 1) * c.aisle_w
    inner_h = 2 * c.margin + c.block_rows * c.block_h + (c.block_rows - 1) * c.cross_w
    width = inner_w + 2 * lanes
    height = inner_h + 2 * lanes + 2  # one station row above and one below
    # Cell roles on the full grid; -1 = no node.
    grid = np.full((height, width), -1, dtype=np.int8)
    top = 1 + lanes  # first interior row
    left = lanes  # first interior column
    grid[top : top + inner_h, left : left + inner_w] = NodeRole.AISLE
    block = np.full((height, width), -1, dtype=np.int32)
    origins: list[tuple[int, int]] = []
    for br in range(c.block_rows):
        for bc in range(c.block_cols):
            r0 = top + c.margin + br * (c.block_h + c.cross_w)
            c0 = left + c.margin + bc * (c.block_w + c.aisle_w)
            grid[r0 : r0 + c.block_h, c0 : c0 + c.block_w] = NodeRole.STORAGE
            block[r0 : r0 + c.block_h, c0 : c0 + c.block_w] = len(origins)
            origins.append((r0, c0))
    lane_of = np.full((height, width), -1, dtype=np.int32)
    for k in range(lanes):
        r0, r1, c0, c1 = 1 + k, height - 2 - k, k, width - 1 - k
        lane_of[r0, c0 : c1 + 1] = k
        lane_of[r1, c0 : c1 + 1] = k
        lane_of[r0 : r1 + 1, c0] = k
        lane_of[r0 : r1 + 1, c1] = k
    # Inner lanes overwrite nothing: each ring cell belongs to exactly one lane by construction.
    grid[lane_of >= 0] = NodeRole.HIGHWAY
    station_cols = _spread(width, c.stations_per_side, pad=lanes + c.margin)
    for row in (0, height - 1):
        grid[row, station_cols] = NodeRole.STATION

    node_of = np.full((height, width), -1, dtype=np.int64)
    cells = np.argwhere(grid >= 0)
    node_of[grid >= 0] = np.arange(cells.shape[0])
    role = grid[grid >= 0].astype(np.int8)
    edges: list[tuple[np.ndarray, np.ndarray]] = []

    def link(a: np.ndarray, b: np.ndarray, both: bool = True) -> None:
        u = node_of[a[:, 0], a[:, 1]]
        v = node_of[b[:, 0], b[:, 1]]
        edges.append((u, v))
        if both:
            edges.append((v, u))

    aisle = grid == NodeRole.AISLE
    storage = grid == NodeRole.STORAGE
    highway = grid == NodeRole.HIGHWAY
    for dr, dc in ((0, 1), (1, 0)):
        a, b = _pairs(aisle, aisle, dr, dc)
        link(a, b)
        if c.storage_access == "aisle":
            for x, y in ((aisle, storage), (storage, aisle)):
                a, b = _pairs(x, y, dr, dc)
                link(a, b)
        else:
            walk = aisle | storage
            a, b = _pairs(walk, walk, dr, dc)
            keep = storage[a[:, 0], a[:, 1]] | storage[b[:, 0], b[:, 1]]
            link(a[keep], b[keep])
        # Lane changes and loop entries/exits, sideways in both directions.
        for x, y in ((highway, aisle), (aisle, highway)):
            a, b = _pairs(x, y, dr, dc)
            link(a, b)
        a, b = _pairs(highway, highway, dr, dc)
        different_lane = lane_of[a[:, 0], a[:, 1]] != lane_of[b[:, 0], b[:, 1]]
        link(a[different_lane], b[different_lane])
    if c.diagonal_aisles:
        for dr, dc in ((1, 1), (1, -1)):
            a, b = _pairs(aisle, aisle, dr, dc)
            ok = aisle[a[:, 0], b[:, 1]] & aisle[b[:, 0], a[:, 1]]
            link(a[ok], b[ok])
    for k in range(lanes):
        ring = _ring_cells(1 + k, height - 2 - k, k, width - 1 - k)
        if k % 2 == 1:
            ring = ring[::-1]  # clockwise on odd lanes
        link(ring, np.roll(ring, -1, axis=0), both=False)
    # Stations join the outer lane (or the aisle margin when there is no loop) straight below/above.
    for row, step in ((0, 1), (height - 1, -1)):
        a = np.stack([np.full(station_cols.size, row), station_cols], axis=1)
        link(a, a + np.array([step, 0]))

    src = np.concatenate([u for u, _ in edges])
    dst = np.concatenate([v for _, v in edges])
    length = np.full(src.size, c.cell_size_m)
    diagonal = (cells[src, 0] != cells[dst, 0]) & (cells[src, 1] != cells[dst, 1])
    length[diagonal] *= np.sqrt(2.0)
    xy = cells[:, ::-1].astype(np.float64) * c.cell_size_m
    roadmap = Roadmap.from_edges(
        xy, role, src, dst, length, name=name, cell=cells.astype(np.int32), source=name
    )
    roadmap.check_connectivity()
    block_of = block[grid >= 0].astype(np.int32)
    return GeneratedLayout(
        roadmap=roadmap, block_of=block_of, block_origin=np.asarray(origins, dtype=np.int32)
    )


def _spread(width: int, count: int, pad: int) -> np.ndarray:
    """``count`` distinct columns spread evenly over ``[pad, width - 1 - pad]``."""
    lo, hi = pad, max(pad, width - 1 - pad)
    cols = np.unique(np.round(np.linspace(lo, hi, count + 2)[1:-1]).astype(np.int64))
    if cols.size < count:
        raise ValueError(f"{count} stations per side do not fit a layout {width} cells wide")
    return cols


def _pairs(
    first: np.ndarray, second: np.ndarray, dr: int, dc: int
) -> tuple[np.ndarray, np.ndarray]:
    """Cells a in ``first`` and b = a + (dr, dc) in ``second``."""
    height, width = first.shape
    r1 = height - dr
    c0, c1 = max(0, -dc), width - max(0, dc)
    both = first[0:r1, c0:c1] & second[dr : r1 + dr, c0 + dc : c1 + dc]
    a = np.argwhere(both) + np.array([0, c0])
    return a, a + np.array([dr, dc])


def _ring_cells(r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
    """Cells of a rectangle's boundary in counter-clockwise order (as drawn, y down)."""
    left_side = [(r, c0) for r in range(r0, r1 + 1)]  # down the left side
    bottom = [(r1, c) for c in range(c0 + 1, c1 + 1)]  # along the bottom to the right
    right_side = [(r, c1) for r in range(r1 - 1, r0 - 1, -1)]  # up the right side
    top_side = [(r0, c) for c in range(c1 - 1, c0, -1)]  # back along the top
    return np.asarray(left_side + bottom + right_side + top_side, dtype=np.int64)
