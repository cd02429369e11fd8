"""The warehouse roadmap ``G = (V, E)``: a directed graph stored as CSR arrays.

A :class:`Roadmap` holds node coordinates (metres), node roles (:class:`NodeRole`), directed edges
with lengths, and the sector label of every storage node. It is immutable; everything that needs
speed (distance tables, the simulator) reads its arrays directly. ``to_networkx()`` converts it
for users who want networkx's algorithms; the package itself never calls networkx on a hot path.

The checks its arrays pass when built (and :class:`RoadmapError`, re-exported here) are
:mod:`warehouse_env.world.roadmap_checks`; its columnar JSON format (``save_json`` /
``load_json``) is :mod:`warehouse_env.world.roadmap_json`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from warehouse_env.types import NodeRole
from warehouse_env.world import roadmap_json
from warehouse_env.world.roadmap_checks import ROLE_NAMES, RoadmapError, csr_arrays

__all__ = ["Roadmap", "RoadmapError"]


@dataclass(frozen=True, eq=False)
class Roadmap:
    """A directed warehouse roadmap in CSR form. Build it with :meth:`from_edges`.

    Attributes:
        name: A short name (preset or file stem).
        xy: Node coordinates in metres. # (num_nodes, 2) float64
        role: Node roles, values of :class:`NodeRole`. # (num_nodes,) int8
        indptr: CSR row pointers of the out-edges. # (num_nodes + 1,) int64
        indices: Target node of each out-edge, sorted within a row. # (num_edges,) int32
        length: Length of each out-edge in metres, > 0. # (num_edges,) float64
        sector: Sector of each storage node, -1 elsewhere or unpartitioned. # (num_nodes,) int32
        cell: Grid cell (row, col) of each node of a grid map, else None. # (num_nodes, 2) int32
        source: Where the roadmap came from (a preset name or a file path), for error messages.
    """

    name: str
    xy: np.ndarray  # (num_nodes, 2)
    role: np.ndarray  # (num_nodes,)
    indptr: np.ndarray  # (num_nodes + 1,)
    indices: np.ndarray  # (num_edges,)
    length: np.ndarray  # (num_edges,)
    sector: np.ndarray  # (num_nodes,)
    cell: np.ndarray | None = None  # (num_nodes, 2)
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("xy", "role", "indptr", "indices", "length", "sector", "cell"):
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                value.setflags(write=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_edges(
        cls,
        xy: np.ndarray,
        role: np.ndarray,
        source_nodes: np.ndarray,
        target_nodes: np.ndarray,
        length: np.ndarray | None = None,
        *,
        name: str = "roadmap",
        sector: np.ndarray | None = None,
        cell: np.ndarray | None = None,
        source: str = "",
    ) -> Roadmap:
        """Validates node and edge arrays and builds the CSR roadmap.

        Args:
            xy: Node coordinates in metres. # (num_nodes, 2)
            role: Node roles (:class:`NodeRole` values). # (num_nodes,)
            source_nodes: Tail of each directed edge. # (num_edges,)
            target_nodes: Head of each directed edge. # (num_edges,)
            length: Edge lengths in metres; Euclidean distance between the ends when None.
            name: Short name of the roadmap.
            sector: Sector label of each node (-1 = none). # (num_nodes,)
            cell: Grid cell (row, col) of each node, for grid maps. # (num_nodes, 2)
            source: Where it came from, used in error messages.

        Raises:
            RoadmapError: On any malformed array, naming the field and the first bad index.
        """
        arrays = csr_arrays(
            xy, role, source_nodes, target_nodes, length, sector=sector, cell=cell, source=source
        )
        roadmap = cls(
            name=name,
            xy=arrays.xy,
            role=arrays.role,
            indptr=arrays.indptr,
            indices=arrays.indices,
            length=arrays.length,
            sector=arrays.sector,
            cell=arrays.cell,
            source=source,
        )
        roadmap._check_sector_labels()
        return roadmap

    def with_sectors(self, sector: np.ndarray) -> Roadmap:
        """Returns a copy with new sector labels (storage nodes 0..K-1, every other node -1)."""
        sector = np.asarray(sector, dtype=np.int32)
        if sector.shape != (self.num_nodes,):
            raise RoadmapError(f"sector has shape {sector.shape}; expected ({self.num_nodes},)")
        roadmap = Roadmap(
            name=self.name,
            xy=self.xy,
            role=self.role,
            indptr=self.indptr,
            indices=self.indices,
            length=self.length,
            sector=sector,
            cell=self.cell,
            source=self.source,
        )
        roadmap._check_sector_labels()
        return roadmap

    def _check_sector_labels(self) -> None:
        if (self.sector < -1).any():
            bad = np.flatnonzero(self.sector < -1)
            raise RoadmapError(f"{self.where}node {bad[0]} has sector {self.sector[bad[0]]}", bad)
        labelled = self.sector >= 0
        if not labelled.any():
            return
        wrong = np.flatnonzero(labelled & (self.role != NodeRole.STORAGE))
        if wrong.size:
            raise RoadmapError(
                f"{self.where}node {self.describe_node(int(wrong[0]))} has sector "
                f"{self.sector[wrong[0]]} but only storage nodes belong to sectors",
                wrong,
            )
        unlabelled = np.flatnonzero((self.role == NodeRole.STORAGE) & ~labelled)
        if unlabelled.size:
            raise RoadmapError(
                f"{self.where}storage node {self.describe_node(int(unlabelled[0]))} has no sector "
                f"while others do ({unlabelled.size} unlabelled storage nodes)",
                unlabelled,
            )
        present = np.unique(self.sector[labelled])
        expected = np.arange(present.size)
        if not np.array_equal(present, expected):
            missing = np.setdiff1d(np.arange(present.max() + 1), present)
            raise RoadmapError(
                f"{self.where}sector labels must be 0..K-1 with no gaps; "
                f"missing {missing[:10].tolist()}"
            )

    # ------------------------------------------------------------------ basic facts
    @property
    def where(self) -> str:
        return f"{self.source}: " if self.source else ""

    @property
    def num_nodes(self) -> int:
        return int(self.xy.shape[0])

    @property
    def num_edges(self) -> int:
        return int(self.indices.shape[0])

    @property
    def num_sectors(self) -> int:
        return int(self.sector.max()) + 1 if self.sector.size and self.sector.max() >= 0 else 0

    @cached_property
    def edge_sources(self) -> np.ndarray:
        """Tail node of each edge, aligned with ``indices``. # (num_edges,) int32"""
        out = np.repeat(np.arange(self.num_nodes, dtype=np.int32), np.diff(self.indptr))
        out.setflags(write=False)
        return out

    @cached_property
    def padded_out_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Out-neighbours as a rectangle, for walking many paths at once.

        Returns:
            heads: # (num_nodes, max_out_degree) int64; padding repeats the node itself
            lengths: # (num_nodes, max_out_degree) float64; padding is +inf
        """
        degree = np.diff(self.indptr)
        width = max(1, int(degree.max()) if degree.size else 1)
        heads = np.repeat(np.arange(self.num_nodes, dtype=np.int64)[:, None], width, axis=1)
        lengths = np.full((self.num_nodes, width), np.inf)
        slot = np.arange(self.num_edges) - np.repeat(self.indptr[:-1], degree)
        heads[self.edge_sources, slot] = self.indices
        lengths[self.edge_sources, slot] = self.length
        heads.setflags(write=False)
        lengths.setflags(write=False)
        return heads, lengths

    def nodes_with_role(self, role: NodeRole) -> np.ndarray:
        """Indices of the nodes with ``role``, ascending. # (k,) int32"""
        return np.flatnonzero(self.role == role).astype(np.int32)

    @cached_property
    def storage_nodes(self) -> np.ndarray:
        return self.nodes_with_role(NodeRole.STORAGE)

    @cached_property
    def station_nodes(self) -> np.ndarray:
        return self.nodes_with_role(NodeRole.STATION)

    def sector_nodes(self, sector: int) -> np.ndarray:
        """Storage nodes of one sector, ascending. # (k,) int32"""
        return np.flatnonzero(self.sector == sector).astype(np.int32)

    def out_edges(self, node: int) -> tuple[np.ndarray, np.ndarray]:
        """Heads and lengths of the edges leaving ``node``."""
        lo, hi = self.indptr[node], self.indptr[node + 1]
        return self.indices[lo:hi], self.length[lo:hi]

    def describe_node(self, node: int) -> str:
        """A human description of a node for error messages: index, role and grid cell."""
        text = f"{node} ({ROLE_NAMES[NodeRole(int(self.role[node]))]}"
        if self.cell is not None:
            row, col = self.cell[node]
            text += f", row {row} col {col}"
        else:
            text += f", x={self.xy[node, 0]:g} y={self.xy[node, 1]:g}"
        return text + ")"

    def counts(self) -> dict[str, int]:
        """Node, edge, sector and role counts, as printed by ``warehouse-bench map-info``."""
        return {
            "nodes": self.num_nodes,
            "edges": self.num_edges,
            "sectors": self.num_sectors,
            "stations": int(self.station_nodes.size),
            "storage": int(self.storage_nodes.size),
            "aisle": int(np.count_nonzero(self.role == NodeRole.AISLE)),
            "highway": int(np.count_nonzero(self.role == NodeRole.HIGHWAY)),
        }

    # ------------------------------------------------------------------ graph views
    @cached_property
    def csr(self) -> sp.csr_matrix:
        """The weighted adjacency as a scipy CSR matrix (row = tail, column = head)."""
        return sp.csr_matrix(
            (self.length, self.indices, self.indptr), shape=(self.num_nodes, self.num_nodes)
        )

    @cached_property
    def csr_reversed(self) -> sp.csr_matrix:
        """The transposed adjacency: shortest paths on it are paths *to* a source."""
        return self.csr.T.tocsr()

    @cached_property
    def strong_components(self) -> np.ndarray:
        """Strongly connected component label of each node. # (num_nodes,) int32"""
        _, labels = connected_components(self.csr, directed=True, connection="strong")
        return labels.astype(np.int32)

    @cached_property
    def core_mask(self) -> np.ndarray:
        """Nodes of the strongly connected component that holds most storage and station nodes.

        Robots live on this core: every storage node and station must be in it
        (:meth:`check_connectivity`). # (num_nodes,) bool
        """
        labels = self.strong_components
        important = (self.role == NodeRole.STORAGE) | (self.role == NodeRole.STATION)
        weights = np.bincount(labels[important], minlength=labels.max() + 1)
        if weights.sum() == 0:
            weights = np.bincount(labels)
        core = int(np.argmax(weights))
        mask = labels == core
        mask.setflags(write=False)
        return mask

    def check_connectivity(self) -> None:
        """Checks that every storage node and station can reach, and be reached from, all others.

        Raises:
            RoadmapError: Naming the storage and station nodes outside the core component (the
                first ten in the message, all of them in ``error.nodes``); also when the roadmap
                has no storage node or no station.
        """
        if self.storage_nodes.size == 0:
            raise RoadmapError(f"{self.where}the roadmap has no storage node (nowhere to pick up)")
        if self.station_nodes.size == 0:
            raise RoadmapError(f"{self.where}the roadmap has no station (nowhere to drop off)")
        important = (self.role == NodeRole.STORAGE) | (self.role == NodeRole.STATION)
        stray = np.flatnonzero(important & ~self.core_mask)
        if stray.size:
            shown = ", ".join(self.describe_node(int(n)) for n in stray[:10])
            more = f" and {stray.size - 10} more" if stray.size > 10 else ""
            raise RoadmapError(
                f"{self.where}{stray.size} storage/station node(s) cannot reach or be reached from "
                f"the rest of the warehouse: {shown}{more}",
                stray,
            )

    def to_networkx(self) -> Any:
        """A ``networkx.DiGraph`` with node attributes ``x``, ``y``, ``role``, ``sector`` and edge
        attribute ``length``. For users' analysis; the package does not use it internally."""
        import networkx as nx

        graph = nx.DiGraph(name=self.name)
        for node in range(self.num_nodes):
            graph.add_node(
                node,
                x=float(self.xy[node, 0]),
                y=float(self.xy[node, 1]),
                role=ROLE_NAMES[NodeRole(int(self.role[node]))],
                sector=int(self.sector[node]),
            )
        graph.add_weighted_edges_from(
            zip(
                self.edge_sources.tolist(), self.indices.tolist(), self.length.tolist(), strict=True
            ),
            weight="length",
        )
        return graph

    # ------------------------------------------------------------------ identity
    @cached_property
    def graph_hash(self) -> str:
        """SHA-256 of the graph itself (edges and lengths): what distances depend on."""
        digest = hashlib.sha256()
        for array in (self.indptr, self.indices, self.length):
            digest.update(np.ascontiguousarray(array).tobytes())
        return digest.hexdigest()

    @cached_property
    def content_hash(self) -> str:
        """SHA-256 of everything in the roadmap: graph, coordinates, roles and sectors."""
        digest = hashlib.sha256(self.graph_hash.encode())
        for array in (self.xy, self.role, self.sector):
            digest.update(np.ascontiguousarray(array).tobytes())
        return digest.hexdigest()

    # ------------------------------------------------------------------ JSON
    def to_json_dict(self) -> dict[str, Any]:
        """The roadmap as the JSON object of :mod:`warehouse_env.world.roadmap_json`."""
        return roadmap_json.to_json_dict(self)

    def save_json(self, path: str | Path) -> None:
        """Writes the roadmap in the columnar JSON format (:mod:`.roadmap_json`)."""
        roadmap_json.write_json(self, path)

    @classmethod
    def load_json(cls, path: str | Path) -> Roadmap:
        """Reads a roadmap written by :meth:`save_json` (or by hand in that format).

        Raises:
            RoadmapError: Naming the file and the field when anything is missing or malformed.
        """
        path = Path(path)
        data = roadmap_json.read_json(path)
        return cls.from_json_dict(data, source=str(path))

    @classmethod
    def from_json_dict(cls, data: Any, source: str = "<json>") -> Roadmap:
        """The roadmap of a JSON object in the format of :mod:`warehouse_env.world.roadmap_json`.

        Raises:
            RoadmapError: Naming ``source`` and the field when anything is missing or malformed.
        """
        return cls.from_edges(**roadmap_json.from_edges_arguments(data, source))
