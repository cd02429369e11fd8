"""Shortest-path distance tables, built once per map.

A :class:`DistanceTable` holds, for a fixed set of *target* nodes (storage nodes, stations, sector
centres), the roadmap distance from **every** node to each target: one shortest-path search per
target on the reversed graph (:mod:`warehouse_env.world.distance_rows`: BFS on a grid of one edge
length, else Dijkstra). The simulator and the allocators read it with array indexing; no
shortest-path search happens on the hot path. A path itself is recovered, when needed, by walking
down the distance field (each step goes to the neighbour ``v`` minimising
``length(u, v) + d(v, target)``).

**Storage.** A table is kept whole in memory (*dense*) when it fits ``max_dense_bytes``: as
float32 metres, or, when float32 would not fit but the graph allows it, as compact uint16 rows
(:func:`~warehouse_env.world.distance_rows.compact_unit`: the 25,000 storage targets of the
``warehouse_large`` map take 1.9 GB instead of 3.9 GB). Readers always get metres; the values
are the same bit for bit in either form. A table too large even so is *lazy*: rows are computed
on demand in batches and kept in a bounded memory cache.

Dense tables are cached on disk (:mod:`warehouse_env.world.distance_cache`), keyed by the SHA-256 of
the graph and the target list; a bad cache entry is reported with a warning and rebuilt.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from warehouse_env.world.distance_cache import cache_key, load_cached, store_cached
from warehouse_env.world.distance_rows import BATCH, compact_unit, compute_rows, decode
from warehouse_env.world.roadmap import Roadmap

DEFAULT_MAX_DENSE_BYTES = 2 << 30  # 2 GiB: warehouse_large's compact table (1.9 GB) is dense
SORTED_GATHER_MIN = 64  # matrix() reads a row in node order from this many origin nodes on


def default_cache_dir() -> Path:
    """``$WAREHOUSE_ENV_CACHE`` if set, else ``~/.cache/warehouse_env``, plus ``/distances``."""
    root = os.environ.get("WAREHOUSE_ENV_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "warehouse_env"
    return base / "distances"


def resolve_cache_dir(
    cache_dir: str | Path | bool | None, default: Callable[[], Path] = default_cache_dir
) -> Path | None:
    """A ``cache_dir`` argument as a folder: a path as given, False for no disk cache (None),
    None or True for ``default()``."""
    if cache_dir is False:
        return None
    return Path(cache_dir) if isinstance(cache_dir, str | Path) else default()


class DistanceTable:
    """Distances from every node to a set of target nodes (metres, float32, inf = unreachable).

    Build it with :meth:`build`. ``rows(targets)`` gives whole rows; ``between`` and ``matrix``
    give the distances an allocator needs; ``path`` gives the node sequence of a shortest path.
    """

    def __init__(
        self,
        roadmap: Roadmap,
        targets: np.ndarray,
        data: np.ndarray | None,
        *,
        lazy_budget_bytes: int = DEFAULT_MAX_DENSE_BYTES,
    ) -> None:
        self.roadmap = roadmap
        self.targets = np.asarray(targets, dtype=np.int32)  # (num_targets,)
        self.targets.setflags(write=False)
        self.row_of = np.full(roadmap.num_nodes, -1, dtype=np.int64)  # (num_nodes,)
        self.row_of[self.targets] = np.arange(self.targets.size)
        self.row_of.setflags(write=False)
        # (num_targets, num_nodes): float32 metres, uint16 units of ``unit`` (compact), or None
        # when lazy
        self._data = data
        compact = data is not None and data.dtype == np.uint16
        # The metres of one compact unit; None for float32 (or lazy) tables.
        self.unit = compact_unit(roadmap) if compact else None
        if compact and self.unit is None:
            raise ValueError(f"roadmap {roadmap.name!r} cannot hold a compact (uint16) table")
        if data is not None:
            data.setflags(write=False)
        self._lazy: OrderedDict[int, np.ndarray] = OrderedDict()
        # Nodes made readable by add_targets although they are not table targets; their rows
        # are kept in a bounded cache and recomputed when evicted.
        self._extra_nodes: set[int] = set()
        self._extra: OrderedDict[int, np.ndarray] = OrderedDict()
        self._lazy_rows_max = max(1, lazy_budget_bytes // max(1, 4 * roadmap.num_nodes))
        self.built_from_cache = False
        self.build_seconds = 0.0

    # ------------------------------------------------------------------ building
    @classmethod
    def build(
        cls,
        roadmap: Roadmap,
        targets: Iterable[int] | np.ndarray,
        *,
        cache_dir: str | Path | bool | None = None,
        max_dense_bytes: int = DEFAULT_MAX_DENSE_BYTES,
        progress: bool = False,
    ) -> DistanceTable:
        """Builds (or loads from the disk cache) the table for ``targets``.

        Args:
            roadmap: The roadmap.
            targets: Target node indices (duplicates are removed; order is ascending).
            cache_dir: Cache folder; None = :func:`default_cache_dir`, False = no disk cache.
            max_dense_bytes: The most memory a dense table may take: above it as float32 the
                table is compact (when the graph allows it), above it even so it is lazy.
            progress: Show a progress bar while computing.
        """
        import time

        targets = np.unique(
            np.asarray(
                list(targets) if not isinstance(targets, np.ndarray) else targets, dtype=np.int64
            )
        )
        if targets.size == 0:
            raise ValueError("a distance table needs at least one target node")
        if targets[0] < 0 or targets[-1] >= roadmap.num_nodes:
            raise ValueError(
                f"target nodes must lie in 0..{roadmap.num_nodes - 1}; "
                f"got {targets[0]}..{targets[-1]}"
            )
        cells = targets.size * roadmap.num_nodes
        unit = None
        if cells * 4 > max_dense_bytes:
            unit = compact_unit(roadmap)
            if unit is None or cells * 2 > max_dense_bytes:
                return cls(roadmap, targets, None, lazy_budget_bytes=max_dense_bytes)
        dtype = "float32" if unit is None else "uint16"
        start = time.perf_counter()
        directory = resolve_cache_dir(cache_dir)
        key = cache_key(roadmap, targets, dtype)
        if directory is not None:
            cached = load_cached(directory, key, (targets.size, roadmap.num_nodes), dtype)
            if cached is not None:
                table = cls(roadmap, targets, cached)
                table.built_from_cache = True
                table.build_seconds = time.perf_counter() - start
                return table
        data = compute_rows(roadmap, targets, progress=progress, compact=unit is not None)
        if directory is not None:
            store_cached(directory, key, data)
        table = cls(roadmap, targets, data)
        table.build_seconds = time.perf_counter() - start
        return table

    @property
    def is_lazy(self) -> bool:
        return self._data is None

    @property
    def num_targets(self) -> int:
        return int(self.targets.size)

    def add_targets(self, nodes: np.ndarray | Iterable[int]) -> None:
        """Makes distances *to* ``nodes`` readable although they are not table targets.

        Used for pre-positioning targets anywhere on the map (an aisle node, say): one Dijkstra
        run per new node, now; afterwards ``between``, ``matrix`` and ``rows`` answer for them.

        Raises:
            ValueError: A node outside ``0..num_nodes - 1``.
        """
        nodes = np.unique(np.asarray(list(nodes) if not isinstance(nodes, np.ndarray) else nodes))
        if nodes.size and (nodes[0] < 0 or nodes[-1] >= self.roadmap.num_nodes):
            raise ValueError(
                f"nodes must lie in 0..{self.roadmap.num_nodes - 1}; got {nodes[0]}..{nodes[-1]}"
            )
        new = nodes[self.row_of[nodes] < 0]
        if new.size == 0:  # all table targets already (the usual case): nothing to compute
            return
        self._extra_nodes.update(int(n) for n in new.tolist())
        self._ensure_extra(new)

    def _ensure_extra(self, nodes: np.ndarray) -> None:
        unknown = [int(n) for n in nodes.tolist() if int(n) not in self._extra_nodes]
        if unknown:
            raise KeyError(f"node(s) {unknown[:10]} are not targets of this distance table")
        missing = np.asarray([int(n) for n in nodes.tolist() if int(n) not in self._extra])
        for lo in range(0, missing.size, BATCH):
            batch = missing[lo : lo + BATCH]
            for t, row in zip(batch.tolist(), compute_rows(self.roadmap, batch), strict=True):
                row = row.copy()
                row.setflags(write=False)
                self._extra[t] = row
        for t in nodes.tolist():
            self._extra.move_to_end(int(t))
        while len(self._extra) > max(self._lazy_rows_max, nodes.size):
            self._extra.popitem(last=False)

    def _split_extra(self, target_nodes: np.ndarray) -> np.ndarray | None:
        """The mask of ``target_nodes`` that are extra targets, or None when there are none."""
        if not self._extra_nodes:
            return None
        outside = self.row_of[target_nodes] < 0
        return outside if outside.any() else None

    # ------------------------------------------------------------------ reading
    def _row_indices(self, target_nodes: np.ndarray) -> np.ndarray:
        rows = self.row_of[target_nodes]
        if (rows < 0).any():
            missing = np.asarray(target_nodes)[rows < 0]
            raise KeyError(
                f"node(s) {missing[:10].tolist()} are not targets of this distance table"
            )
        return rows

    def rows(self, target_nodes: np.ndarray | Iterable[int]) -> np.ndarray:
        """Distance from every node to each of ``target_nodes``. # (k, num_nodes) float32"""
        target_nodes = np.asarray(target_nodes, dtype=np.int64).reshape(-1)
        extra = self._split_extra(target_nodes)
        if extra is not None:
            out = np.empty((target_nodes.size, self.roadmap.num_nodes), dtype=np.float32)
            self._ensure_extra(np.unique(target_nodes[extra]))
            out[extra] = np.stack([self._extra[int(t)] for t in target_nodes[extra].tolist()])
            if (~extra).any():
                out[~extra] = self.rows(target_nodes[~extra])
            return out
        rows = self._row_indices(target_nodes)
        if self._data is not None:
            return decode(self._data[rows], self.unit, np.float32)
        self._ensure_lazy(target_nodes)
        return np.stack([self._lazy_row(int(t)) for t in target_nodes.tolist()])

    def between(self, from_nodes: np.ndarray | int, to_nodes: np.ndarray | int) -> np.ndarray:
        """Element-wise distances ``d(from_nodes[i], to_nodes[i])`` (broadcast), float64."""
        src, dst = np.broadcast_arrays(np.asarray(from_nodes), np.asarray(to_nodes))
        extra = self._split_extra(dst)
        if extra is not None:
            out = np.empty(src.shape, dtype=np.float64)
            targets = np.unique(dst[extra])
            self._ensure_extra(targets)
            for target in targets.tolist():
                mask = dst == target
                out[mask] = self._extra[target][src[mask]]
            if (~extra).any():
                out[~extra] = self.between(src[~extra], dst[~extra])
            return out
        if self._data is not None:
            return decode(self._data[self._row_indices(dst), src], self.unit)
        self._row_indices(dst)  # a KeyError for non-targets, as in the dense branch
        out = np.empty(src.shape, dtype=np.float64)
        targets = np.unique(dst)
        self._ensure_lazy(targets)
        for target in targets.tolist():
            mask = dst == target
            out[mask] = self._lazy_row(target)[src[mask]]
        return out

    def dense_rows(self, target_nodes: np.ndarray) -> np.ndarray | None:
        """The table rows of ``target_nodes`` when the table is dense and they are all its
        targets (for :meth:`from_rows`), else None. # (k,) int64"""
        if self._data is None:
            return None
        rows = self.row_of[target_nodes]
        return rows if (rows >= 0).all() else None

    def from_rows(self, rows: np.ndarray, from_nodes: np.ndarray) -> np.ndarray:
        """``d(from_nodes[i, j] -> target of rows[i])`` on a dense table: the hot path of the
        simulator's motion model (no checks; get ``rows`` from :meth:`dense_rows`).
        # (k, m) float32"""
        assert self._data is not None
        return decode(self._data[rows[:, None], from_nodes], self.unit, np.float32)

    def matrix(self, from_nodes: np.ndarray, to_nodes: np.ndarray) -> np.ndarray:
        """Distances from each of ``from_nodes`` to each of ``to_nodes``.

        Returns:
            # (n_from, n_to) float64
        """
        from_nodes = np.asarray(from_nodes, dtype=np.int64).reshape(-1)
        to_nodes = np.asarray(to_nodes, dtype=np.int64).reshape(-1)
        if to_nodes.size == 0 or from_nodes.size == 0:
            return np.zeros((from_nodes.size, to_nodes.size))
        if self._data is not None and self._split_extra(to_nodes) is None:
            rows = self._row_indices(to_nodes)
            if from_nodes.size < SORTED_GATHER_MIN:
                block = self._data[np.ix_(rows, from_nodes)]
            else:  # read each row in node order (fewer cache misses on a large table)
                order = np.argsort(from_nodes, kind="stable")
                block = np.empty((rows.size, from_nodes.size), dtype=self._data.dtype)
                block[:, order] = self._data[np.ix_(rows, from_nodes[order])]
            return decode(block.T, self.unit)  # Fortran order, as below
        # One layout (Fortran order) whatever the rows come from (the table, lazy rows, extra
        # targets): a reduction over the result rounds the same in every case.
        return np.asfortranarray(self.rows(to_nodes)[:, from_nodes].T, dtype=np.float64)

    def path(self, origin: int, target: int) -> tuple[np.ndarray, np.ndarray]:
        """A shortest path from ``origin`` to ``target``.

        Returns:
            The node sequence (origin first, target last) and the cumulative distance at each
            node (0 at the origin).

        Raises:
            ValueError: If ``target`` cannot be reached from ``origin``.
        """
        field = self.rows([target])[0]
        if not np.isfinite(field[origin]):
            raise ValueError(
                f"node {self.roadmap.describe_node(origin)} cannot reach "
                f"{self.roadmap.describe_node(target)}"
            )
        indptr, indices, length = self.roadmap.indptr, self.roadmap.indices, self.roadmap.length
        nodes = [origin]
        cum = [0.0]
        node = origin
        for _ in range(self.roadmap.num_nodes):
            if node == target:
                break
            lo, hi = indptr[node], indptr[node + 1]
            heads = indices[lo:hi]
            candidates = length[lo:hi] + field[heads]
            j = int(np.argmin(candidates))
            node = int(heads[j])
            nodes.append(node)
            cum.append(cum[-1] + float(length[lo + j]))
        else:  # pragma: no cover - only a corrupted table can loop
            raise RuntimeError(f"path walk from {origin} to {target} did not terminate")
        return np.asarray(nodes, dtype=np.int32), np.asarray(cum, dtype=np.float64)

    # ------------------------------------------------------------------ lazy rows
    def _ensure_lazy(self, target_nodes: np.ndarray) -> None:
        """Computes the rows of ``target_nodes`` not in memory yet (in batches)."""
        missing = [int(t) for t in np.unique(target_nodes) if int(t) not in self._lazy]
        for lo in range(0, len(missing), BATCH):
            batch = np.asarray(missing[lo : lo + BATCH])
            block = compute_rows(self.roadmap, batch)
            for t, row in zip(batch.tolist(), block, strict=True):
                row = row.copy()  # a view would keep the whole batch block alive after eviction
                row.setflags(write=False)
                self._lazy[t] = row
        for t in np.unique(target_nodes).tolist():
            self._lazy.move_to_end(t)  # most recently used; kept by the eviction below
        while len(self._lazy) > max(self._lazy_rows_max, len(np.unique(target_nodes))):
            self._lazy.popitem(last=False)

    def _lazy_row(self, target: int) -> np.ndarray:
        self._lazy.move_to_end(target)
        return self._lazy[target]


class NodeDistances:
    """Distances from every node to a fixed set of targets, node by node.

    For reads of many nodes against the same few targets on every step (the slots' anchors in
    Hybrid-KM, the pre-positioning targets in the env's observation): one row of under a
    kilobyte per node here, instead of one read per node from each target's row of a
    :class:`DistanceTable` that may hold gigabytes (cache misses). The values are the table's;
    the block is built at the first read that needs it (36 MB on ``warehouse_large`` for 116
    targets).

    Args:
        table: The distance table.
        targets: The fixed targets, in any order, repeats allowed.
    """

    def __init__(self, table: DistanceTable, targets: np.ndarray) -> None:
        given = np.asarray(targets, dtype=np.int64).reshape(-1)
        self.targets, self._given = np.unique(given, return_inverse=True)  # (k,) ascending
        self._distances = table
        self._block: np.ndarray | None = None

    @property
    def block(self) -> np.ndarray:
        """The distances from every node to each target. # (num_nodes, k) float64"""
        if self._block is None:
            every_node = np.arange(self._distances.roadmap.num_nodes)
            self._block = np.ascontiguousarray(self._distances.matrix(every_node, self.targets))
        return self._block

    @property
    def built(self) -> bool:
        """Whether :attr:`block` has been built."""
        return self._block is not None

    def to_given_targets(self, from_nodes: np.ndarray) -> np.ndarray:
        """``DistanceTable.matrix(from_nodes, targets)`` for the targets as given to the
        constructor (their order and repeats). # (from, len(targets)) float64"""
        return np.take(self.block[from_nodes], self._given, axis=1)

    def matrix(self, from_nodes: np.ndarray, to_nodes: np.ndarray) -> np.ndarray:
        """``DistanceTable.matrix(from_nodes, to_nodes)``, the same values: from :attr:`block`
        when every one of ``to_nodes`` is a target, else from the table.
        # (from, to) float64"""
        if np.size(to_nodes) == 0:
            return np.zeros((np.size(from_nodes), 0))
        col = np.minimum(np.searchsorted(self.targets, to_nodes), max(self.targets.size - 1, 0))
        if self.targets.size and (self.targets[col] == to_nodes).all():
            return np.take(self.block[from_nodes], col, axis=1)
        return self._distances.matrix(from_nodes, to_nodes)
