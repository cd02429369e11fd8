"""Distance rows: the shortest-path distance from every node to a target, and their compact form.

Two ways to compute a row, with the same result bit for bit where both apply:

* **Dijkstra** on the reversed graph (``scipy.sparse.csgraph.dijkstra``), for any edge lengths;
* **breadth-first search** when every edge has the same whole-number length (a grid map of 1 m
  cells; the small and large presets): the distance is then the BFS level times that length, and the
  Dijkstra sums are exact whole numbers, so both give the same float32 values. BFS runs in C
  (``breadth_first_order``) and the levels follow from its queue order in a few array passes, about
  4x faster than Dijkstra on the 38,586-node ``warehouse_large`` map.

**Compact rows.** On such a *grid-unit* graph with fewer than 65,535 nodes a distance is a whole
number of units below 65,535, so a row fits in uint16 (:data:`UNREACHABLE` marks no path): half
the memory of float32, which is what lets the 25,000-target table of ``warehouse_large`` stay in
memory (1.9 GB instead of 3.9 GB). :func:`decode` turns such rows back into metres.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from warehouse_env.world.roadmap import Roadmap

BATCH = 256
UNREACHABLE = np.uint16(np.iinfo(np.uint16).max)  # a compact row's "no path"


def grid_unit(roadmap: Roadmap) -> float | None:
    """The common length of every edge when it is one whole number of metres (>= 1), else None.

    On such a graph BFS levels times the unit equal the Dijkstra distances exactly.
    """
    length = roadmap.length
    if length.size == 0:
        return None
    unit = float(length[0])
    if unit < 1 or unit != round(unit) or not bool((length == unit).all()):
        return None
    return unit


def compact_unit(roadmap: Roadmap) -> float | None:
    """The unit of compact (uint16) rows when the roadmap allows them, else None: a grid unit
    and fewer nodes than :data:`UNREACHABLE`, so that every finite distance fits."""
    unit = grid_unit(roadmap)
    return unit if unit is not None and roadmap.num_nodes < int(UNREACHABLE) else None


def bfs_levels(roadmap: Roadmap, target: int) -> np.ndarray:
    """Edges on a shortest path from every node to ``target`` (BFS on the reversed graph).

    Returns:
        # (num_nodes,) uint16, :data:`UNREACHABLE` where ``target`` cannot be reached.
    """
    order, parent = breadth_first_order(
        roadmap.csr_reversed, int(target), directed=True, return_predecessors=True
    )
    n = order.size
    # BFS dequeues level by level, and the children of a node are enqueued together, in the
    # order their parents were dequeued: the parents' queue positions never decrease along the
    # queue. Level d + 1 therefore starts right after the last child of level d's last node.
    children = np.bincount(parent[order[1:]], minlength=roadmap.num_nodes)[order]  # (n,)
    last_child = np.cumsum(children)  # (n,) queue position of the last child so far
    bounds = [0, 1]
    end, item = 1, last_child.item
    while end < n:
        end = 1 + item(end - 1)
        bounds.append(end)
    levels = np.full(roadmap.num_nodes, UNREACHABLE, dtype=np.uint16)
    levels[order] = np.repeat(np.arange(len(bounds) - 1, dtype=np.uint16), np.diff(bounds))
    return levels


def compute_rows(
    roadmap: Roadmap, targets: np.ndarray, progress: bool = False, *, compact: bool = False
) -> np.ndarray:
    """Distances from every node to each target.

    Args:
        roadmap: The roadmap.
        targets: Target nodes.
        progress: Show a progress bar.
        compact: Return compact rows (uint16 units of :func:`compact_unit`; the roadmap must
            allow them) instead of float32 metres.

    Returns:
        # (len(targets), num_nodes) float32 (inf = unreachable), or uint16 when ``compact``.
    """
    from tqdm.auto import tqdm

    targets = np.asarray(targets, dtype=np.int64).reshape(-1)
    unit = compact_unit(roadmap)  # BFS levels fit in uint16: BFS; else Dijkstra
    if compact and unit is None:
        raise ValueError(
            f"roadmap {roadmap.name!r} cannot hold compact rows: they need every edge of one "
            f"whole-number length and fewer than {int(UNREACHABLE)} nodes"
        )
    dtype = np.uint16 if compact else np.float32
    out = np.empty((targets.size, roadmap.num_nodes), dtype=dtype)
    bar = tqdm(
        total=targets.size,
        disable=not progress,
        desc=f"distance table {roadmap.name}",
        unit="row",
        leave=False,
    )
    with bar:
        if unit is None:
            graph = roadmap.csr_reversed
            for lo in range(0, targets.size, BATCH):
                hi = min(lo + BATCH, targets.size)
                out[lo:hi] = dijkstra(graph, directed=True, indices=targets[lo:hi])
                bar.update(hi - lo)
        else:
            for i, target in enumerate(targets.tolist()):
                levels = bfs_levels(roadmap, target)
                out[i] = levels if compact else decode(levels, unit, np.float32)
                bar.update(1)
    return out


def decode(block: np.ndarray, unit: float | None, dtype: type = np.float64) -> np.ndarray:
    """Distances in metres from rows as stored: compact rows (``unit`` given) become
    ``levels * unit`` with inf for :data:`UNREACHABLE`; float rows are only cast."""
    block = np.asarray(block)
    out: np.ndarray = block.astype(dtype, copy=False)
    if unit is not None:
        if unit != 1.0:
            out *= unit
        out[block == UNREACHABLE] = np.inf
    return out if out.ndim else out[()]  # a scalar stays a scalar
