"""Sectors and the high-level graph ``G_H`` of the paper (section III-A, DESIGN 3.2).

Storage nodes are partitioned into ``λ`` spatially compact sectors by recursive coordinate
bisection: the set is split across its longer axis at the weighted quantile that gives each half
its share of sectors, and so on down to one sector per part (deterministic, no random draw). A
generated layout passes its shelf blocks as indivisible units, so sectors follow the shelves.
Sectors are numbered in bisection order (left before right, top before bottom).

:class:`SectorGraph` carries, for those sectors:

* ``centre``: the node nearest each sector's centroid among the reachable aisle and storage nodes;
* ``distance``: roadmap distance between centres, ``distance[i, j] = d(v_Si -> v_Sj)``;
* ``adjacency``: the paper's Eq. 1, ``A_ij = exp(-d_ij^2 / sigma^2)`` when that value is at least
  ``epsilon`` and ``i != j``, else 0. ``sigma`` defaults to the standard deviation of the
  off-diagonal distances (as in DCRNN's thresholded Gaussian kernel; 1 m when they are all equal
  or there is a single sector), ``epsilon`` to 0.1;
* ``territory``: every node's sector (that of the nearest storage node), used by the next two;
* ``flow``: a directed flow matrix. ``flow[i, j]`` is the share of the route nodes of sector
  ``i``'s round trips (centre -> each station -> centre, along shortest paths) that lie in the
  territory of sector ``j`` (nodes, not metres: the same on 1 m grids); the diagonal is zeroed and
  rows sum to 1 (or 0). It says which sectors lie downstream of ``i``'s cargo;
* ``hyperedges`` / ``incidence``: the hypergraph of DDSTGCN's dual transformation. Each edge of
  ``G_H`` (an unordered pair ``{i, j}`` with ``A_ij > 0`` or ``A_ji > 0``) is a hyperedge;
  ``incidence[v, e] = 1`` when sector ``v`` is an end of hyperedge ``e``. ``edge_distance[e]`` is
  the mean of the two directed centre distances: the distance features of the high-level roadmap;
* ``relations``: a ``(R, λ, λ)`` 0/1 tensor of relation types for the heterogeneous graph
  (diagonal 0, symmetric), in the order of ``RELATION_TYPES``:

  - ``neighbouring``: the two territories share a roadmap edge;
  - ``shared-station``: both centres have the same nearest station;
  - ``same-aisle``: a straight run of picking-face aisle cells (aisle cells beside storage) borders
    storage of both sectors;
  - ``highway-linked``: both territories hold highway cells, so the loop joins them directly
    (all zero on maps without a highway).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from warehouse_env.types import NodeRole
from warehouse_env.world.distances import DistanceTable
from warehouse_env.world.roadmap import Roadmap, RoadmapError

RELATION_TYPES = ("neighbouring", "shared-station", "same-aisle", "highway-linked")
DEFAULT_EPSILON = 0.1


def partition_storage(
    roadmap: Roadmap, num_sectors: int, groups: np.ndarray | None = None
) -> np.ndarray:
    """Splits the storage nodes into ``num_sectors`` compact sectors (module docstring).

    Args:
        roadmap: The roadmap.
        num_sectors: λ, at least 1 and at most the number of storage nodes.
        groups: Optional unit label per node (e.g. shelf block, -1 for non-storage); units are
            never split. Ignored when there are fewer units than sectors.

    Returns:
        Sector label per node: 0..λ-1 on storage nodes, -1 elsewhere. # (num_nodes,) int32
    """
    storage = roadmap.storage_nodes
    if not isinstance(num_sectors, int | np.integer) or num_sectors < 1:
        raise ValueError(f"the number of sectors must be a positive integer; got {num_sectors!r}")
    if num_sectors > storage.size:
        raise ValueError(
            f"{roadmap.where}cannot make {num_sectors} sectors from {storage.size} storage nodes"
        )
    unit_of = np.arange(storage.size)
    if groups is not None:
        labels = np.asarray(groups)[storage]
        _, unit_of = np.unique(labels, return_inverse=True)
        if unit_of.max() + 1 < num_sectors:
            unit_of = np.arange(storage.size)
    num_units = int(unit_of.max()) + 1
    weight = np.bincount(unit_of, minlength=num_units).astype(np.float64)
    xy = roadmap.xy[storage]
    centroid = np.stack(
        [np.bincount(unit_of, weights=xy[:, k], minlength=num_units) / weight for k in (0, 1)],
        axis=1,
    )
    unit_sector = np.empty(num_units, dtype=np.int64)
    _bisect(np.arange(num_units), num_sectors, centroid, weight, unit_sector, offset=0)
    labels_out = np.full(roadmap.num_nodes, -1, dtype=np.int32)
    labels_out[storage] = unit_sector[unit_of]
    return labels_out


def _bisect(
    units: np.ndarray,
    k: int,
    centroid: np.ndarray,
    weight: np.ndarray,
    out: np.ndarray,
    offset: int,
) -> None:
    if k == 1:
        out[units] = offset
        return
    pts = centroid[units]
    spread = pts.max(axis=0) - pts.min(axis=0)
    axis = 0 if spread[0] >= spread[1] else 1
    order = np.lexsort((units, pts[:, 1 - axis], pts[:, axis]))
    ordered = units[order]
    k_left = k // 2
    cum = np.cumsum(weight[ordered])
    goal = cum[-1] * k_left / k
    # Each side keeps at least as many units as the sectors it must form.
    cut = int(np.argmin(np.abs(cum - goal))) + 1
    cut = min(max(cut, k_left), ordered.size - (k - k_left))
    _bisect(ordered[:cut], k_left, centroid, weight, out, offset)
    _bisect(ordered[cut:], k - k_left, centroid, weight, out, offset + k_left)


def sector_centres(roadmap: Roadmap) -> np.ndarray:
    """Per sector, the reachable aisle or storage node nearest its centroid. # (λ,) int32"""
    if roadmap.num_sectors == 0:
        raise RoadmapError(f"{roadmap.where}the roadmap has no sectors; partition it first")
    eligible = roadmap.core_mask & (
        (roadmap.role == NodeRole.AISLE) | (roadmap.role == NodeRole.STORAGE)
    )
    candidates = np.flatnonzero(eligible)
    centroids = sector_centroids(roadmap)
    d2 = ((roadmap.xy[candidates][None, :, :] - centroids[:, None, :]) ** 2).sum(axis=2)
    return candidates[np.argmin(d2, axis=1)].astype(np.int32)


def sector_centroids(roadmap: Roadmap) -> np.ndarray:
    """Mean coordinates of each sector's storage nodes. # (λ, 2) float64"""
    storage = roadmap.storage_nodes
    labels = roadmap.sector[storage]
    counts = np.bincount(labels, minlength=roadmap.num_sectors).astype(np.float64)
    return np.stack(
        [
            np.bincount(labels, weights=roadmap.xy[storage, k], minlength=roadmap.num_sectors)
            / counts
            for k in (0, 1)
        ],
        axis=1,
    )


def gaussian_adjacency(distance: np.ndarray, sigma: float, epsilon: float) -> np.ndarray:
    """The paper's Eq. 1: ``A_ij = exp(-d_ij^2 / sigma^2)``, kept when >= epsilon and i != j.

    Args:
        distance: Pairwise distances ``d_ij`` (inf = unreachable -> 0). # (λ, λ)
        sigma: Normalisation parameter, > 0.
        epsilon: Sparsity threshold in [0, 1].
    """
    distance = np.asarray(distance, dtype=np.float64)
    if distance.ndim != 2 or distance.shape[0] != distance.shape[1]:
        raise ValueError(f"distance must be a square matrix; got shape {distance.shape}")
    if not sigma > 0 or not np.isfinite(sigma):
        raise ValueError(f"sigma must be a finite number > 0; got {sigma}")
    if not 0 <= epsilon <= 1:
        raise ValueError(f"epsilon must lie in [0, 1]; got {epsilon}")
    with np.errstate(over="ignore"):
        weights = np.exp(-(distance**2) / sigma**2)
    weights[weights < epsilon] = 0.0
    np.fill_diagonal(weights, 0.0)
    return weights


@dataclass(frozen=True, eq=False)
class SectorGraph:
    """The high-level graph ``G_H`` over the sectors (see the module docstring).

    Attributes:
        centre: Centre node of each sector. # (λ,) int32
        centroid: Centroid of each sector's storage nodes, metres. # (λ, 2) float64
        size: Storage nodes per sector. # (λ,) int64
        distance: Roadmap distance centre i -> centre j, metres. # (λ, λ) float64
        sigma: Eq. 1's sigma.
        epsilon: Eq. 1's epsilon.
        adjacency: Eq. 1's A. # (λ, λ) float64
        territory: Sector of every node (nearest storage node). # (num_nodes,) int32
        flow: Directed flow matrix, rows sum to 1 or 0. # (λ, λ) float64
        hyperedges: Sector pairs (i < j) forming the hyperedges. # (γ, 2) int32
        incidence: Hypergraph incidence H. # (λ, γ) float32
        edge_distance: Mean centre distance of each hyperedge. # (γ,) float64
        relation_names: Names of the relation types, ``RELATION_TYPES``.
        relations: Relation-type tensor. # (R, λ, λ) float32
        nearest_station: Nearest station node to each centre. # (λ,) int32
    """

    centre: np.ndarray
    centroid: np.ndarray
    size: np.ndarray
    distance: np.ndarray
    sigma: float
    epsilon: float
    adjacency: np.ndarray
    territory: np.ndarray
    flow: np.ndarray
    hyperedges: np.ndarray
    incidence: np.ndarray
    edge_distance: np.ndarray
    relation_names: tuple[str, ...]
    relations: np.ndarray
    nearest_station: np.ndarray

    @property
    def num_sectors(self) -> int:
        return int(self.centre.size)

    @property
    def num_hyperedges(self) -> int:
        return int(self.hyperedges.shape[0])

    @classmethod
    def build(
        cls,
        roadmap: Roadmap,
        table: DistanceTable,
        *,
        sigma: float | None = None,
        epsilon: float = DEFAULT_EPSILON,
        centre: np.ndarray | None = None,
    ) -> SectorGraph:
        """Computes ``G_H`` for a partitioned roadmap.

        Args:
            roadmap: A roadmap with sector labels.
            table: A distance table whose targets include the centres and the stations.
            sigma: Eq. 1's sigma; the standard deviation of the off-diagonal centre distances
                when None.
            epsilon: Eq. 1's threshold.
            centre: Centre nodes; :func:`sector_centres` when None.
        """
        centre = sector_centres(roadmap) if centre is None else np.asarray(centre, dtype=np.int32)
        lam = roadmap.num_sectors
        distance = table.matrix(centre, centre)
        np.fill_diagonal(distance, 0.0)
        if sigma is None:
            off = distance[~np.eye(lam, dtype=bool)]
            off = off[np.isfinite(off)]
            sigma = float(off.std()) if off.size and off.std() > 0 else 1.0
        adjacency = gaussian_adjacency(distance, sigma, epsilon)
        territory = _territories(roadmap)
        flow = _flow_matrix(roadmap, centre, territory, lam)
        pairs = np.argwhere(np.triu((adjacency > 0) | (adjacency.T > 0), k=1)).astype(np.int32)
        incidence = np.zeros((lam, pairs.shape[0]), dtype=np.float32)
        incidence[pairs[:, 0], np.arange(pairs.shape[0])] = 1.0
        incidence[pairs[:, 1], np.arange(pairs.shape[0])] = 1.0
        edge_distance = 0.5 * (
            distance[pairs[:, 0], pairs[:, 1]] + distance[pairs[:, 1], pairs[:, 0]]
        )
        stations = roadmap.station_nodes
        to_station = table.matrix(centre, stations)  # (λ, n_stations)
        nearest = stations[np.argmin(to_station, axis=1)]
        relations = np.stack(
            [
                _neighbouring(roadmap, territory, lam),
                _same_value(nearest),
                _same_aisle(roadmap, lam),
                _highway_linked(roadmap, territory, lam),
            ]
        ).astype(np.float32)
        sizes = np.bincount(roadmap.sector[roadmap.storage_nodes], minlength=lam)
        graph = cls(
            centre=centre,
            centroid=sector_centroids(roadmap),
            size=sizes,
            distance=distance,
            sigma=float(sigma),
            epsilon=float(epsilon),
            adjacency=adjacency,
            territory=territory,
            flow=flow,
            hyperedges=pairs,
            incidence=incidence,
            edge_distance=edge_distance,
            relation_names=RELATION_TYPES,
            relations=relations,
            nearest_station=nearest.astype(np.int32),
        )
        for value in vars(graph).values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        return graph


def _territories(roadmap: Roadmap) -> np.ndarray:
    storage = roadmap.storage_nodes
    tree = cKDTree(roadmap.xy[storage])
    _, nearest = tree.query(roadmap.xy, k=1)
    return roadmap.sector[storage[nearest]].astype(np.int32)


def _flow_matrix(
    roadmap: Roadmap, centre: np.ndarray, territory: np.ndarray, lam: int
) -> np.ndarray:
    """Share of each sector's station round trips that runs through each territory."""
    stations = roadmap.station_nodes
    flow = np.zeros((lam, lam))
    onehot = np.zeros((roadmap.num_nodes + 1, lam))
    onehot[np.arange(roadmap.num_nodes), territory] = 1.0
    for graph in (roadmap.csr, roadmap.csr_reversed):
        # Forward trees give centre -> station routes; trees on the reversed graph give
        # station -> centre routes. Either way, count each route's nodes per territory.
        _, pred = dijkstra(graph, directed=True, indices=centre, return_predecessors=True)
        for i in range(lam):
            counts = _path_sums(pred[i], onehot, roadmap.num_nodes)
            flow[i] += counts[stations].sum(axis=0)
    np.fill_diagonal(flow, 0.0)
    totals = flow.sum(axis=1, keepdims=True)
    return np.divide(flow, totals, out=np.zeros_like(flow), where=totals > 0)


def _path_sums(pred: np.ndarray, onehot: np.ndarray, n: int) -> np.ndarray:
    """For every node, the sum of ``onehot`` over its path to the tree root (pointer doubling)."""
    parent = np.where(pred < 0, n, pred).astype(np.int64)
    parent = np.append(parent, n)  # the sentinel n is its own parent and sums to zero
    sums = onehot.copy()
    ancestor = parent.copy()
    while (ancestor[:n] != n).any():
        sums = sums + sums[ancestor]
        sums[n] = 0.0
        ancestor = ancestor[ancestor]
    return sums[:n]


def _pairs_to_relation(a: np.ndarray, b: np.ndarray, lam: int) -> np.ndarray:
    rel = np.zeros((lam, lam))
    ok = (a >= 0) & (b >= 0) & (a != b)
    rel[a[ok], b[ok]] = 1.0
    rel[b[ok], a[ok]] = 1.0
    return rel


def _neighbouring(roadmap: Roadmap, territory: np.ndarray, lam: int) -> np.ndarray:
    return _pairs_to_relation(territory[roadmap.edge_sources], territory[roadmap.indices], lam)


def _same_value(values: np.ndarray) -> np.ndarray:
    rel = (values[:, None] == values[None, :]).astype(np.float64)
    np.fill_diagonal(rel, 0.0)
    return rel


def _same_aisle(roadmap: Roadmap, lam: int) -> np.ndarray:
    src, dst = roadmap.edge_sources, roadmap.indices
    storage_edge = (roadmap.role[src] == NodeRole.AISLE) & (roadmap.role[dst] == NodeRole.STORAGE)
    face = np.zeros(roadmap.num_nodes, dtype=bool)
    face[src[storage_edge]] = True
    # Sectors each face cell borders. # (num_nodes, λ)
    borders = sp.csr_matrix(
        (np.ones(storage_edge.sum()), (src[storage_edge], roadmap.sector[dst[storage_edge]])),
        shape=(roadmap.num_nodes, lam),
    )
    borders.data[:] = 1.0
    rel = np.zeros((lam, lam))
    dx = roadmap.xy[dst, 0] - roadmap.xy[src, 0]
    dy = roadmap.xy[dst, 1] - roadmap.xy[src, 1]
    for straight in (dy == 0, dx == 0):
        keep = straight & face[src] & face[dst]
        runs_graph = sp.csr_matrix(
            (np.ones(keep.sum()), (src[keep], dst[keep])), shape=(roadmap.num_nodes,) * 2
        )
        _, run = connected_components(runs_graph, directed=False)
        members = sp.csr_matrix(
            (np.ones(int(face.sum())), (run[face], np.flatnonzero(face))),
            shape=(int(run.max()) + 1, roadmap.num_nodes),
        )
        touch = (members @ borders).toarray() > 0  # (runs, λ)
        rel = np.maximum(rel, (touch.T.astype(float) @ touch.astype(float)) > 0)
    np.fill_diagonal(rel, 0.0)
    return rel


def _highway_linked(roadmap: Roadmap, territory: np.ndarray, lam: int) -> np.ndarray:
    highway = roadmap.role == NodeRole.HIGHWAY
    on_loop = np.zeros(lam, dtype=bool)
    on_loop[np.unique(territory[highway])] = True
    rel = (on_loop[:, None] & on_loop[None, :]).astype(np.float64)
    np.fill_diagonal(rel, 0.0)
    return rel
