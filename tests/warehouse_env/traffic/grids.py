"""Small hand-drawn roadmaps for the traffic tests."""

from __future__ import annotations

import numpy as np

from warehouse_env.types import NodeRole
from warehouse_env.world.distances import DistanceTable
from warehouse_env.world.roadmap import Roadmap


def grid_roadmap(rows: list[str], diagonal: bool = False) -> Roadmap:
    """A 1 m grid from a drawing: ``.`` aisle, ``S`` storage, ``T`` station, ``#`` no node;
    4-neighbours joined both ways (8 with ``diagonal``, across free corners)."""
    cells = [(r, c) for r, line in enumerate(rows) for c, ch in enumerate(line) if ch != "#"]
    index = {cell: i for i, cell in enumerate(cells)}
    roles = {".": NodeRole.AISLE, "S": NodeRole.STORAGE, "T": NodeRole.STATION}
    role = np.array([roles[rows[r][c]] for r, c in cells], dtype=np.int8)
    steps = [(0, 1), (1, 0), (0, -1), (-1, 0)]
    if diagonal:
        steps += [(1, 1), (1, -1), (-1, 1), (-1, -1)]
    src, dst = [], []
    for (r, c), i in index.items():
        for dr, dc in steps:
            j = index.get((r + dr, c + dc))
            if j is not None and (
                dr == 0 or dc == 0 or ((r + dr, c) in index and (r, c + dc) in index)
            ):
                src.append(i)
                dst.append(j)
    xy = np.array([[c, -r] for r, c in cells], dtype=np.float64)
    sector = np.where(role == NodeRole.STORAGE, 0, -1)
    return Roadmap.from_edges(
        xy,
        role,
        np.array(src),
        np.array(dst),
        name="grid",
        sector=sector,
        cell=np.array(cells, dtype=np.int32),
    )


def all_pairs(roadmap: Roadmap) -> DistanceTable:
    """A distance table with every node a target."""
    return DistanceTable.build(roadmap, np.arange(roadmap.num_nodes), cache_dir=False)


def node_at(roadmap: Roadmap, row: int, col: int) -> int:
    """The node of grid cell (row, col)."""
    hit = np.flatnonzero((roadmap.cell[:, 0] == row) & (roadmap.cell[:, 1] == col))
    assert hit.size == 1, (row, col)
    return int(hit[0])
