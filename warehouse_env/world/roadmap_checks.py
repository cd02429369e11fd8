"""The checks a roadmap's node and edge arrays pass before they become a roadmap, and their error.

:meth:`Roadmap.from_edges <warehouse_env.world.roadmap.Roadmap.from_edges>` takes arrays from
anywhere (a generated layout, a ``.map`` file, a JSON file, a user's own tool); :func:`csr_arrays`
checks them (shapes, roles, node indices, self-loops, lengths, duplicate edges, sector and cell
shapes) and sorts the edges into CSR form, naming the field and the first bad index when anything
is wrong. It lives apart from the roadmap type so that the JSON format
(:mod:`warehouse_env.world.roadmap_json`) can raise the same :class:`RoadmapError` and name roles
the same way without importing the type; both are re-exported by :mod:`warehouse_env.world.roadmap`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from warehouse_env.types import NodeRole

__all__ = ["ROLE_BY_NAME", "ROLE_NAMES", "CsrArrays", "RoadmapError", "csr_arrays"]

ROLE_NAMES = {role: role.name.lower() for role in NodeRole}
ROLE_BY_NAME = {name: role for role, name in ROLE_NAMES.items()}


class RoadmapError(ValueError):
    """A roadmap that cannot be used: bad arrays, bad JSON, or unreachable storage/stations.

    Attributes:
        nodes: The offending node indices, when the error is about particular nodes.
    """

    def __init__(self, message: str, nodes: np.ndarray | None = None) -> None:
        super().__init__(message)
        self.nodes = np.zeros(0, dtype=np.int64) if nodes is None else np.asarray(nodes)


class CsrArrays(NamedTuple):
    """A roadmap's checked arrays in CSR form, the fields of :class:`.roadmap.Roadmap`."""

    xy: np.ndarray  # (num_nodes, 2) float64
    role: np.ndarray  # (num_nodes,) int8
    indptr: np.ndarray  # (num_nodes + 1,) int64
    indices: np.ndarray  # (num_edges,) int32
    length: np.ndarray  # (num_edges,) float64
    sector: np.ndarray  # (num_nodes,) int32
    cell: np.ndarray | None  # (num_nodes, 2) int32


def csr_arrays(
    xy: np.ndarray,
    role: np.ndarray,
    source_nodes: np.ndarray,
    target_nodes: np.ndarray,
    length: np.ndarray | None = None,
    *,
    sector: np.ndarray | None = None,
    cell: np.ndarray | None = None,
    source: str = "",
) -> CsrArrays:
    """Checks node and edge arrays and sorts the edges into CSR form.

    The arguments are those of :meth:`Roadmap.from_edges
    <warehouse_env.world.roadmap.Roadmap.from_edges>`; sector labels are checked against the
    roles there, once the roadmap can describe its nodes.

    Raises:
        RoadmapError: On any malformed array, naming the field and the first bad index.
    """
    where = f"{source}: " if source else ""
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise RoadmapError(
            f"{where}node coordinates must have shape (num_nodes, 2); got {xy.shape}"
        )
    num_nodes = xy.shape[0]
    if num_nodes == 0:
        raise RoadmapError(f"{where}the roadmap has no nodes")
    _check_finite(xy, "node coordinates", where)
    role = np.asarray(role)
    if role.shape != (num_nodes,):
        raise RoadmapError(f"{where}role has shape {role.shape}; expected ({num_nodes},)")
    valid_roles = np.array([int(r) for r in NodeRole])
    bad = np.flatnonzero(~np.isin(role, valid_roles))
    if bad.size:
        raise RoadmapError(
            f"{where}node {bad[0]} has role {role[bad[0]].item()!r}; expected one of "
            f"{[int(r) for r in NodeRole]} ({', '.join(ROLE_NAMES.values())})",
            bad,
        )
    role = role.astype(np.int8)
    src = np.asarray(source_nodes)
    dst = np.asarray(target_nodes)
    if src.shape != dst.shape or src.ndim != 1:
        raise RoadmapError(
            f"{where}edge sources {src.shape} and targets {dst.shape} must be 1-D of equal length"
        )
    for label, ends in (("source", src), ("target", dst)):
        if ends.size and not np.issubdtype(ends.dtype, np.integer):
            raise RoadmapError(f"{where}edge {label}s must be integers; got dtype {ends.dtype}")
        bad = np.flatnonzero((ends < 0) | (ends >= num_nodes))
        if bad.size:
            raise RoadmapError(
                f"{where}edge {bad[0]} has {label} {ends[bad[0]]}, not a node index "
                f"(0..{num_nodes - 1})"
            )
    src = src.astype(np.int64)
    dst = dst.astype(np.int64)
    loops = np.flatnonzero(src == dst)
    if loops.size:
        raise RoadmapError(f"{where}edge {loops[0]} is a self-loop at node {src[loops[0]]}")
    if length is None:
        length = np.linalg.norm(xy[dst] - xy[src], axis=1)
    length = np.asarray(length, dtype=np.float64)
    if length.shape != src.shape:
        raise RoadmapError(f"{where}length has shape {length.shape}; expected {src.shape}")
    bad = np.flatnonzero(~np.isfinite(length) | (length <= 0))
    if bad.size:
        raise RoadmapError(
            f"{where}edge {bad[0]} ({src[bad[0]]} -> {dst[bad[0]]}) has length "
            f"{length[bad[0]]}; lengths must be finite and > 0"
        )
    order = np.lexsort((dst, src))
    src, dst, length = src[order], dst[order], length[order]
    dup = np.flatnonzero((src[1:] == src[:-1]) & (dst[1:] == dst[:-1]))
    if dup.size:
        raise RoadmapError(
            f"{where}the edge {src[dup[0]]} -> {dst[dup[0]]} is listed more than once"
        )
    indptr = np.zeros(num_nodes + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=num_nodes), out=indptr[1:])
    if sector is None:
        sector = np.full(num_nodes, -1, dtype=np.int32)
    sector = np.asarray(sector)
    if sector.shape != (num_nodes,):
        raise RoadmapError(f"{where}sector has shape {sector.shape}; expected ({num_nodes},)")
    sector = sector.astype(np.int32)
    if cell is not None:
        cell = np.asarray(cell, dtype=np.int32)
        if cell.shape != (num_nodes, 2):
            raise RoadmapError(f"{where}cell has shape {cell.shape}; expected ({num_nodes}, 2)")
    return CsrArrays(
        xy=xy,
        role=role,
        indptr=indptr,
        indices=dst.astype(np.int32),
        length=length,
        sector=sector,
        cell=cell,
    )


def _check_finite(values: np.ndarray, label: str, where: str) -> None:
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        raise RoadmapError(f"{where}{label} at {tuple(bad[0].tolist())} is not finite")
