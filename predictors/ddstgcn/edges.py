"""The edges of DDSTGCN's two graphs, and the node-edge incidence that links them.

The graph branch runs over every positive entry of the adjacency (:func:`positive_edges`), the
hypergraph branch over the top-k neighbours of every node plus self-loops (:func:`topk_edges`,
the reference's ``load_hadj``); :func:`node_edge_incidence` is the graph's ``(nodes, edges)``
incidence ``M``, whose transpose is the dual hypergraph's. See :mod:`predictors.ddstgcn.model`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from predictors.graph_ops import validate_adjacency

__all__ = ["node_edge_incidence", "positive_edges", "topk_edges"]


def _as_float32_adjacency(adjacency: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """The validated adjacency as float32 (what a checkpoint stores), diagonal included."""
    return validate_adjacency(adjacency).astype(np.float32)


def topk_edges(adjacency: npt.ArrayLike, k: int) -> npt.NDArray[np.int64]:
    """The edges of the dual hypergraph: top-k neighbours of every node plus self-loops.

    An off-diagonal edge ``(i, j)`` with ``a_ij > 0`` is kept when ``j`` is among the ``k``
    largest entries of row ``i`` (the strongest out-neighbours of ``i``) or ``i`` among the
    ``k`` largest entries of column ``j`` (the strongest in-neighbours of ``j``), as in the
    reference's ``load_hadj``; ties go to the lower index. Every node also gets its self-loop
    ``(i, i)``. The diagonal of ``adjacency`` is ignored for the selection.

    Args:
        adjacency: ``(N, N)`` non-negative adjacency (asymmetric and zero rows allowed).
        k: Neighbours kept per node and direction, >= 1.

    Returns:
        ``(E, 2)`` int64 rows ``(i, j)`` in row-major order, ``N <= E``.

    Raises:
        ValueError: If ``k < 1`` or the adjacency is invalid.
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    a = _as_float32_adjacency(adjacency)
    n = a.shape[0]
    off = a.copy()
    np.fill_diagonal(off, 0.0)
    keep = np.zeros((n, n), dtype=bool)
    for i in range(n):
        row = np.argsort(-off[i], kind="stable")[:k]  # the k strongest out-neighbours of i
        keep[i, row] |= off[i, row] > 0
        col = np.argsort(-off[:, i], kind="stable")[:k]  # the k strongest in-neighbours of i
        keep[col, i] |= off[col, i] > 0
    np.fill_diagonal(keep, True)
    rows, cols = np.nonzero(keep)  # row-major
    return np.stack([rows, cols], axis=1).astype(np.int64)


def positive_edges(adjacency: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Every ``(i, j)`` with ``a_ij > 0`` (diagonal included), row-major. # (E, 2) int64"""
    a = _as_float32_adjacency(adjacency)
    rows, cols = np.nonzero(a > 0)
    return np.stack([rows, cols], axis=1).astype(np.int64)


def node_edge_incidence(edges: npt.ArrayLike, num_nodes: int) -> npt.NDArray[np.float32]:
    """The graph's node-edge incidence ``M``: ``M[i, e] = M[j, e] = 1`` for edge ``e = (i, j)``.

    A self-loop ``(i, i)`` has a single 1. The dual hypergraph's incidence is ``M^T``
    (vertices = edges, hyperedges = nodes).

    Args:
        edges: ``(E, 2)`` integer rows ``(i, j)``.
        num_nodes: ``N``.

    Returns:
        ``(N, E)`` float32 0/1 matrix.
    """
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    m = np.zeros((num_nodes, e.shape[0]), dtype=np.float32)
    index = np.arange(e.shape[0])
    m[e[:, 0], index] = 1.0
    m[e[:, 1], index] = 1.0
    return m
