"""The hypergraph part of TDTGCN (paper Sec. IV-A, Eq. 7, after DDSTGCN's dual transformation).

* :func:`incidence_pairs`: every ordered pair of ends of each hyperedge, built once from ``H``.
* :class:`HypergraphConv`: the diffusion hypergraph convolution (Eq. 7).
* :class:`DualHypergraphGCN`: the dual transformation (nodes -> hyperedges -> nodes) around it.

Both only ever apply ``(N, N)`` operators to the node features. The products over the
hyperedges (``H Psi^i H^T``, ``(W' ⊙ H) (W ⊙ H)^T``) are summed per hyperedge from the nonzeros
of ``H`` (:class:`IncidencePairs`), ``O(nnz)``, rather than by dense ``(N, E)`` matrix products,
and the linear edge map of the dual transformation is moved to the node side, so that no
``(batch, channels, hyperedges, frames)`` tensor is ever built. This is the same linear map as
the edge-level formulation (equal up to float round-off; tests compare the two).

On large sparse graphs (:data:`~predictors.graph_ops.SPARSE_MIN_NODES` sectors or more, at most
:data:`~predictors.graph_ops.SPARSE_MAX_DENSITY` of the ``(N, N)`` entries between ends of a
hyperedge) those operators are applied by their nonzeros (:class:`PairPattern`,
:func:`~predictors.sparse_products.matmul_nodes`, gradients for the values) instead of as dense
``(N, N)`` products: the same sums up to float round-off; smaller graphs keep the dense
products, bit for bit as before.

Every tensor is laid out ``(batch, channels, nodes, frames)`` unless said otherwise.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from predictors.graph_ops import SPARSE_MAX_DENSITY, SPARSE_MIN_NODES, diffuse
from predictors.sparse_products import SparseMatrix, SparsePattern, matmul_nodes

__all__ = [
    "DualHypergraphGCN",
    "GraphTensors",
    "HypergraphConv",
    "IncidencePairs",
    "PairPattern",
    "incidence_pairs",
    "pair_pattern",
]


class IncidencePairs(NamedTuple):
    """Every ordered pair ``(u, v)`` of ends of a hyperedge ``e`` (``u = v`` included).

    With ``k_u``, ``k_v`` the indices of the nonzeros ``(u, e)``, ``(v, e)`` of ``H`` in
    ``np.nonzero`` (row-major) order, ``(A B^T)[u, v] = sum over the pairs of A[u, e] B[v, e]``
    for any ``A``, ``B`` with the sparsity of ``H``.

    Attributes:
        rows: ``u``. # (P,) int64
        cols: ``v``. # (P,) int64
        edges: ``e``. # (P,) int64
        nz_rows: ``k_u``. # (P,) int64
        nz_cols: ``k_v``. # (P,) int64
    """

    rows: torch.Tensor
    cols: torch.Tensor
    edges: torch.Tensor
    nz_rows: torch.Tensor
    nz_cols: torch.Tensor


def incidence_pairs(incidence: np.ndarray) -> IncidencePairs:
    """The :class:`IncidencePairs` of ``H`` (``(N, E)``, any number of ends per hyperedge)."""
    rows, cols = np.nonzero(incidence)  # (nnz,) each, row-major
    order = np.argsort(cols, kind="stable")  # nonzeros grouped by hyperedge
    size = np.bincount(cols, minlength=incidence.shape[1])  # (E,) ends per hyperedge
    first = np.concatenate([[0], np.cumsum(size)[:-1]])  # (E,) group start in ``order``
    group_size = size[cols[order]]  # (nnz,) size of each nonzero's group
    left = np.repeat(order, group_size)  # (P,) k_u
    start = np.repeat(first[cols[order]], group_size)  # (P,)
    within = np.arange(left.size) - np.repeat(np.cumsum(group_size) - group_size, group_size)
    right = order[start + within]  # (P,) k_v
    as_long = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.int64))  # noqa: E731
    return IncidencePairs(
        rows=as_long(rows[left]),
        cols=as_long(rows[right]),
        edges=as_long(cols[left]),
        nz_rows=as_long(left),
        nz_cols=as_long(right),
    )


def pair_sum(values: torch.Tensor, pairs: IncidencePairs, num_nodes: int) -> torch.Tensor:
    """The ``(N, N)`` matrix with ``values`` summed at ``(pairs.rows, pairs.cols)``."""
    out = values.new_zeros(num_nodes, num_nodes)
    return out.index_put((pairs.rows, pairs.cols), values, accumulate=True)


class PairPattern(nn.Module):
    """The distinct ``(u, v)`` of the :class:`IncidencePairs` as a sparse ``(N, N)`` pattern.

    Several hyperedges may join the same ``(u, v)``; :meth:`matrix` sums their values, as
    :func:`pair_sum` does densely. Non-persistent buffers: no ``state_dict`` keys.

    Args:
        rows: ``u`` of every pair. # (P,)
        cols: ``v`` of every pair. # (P,)
        num_nodes: ``N``.
    """

    slot: torch.Tensor

    def __init__(self, rows: np.ndarray, cols: np.ndarray, num_nodes: int) -> None:
        super().__init__()
        keys, slot = np.unique(rows * num_nodes + cols, return_inverse=True)  # row-major
        self.pattern = SparsePattern(keys // num_nodes, keys % num_nodes, (num_nodes, num_nodes))
        self.register_buffer("slot", torch.from_numpy(slot.astype(np.int64)), persistent=False)

    @property
    def nnz(self) -> int:
        """The distinct ``(u, v)``."""
        return int(self.pattern.rows.numel())

    def matrix(self, values: torch.Tensor) -> SparseMatrix:
        """The ``(N, N)`` matrix with the pairs' ``values`` # (P,) summed per ``(u, v)``."""
        summed = values.new_zeros(self.nnz).index_add(0, self.slot, values)
        return self.pattern.matrix(summed)


def pair_pattern(pairs: IncidencePairs, num_nodes: int) -> PairPattern | None:
    """The :class:`PairPattern` of ``pairs`` when sparse products pay (module docstring)."""
    if num_nodes < SPARSE_MIN_NODES:
        return None
    rows, cols = pairs.rows.cpu().numpy(), pairs.cols.cpu().numpy()
    pattern = PairPattern(rows, cols, num_nodes)
    if pattern.nnz > SPARSE_MAX_DENSITY * num_nodes * num_nodes:
        return None
    return pattern.to(pairs.rows.device)


class GraphTensors(NamedTuple):
    """The graph matrices of one forward pass, handed to every block.

    Attributes:
        supports: ``[P_f, P_b]`` and ``A_adp`` for the D-GCN (each (N, N)); empty when off.
        incidence: ``H``. # (N, E)
        edge_rows: Node of each nonzero of ``H``. # (nnz,)
        edge_cols: Hyperedge of each nonzero of ``H``. # (nnz,)
        edge_distance: ``X_dist``. # (E,)
        relation_transitions: One transition per relation type: a (R, N, N) tensor, or on large
            sparse graphs a list of R (N, N), the sparse ones as CSR.
        pairs: The ordered end pairs of every hyperedge (:func:`incidence_pairs`), or None
            (then rebuilt from ``incidence`` where needed).
        pair_pattern: The pairs as a sparse pattern (the hypergraph operators applied by their
            nonzeros), or None (dense products).
    """

    supports: list[torch.Tensor]
    incidence: torch.Tensor
    edge_rows: torch.Tensor
    edge_cols: torch.Tensor
    edge_distance: torch.Tensor
    relation_transitions: torch.Tensor | list[torch.Tensor]
    pairs: IncidencePairs | None = None
    pair_pattern: PairPattern | None = None


class HypergraphConv(nn.Module):
    """Diffusion hypergraph convolution, Eq. 7 of the paper.

    ``DH-GCN(X) = sum_{i=0..K} (Dv^-1/2 H Psi_adp^i De^-1/2 H^T Dv^-1/2) X Theta_h^i`` with
    ``Dv = diag(H 1)`` (node degrees), ``De = diag(H^T 1)`` (edge degrees, 2 for a pair; the
    paper's ``De^-1/2``, as printed) and ``Psi_adp = diag(psi)`` a learnable diagonal (``psi``
    initialised to ones; ``Psi^i`` its ``i``-th power, ``Psi^0 = I``). The ``K + 1`` terms
    ``M_i X`` are concatenated on the channel axis and mixed by one 1x1 convolution (the
    ``Theta_h^i``, with a bias). Zero degrees give zero rows (no NaN).

    Args:
        c_in: Input channels.
        c_out: Output channels.
        num_edges: ``E``, the hyperedges.
        order: ``K``.
    """

    def __init__(self, c_in: int, c_out: int, num_edges: int, order: int) -> None:
        super().__init__()
        self.order = order
        self.psi = nn.Parameter(torch.ones(num_edges))  # diagonal of Psi_adp (E,)
        self.theta = nn.Conv2d(c_in * (order + 1), c_out, kernel_size=1)

    def operators(
        self, incidence: torch.Tensor, pairs: IncidencePairs | None = None
    ) -> torch.Tensor:
        """``M_i = Dv^-1/2 H Psi^i De^-1/2 H^T Dv^-1/2`` for ``i = 0..K`` # (K + 1, N, N).

        Summed per hyperedge over ``pairs`` (built from ``incidence`` when not given).
        """
        if pairs is None:
            pairs = incidence_pairs(incidence.detach().cpu().numpy())
            pairs = IncidencePairs(*(p.to(incidence.device) for p in pairs))
        base, psi = self._pair_values(incidence, pairs)
        n = incidence.shape[0]
        return torch.stack([pair_sum(base * psi**i, pairs, n) for i in range(self.order + 1)])

    def _pair_values(
        self, incidence: torch.Tensor, pairs: IncidencePairs
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per pair: ``Dv^-1/2 H De^-1/2 H^T Dv^-1/2`` and the pair's ``psi``. # (P,) each"""
        dv = incidence.sum(1)  # (N,)
        de = incidence.sum(0)  # (E,)
        dv_is = torch.where(dv > 0, dv.clamp_min(1e-12).rsqrt(), torch.zeros_like(dv))
        de_is = torch.where(de > 0, de.clamp_min(1e-12).rsqrt(), torch.zeros_like(de))
        h_u = incidence[pairs.rows, pairs.edges]  # (P,) H[u, e]
        h_v = incidence[pairs.cols, pairs.edges]  # (P,) H[v, e]
        base = dv_is[pairs.rows] * h_u * de_is[pairs.edges] * h_v * dv_is[pairs.cols]  # (P,)
        return base, self.psi[pairs.edges]

    def forward(
        self,
        x: torch.Tensor,
        incidence: torch.Tensor,
        pairs: IncidencePairs | None = None,
        pattern: PairPattern | None = None,
    ) -> torch.Tensor:
        """``x`` (B, C_in, N, T), ``incidence`` (N, E) -> (B, C_out, N, T); with ``pattern``
        (and ``pairs``) the ``M_i`` are applied by their nonzeros."""
        if pattern is not None:
            if pairs is None:
                raise ValueError("HypergraphConv: a sparse pattern needs its pairs")
            base, psi = self._pair_values(incidence, pairs)
            terms = torch.stack(
                [matmul_nodes(pattern.matrix(base * psi**i), x) for i in range(self.order + 1)],
                dim=1,
            )  # (B, K + 1, C, N, T)
        else:
            ops = self.operators(incidence, pairs)  # (K + 1, N, N)
            terms = torch.einsum("kij,bcjt->bkcit", ops, x)  # (B, K + 1, C, N, T)
        b, k, c, n, t = terms.shape
        return self.theta(terms.reshape(b, k * c, n, t))


class DualHypergraphGCN(nn.Module):
    """Dual transformation (after DDSTGCN) around the hypergraph convolution (Sec. IV-A).

    ``G_H -> hypergraph``: each hyperedge's feature is the weighted sum of its two ends,
    ``X_e = (W ⊙ H)^T X`` (``W`` learnable on the nonzeros of ``H``, initialised to ``1 / De``:
    the mean of the ends), concatenated with the edge distance ``X_dist`` (the paper's ``⊕``)
    and mapped back to ``C`` channels by a 1x1 convolution. ``hypergraph -> G_H``: ``X_h =
    (W' ⊙ H) X_e`` (``W'`` initialised to ``1 / Dv``: the mean over a node's hyperedges), then
    :class:`HypergraphConv` (Eq. 7) and dropout. (The paper's transposes are read so that the
    shapes agree: node features are ``(N, C)``, edge features ``(E, C)``.)

    The 1x1 edge map ``edge_mlp(X_e ⊕ X_dist) = W_x X_e + w_d X_dist + b`` is linear, so
    ``X_h = W_x (A X) + w_d (W' ⊙ H) X_dist + b (W' ⊙ H) 1`` with the node operator
    ``A = (W' ⊙ H)(W ⊙ H)^T`` (``(N, N)``, summed per hyperedge): this is how :meth:`forward`
    computes it; :meth:`to_edges` gives the edge features themselves.

    Args:
        channels: Channels in and out.
        incidence: ``H`` (numpy, for the sizes and the initial weights). # (N, E)
        order: ``K`` of Eq. 7.
        dropout: Dropout probability on the output.
    """

    def __init__(self, channels: int, incidence: np.ndarray, order: int, dropout: float) -> None:
        super().__init__()
        rows, cols = np.nonzero(incidence)
        dv = incidence.sum(1)
        de = incidence.sum(0)
        self.channels = channels
        self.num_edges = incidence.shape[1]
        self.w_in = nn.Parameter(torch.from_numpy((1.0 / de[cols]).astype(np.float32)))  # (nnz,)
        self.w_out = nn.Parameter(torch.from_numpy((1.0 / dv[rows]).astype(np.float32)))
        self.edge_mlp = nn.Conv2d(channels + 1, channels, kernel_size=1)
        self.conv = HypergraphConv(channels, channels, self.num_edges, order)
        self.dropout = nn.Dropout(dropout)

    def _dense(self, values: torch.Tensor, graph: GraphTensors) -> torch.Tensor:
        """``W ⊙ H`` from its nonzeros # (N, E)."""
        out = torch.zeros_like(graph.incidence)
        return out.index_put((graph.edge_rows, graph.edge_cols), values)

    def to_edges(self, x: torch.Tensor, graph: GraphTensors) -> torch.Tensor:
        """``G_H -> hypergraph``: (B, C, N, T) -> edge features (B, C, E, T)."""
        xe = torch.einsum("ve,bcvt->bcet", self._dense(self.w_in, graph), x)  # (B, C, E, T)
        b, _, e, t = xe.shape
        dist = graph.edge_distance.view(1, 1, e, 1).expand(b, 1, e, t)  # (B, 1, E, T)
        return self.edge_mlp(torch.cat([xe, dist], dim=1))  # (B, C, E, T)

    def pair_weights(self, pairs: IncidencePairs) -> torch.Tensor:
        """The terms of ``A = (W' ⊙ H)(W ⊙ H)^T``, one per pair (summed per ``(u, v)``) # (P,)."""
        return self.w_out[pairs.nz_rows] * self.w_in[pairs.nz_cols]

    def node_operator(self, pairs: IncidencePairs, num_nodes: int) -> torch.Tensor:
        """``A = (W' ⊙ H)(W ⊙ H)^T`` # (N, N)."""
        return pair_sum(self.pair_weights(pairs), pairs, num_nodes)

    def back_to_nodes(self, x: torch.Tensor, graph: GraphTensors) -> torch.Tensor:
        """``X_h = (W' ⊙ H) edge_mlp(X_e ⊕ X_dist)``, from the node side # (B, C, N, T)."""
        n = x.shape[2]
        pairs = graph.pairs
        if pairs is None:
            pairs = incidence_pairs(graph.incidence.detach().cpu().numpy())
            pairs = IncidencePairs(*(p.to(x.device) for p in pairs))
        weight = self.edge_mlp.weight[:, :, 0, 0]  # (C, C + 1): [W_x, w_d]
        bias = self.edge_mlp.bias
        assert bias is not None
        w_out = self.w_out  # (nnz,) W' on the nonzeros
        ones = torch.zeros(n, dtype=x.dtype, device=x.device).index_add(
            0, graph.edge_rows, w_out
        )  # (N,) (W' ⊙ H) 1
        dist = torch.zeros(n, dtype=x.dtype, device=x.device).index_add(
            0, graph.edge_rows, w_out * graph.edge_distance[graph.edge_cols]
        )  # (N,) (W' ⊙ H) X_dist
        if graph.pair_pattern is not None:  # A by its nonzeros
            ax = matmul_nodes(graph.pair_pattern.matrix(self.pair_weights(pairs)), x)
        else:
            ax = diffuse(self.node_operator(pairs, n), x)  # (B, C, N, T)
        w_x = self.edge_mlp.weight[:, : self.channels]  # (C, C, 1, 1)
        mixed = nn.functional.conv2d(ax, w_x)  # (B, C, N, T): W_x (A X)
        const = weight[:, self.channels, None] * dist + bias[:, None] * ones  # (C, N)
        return mixed + const[None, :, :, None]

    def forward(self, x: torch.Tensor, graph: GraphTensors) -> torch.Tensor:
        """``x`` (B, C, N, T) -> (B, C, N, T)."""
        no_edges = self.num_edges == 0
        back = torch.zeros_like(x) if no_edges else self.back_to_nodes(x, graph)  # (B, C, N, T)
        return self.dropout(self.conv(back, graph.incidence, graph.pairs, graph.pair_pattern))
