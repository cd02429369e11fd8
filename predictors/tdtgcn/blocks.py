"""The parts of TDTGCN (paper Sec. IV-A), each usable and testable on its own.

* :func:`graph_structures`: the fixed matrices built from the data set's adjacency: forward /
  backward transitions (Eq. 6), the hypergraph incidence ``H`` with edge distances (Eq. 7 and
  the dual transformation) and the relation types of the heterogeneous graph.
* :class:`HeteroGCN`: the diffusion GCN over the relation types, with the feature reduction.
* :class:`STBlock`: one 3-D spatio-temporal GCN block (G-TCN, Eq. 5-7 and the Hetero-GCN).
* :class:`ReverseMapping`: the mixture decoder (reverse mapping) with its spread.

The MSTSF block's FFT and DWT parts live in :mod:`predictors.tdtgcn.temporal`, the diffusion
hypergraph convolution (Eq. 7) and the dual transformation in :mod:`predictors.tdtgcn.hypergraph`;
their names are re-exported here.

Every tensor inside is laid out ``(batch, channels, nodes, frames)`` unless said otherwise.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from predictors.graph_ops import (
    diffuse,
    transition_matrices,
    transition_matrix,
    validate_adjacency,
)
from predictors.graph_wavenet.model import DiffusionGraphConv, GatedTCN
from predictors.tdtgcn.hypergraph import (
    DualHypergraphGCN,
    GraphTensors,
    HypergraphConv,
    IncidencePairs,
    incidence_pairs,
)
from predictors.tdtgcn.temporal import (
    DWTBands,
    FFTPeriodBlock,
    candidate_periods,
    dominant_periods,
    wavelet_band_operators,
)

__all__ = [
    "RELATION_TYPES",
    "DWTBands",
    "DualHypergraphGCN",
    "FFTPeriodBlock",
    "GraphStructures",
    "GraphTensors",
    "HeteroGCN",
    "HypergraphConv",
    "IncidencePairs",
    "ReverseMapping",
    "STBlock",
    "candidate_periods",
    "dominant_periods",
    "graph_structures",
    "incidence_pairs",
    "wavelet_band_operators",
]

RELATION_TYPES = ("strong-link", "weak-link", "two-hop")
"""The relation types TDTGCN derives from an adjacency (the map's own relation tensor, with its
shared-station / same-aisle / highway types, is not in the data sets)."""


# ------------------------------------------------------------------------------- graph
class GraphStructures(NamedTuple):
    """The fixed graph matrices of TDTGCN (float32 numpy arrays).

    Attributes:
        forward: ``P_f = A / rowsum(A)`` (Eq. 6). # (N, N)
        backward: ``P_b = A^T / rowsum(A^T)`` (Eq. 6). # (N, N)
        incidence: ``H``, ``H[v, e] = 1`` when sector ``v`` is an end of hyperedge ``e``. # (N, E)
        edges: The hyperedges, unordered pairs ``(i, j)``, ``i < j``. # (E, 2) int64
        edge_distance: Distance feature of each hyperedge. # (E,)
        relations: 0/1 relation matrices in :data:`RELATION_TYPES` order. # (R, N, N)
        relation_transitions: Row-normalised ``relations``. # (R, N, N)
    """

    forward: np.ndarray
    backward: np.ndarray
    incidence: np.ndarray
    edges: np.ndarray
    edge_distance: np.ndarray
    relations: np.ndarray
    relation_transitions: np.ndarray


def graph_structures(adjacency: np.ndarray, strong_quantile: float = 0.5) -> GraphStructures:
    """Everything TDTGCN needs from the sector adjacency ``A`` (deterministic).

    * Hyperedges (the dual transformation of DDSTGCN, as ``warehouse_env.world.sectors`` builds it):
      every unordered pair ``{i, j}`` with ``A_ij > 0`` or ``A_ji > 0``.
    * Edge distance: Eq. 1 is ``A_ij = exp(-d_ij^2 / sigma^2)``, so ``d_ij / sigma =
      sqrt(-ln A_ij)`` (clipped at 0 for weights above 1); a hyperedge's feature is the mean over
      the directions with a positive weight, in units of the kernel's ``sigma``.
    * Relation types from the symmetrised weight ``S = max(A, A^T)`` (zero diagonal):
      ``strong-link`` (``S_ij`` at least the ``strong_quantile`` quantile of the positive
      weights), ``weak-link`` (positive, below it) and ``two-hop`` (not linked, but linked
      through a common neighbour). All symmetric, zero diagonal; a type may be empty.

    Args:
        adjacency: ``(N, N)`` non-negative adjacency.
        strong_quantile: Quantile splitting strong from weak links.

    Returns:
        The :class:`GraphStructures`.
    """
    a = validate_adjacency(adjacency)
    n = a.shape[0]
    np.fill_diagonal(a, 0.0)
    forward, backward = transition_matrices(a)
    s = np.maximum(a, a.T)  # (N, N) symmetric weights
    link = s > 0
    pairs = np.argwhere(np.triu(link, k=1)).astype(np.int64)  # (E, 2), row-major order
    num_edges = pairs.shape[0]
    incidence = np.zeros((n, num_edges), dtype=np.float32)
    incidence[pairs[:, 0], np.arange(num_edges)] = 1.0
    incidence[pairs[:, 1], np.arange(num_edges)] = 1.0
    with np.errstate(divide="ignore"):
        dist = np.sqrt(np.maximum(-np.log(np.where(a > 0, a, 1.0)), 0.0))  # (N, N) d / sigma
    both = np.stack([a[pairs[:, 0], pairs[:, 1]], a[pairs[:, 1], pairs[:, 0]]], axis=1) > 0
    ends = np.stack([dist[pairs[:, 0], pairs[:, 1]], dist[pairs[:, 1], pairs[:, 0]]], axis=1)
    edge_distance = (ends * both).sum(1) / np.maximum(both.sum(1), 1)  # (E,)
    positive = s[link]
    threshold = float(np.quantile(positive, strong_quantile)) if positive.size else 0.0
    strong = link & (s >= threshold)
    weak = link & (s < threshold)
    linked = link.astype(np.float64)
    two_hop = ((linked @ linked) > 0) & ~link & ~np.eye(n, dtype=bool)
    relations = np.stack([strong, weak, two_hop]).astype(np.float32)  # (R, N, N)
    relation_transitions = np.stack([transition_matrix(r) for r in relations])
    return GraphStructures(
        forward=forward,
        backward=backward,
        incidence=incidence,
        edges=pairs,
        edge_distance=edge_distance.astype(np.float32),
        relations=relations,
        relation_transitions=relation_transitions.astype(np.float32),
    )


# ------------------------------------------------------------------------------- graphs
class HeteroGCN(nn.Module):
    """Heterogeneous diffusion GCN with feature reduction (Sec. IV-A, "Hetero-GCN").

    The D-GCN extended to the relation types: one transition ``P_r`` per type (row-normalised
    relation matrix), the terms ``alpha_r P_r^i X`` for ``i = 1..K``, with learned relation
    weights ``alpha = R softmax(a)`` (uniform at start), and the input ``X`` itself. The
    ``C (1 + R K)`` concatenated channels are reduced to ``C_out`` by a learned linear
    projection (a 1x1 convolution): the stand-in for the paper's PCA. Dropout on the output.

    Args:
        c_in: Input channels.
        c_out: Output channels.
        num_relations: ``R``.
        order: ``K``.
        dropout: Dropout probability.
    """

    def __init__(
        self, c_in: int, c_out: int, num_relations: int, order: int, dropout: float
    ) -> None:
        super().__init__()
        self.order = order
        self.relation_logits = nn.Parameter(torch.zeros(num_relations))  # a (R,)
        self.reduce = nn.Conv2d(c_in * (1 + num_relations * order), c_out, kernel_size=1)
        self.dropout = nn.Dropout(dropout)

    def forward(
        self, x: torch.Tensor, transitions: torch.Tensor | list[torch.Tensor]
    ) -> torch.Tensor:
        """``x`` (B, C_in, N, T), ``transitions`` R times (N, N) -> (B, C_out, N, T)."""
        alpha = torch.softmax(self.relation_logits, 0) * len(transitions)  # (R,)
        terms = [x]
        for r in range(len(transitions)):
            h = x
            for _ in range(self.order):
                h = diffuse(transitions[r], h)  # (B, C, N, T): P_r^i X
                terms.append(alpha[r] * h)
        return self.dropout(self.reduce(torch.cat(terms, dim=1)))


class STBlock(nn.Module):
    """One 3-D spatio-temporal GCN block (Sec. IV-A, Fig. "TDTGCN").

    ``g = tanh(TCN_1(h)) * sigmoid(TCN_2(h))`` (G-TCN, Eq. 5, dilation ``d``, shortening the
    sequence by ``(kernel - 1) d``); ``z = D-GCN(g) + DH-GCN(g) + Hetero-GCN(g)`` (those
    switched on; a 1x1 convolution when none is); the output is ``o = BatchNorm(z + h)``
    (residual, cropped to the new length) and the skip ``1x1(o)``. (Graph WaveNet takes its
    skips before the graph convolution, which leaves the last layer's graph convolution
    without effect; here every block's three convolutions reach the output.)

    Args:
        channels: Residual channels.
        skip_channels: Skip channels.
        kernel: G-TCN kernel.
        dilation: G-TCN dilation.
        order: Diffusion order ``K``.
        num_supports: Supports of the D-GCN (0: no D-GCN).
        incidence: ``H`` for the DH-GCN, or None (no DH-GCN).
        num_relations: Relation types of the Hetero-GCN (0: no Hetero-GCN).
        dropout: Dropout in the graph convolutions.
    """

    def __init__(
        self,
        channels: int,
        skip_channels: int,
        kernel: int,
        dilation: int,
        order: int,
        num_supports: int,
        incidence: np.ndarray | None,
        num_relations: int,
        dropout: float,
    ) -> None:
        super().__init__()
        self.tcn = GatedTCN(channels, channels, kernel, dilation)
        self.skip = nn.Conv2d(channels, skip_channels, kernel_size=1)
        self.dgcn = (
            DiffusionGraphConv(channels, channels, order, num_supports, dropout)
            if num_supports > 0
            else None
        )
        self.hgcn = (
            DualHypergraphGCN(channels, incidence, order, dropout)
            if incidence is not None
            else None
        )
        self.hetero = (
            HeteroGCN(channels, channels, num_relations, order, dropout)
            if num_relations > 0
            else None
        )
        no_graph = self.dgcn is None and self.hgcn is None and self.hetero is None
        self.linear = nn.Conv2d(channels, channels, kernel_size=1) if no_graph else None
        self.norm = nn.BatchNorm2d(channels)

    def forward(self, h: torch.Tensor, graph: GraphTensors) -> tuple[torch.Tensor, torch.Tensor]:
        """``h`` (B, C, N, T) -> (next ``h`` (B, C, N, T'), skip (B, S, N, T'))."""
        g = self.tcn(h)  # (B, C, N, T'), T' = T - (kernel - 1) d
        z = torch.zeros_like(g)
        if self.dgcn is not None:
            z = z + self.dgcn(g, graph.supports)
        if self.hgcn is not None:
            z = z + self.hgcn(g, graph)
        if self.hetero is not None:
            z = z + self.hetero(g, graph.relation_transitions)
        if self.linear is not None:
            z = self.linear(g)
        out = self.norm(z + h[..., -g.shape[-1] :])  # (B, C, N, T')
        return out, self.skip(out)  # (B, C, N, T'), (B, S, N, T')


# ------------------------------------------------------------------------------- decoder
class ReverseMapping(nn.Module):
    """The reverse mapping: a mixture reconstruction from the latent ``X~`` (Sec. IV-A).

    ``X = sum_j pi_j(X~) exp(-||X~ - mu_j(X~)||^2 / (2 sigma_j(X~)^2)) W'_j(X~) + b~`` per
    sector, with the mixing weights ``pi = softmax(Linear(X~))``, centres ``mu_j = Linear(X~)``,
    widths ``sigma_j = softplus(Linear(X~)) + 1e-3`` and output weights ``W'_j = Linear(X~)``
    (one value per horizon frame), all conditioned on the input. The squared distance is taken
    per latent dimension (``||.||^2 / D``) so that ``sigma`` does not scale with ``D``.

    The uncertainty is the mixture's spread: with the component forecasts
    ``m_j = g_j W'_j + b~``, ``std = sqrt(sum_j pi_j (m_j - mean)^2 + 1e-6)`` (> 0), per
    sector and horizon frame. It is made of the same ``pi_j`` and ``m_j`` as the mean, so by
    default it is computed from them detached: the trainer's NLL term on the spread
    (``TrainConfig.std_weight``) then cannot move the point forecast, as the trainer promises
    (the spread's scale is calibrated afterwards on the validation residuals,
    :func:`predictors.neural_uncertainty.std_calibration`). ``spread_trains_mean=True`` is the
    former form, where the NLL's gradient reached every weight of the mean: at initialisation
    53-97x the MAE's (docs/tdtgcn.md). The paper defines no spread; the forward values are
    the same either way.

    Args:
        latent: ``D``, the size of ``X~``.
        horizon: Frames forecast ``H``.
        components: ``k``.
        spread_trains_mean: Let the spread's gradient flow into the mixture (the former form).
    """

    def __init__(
        self, latent: int, horizon: int, components: int, spread_trains_mean: bool = False
    ) -> None:
        super().__init__()
        self.spread_trains_mean = spread_trains_mean
        self.latent = latent
        self.horizon = horizon
        self.components = components
        self.pi = nn.Linear(latent, components)
        self.mu = nn.Linear(latent, components * latent)
        self.sigma = nn.Linear(latent, components)
        self.weight = nn.Linear(latent, components * horizon)
        self.bias = nn.Parameter(torch.zeros(horizon))
        nn.init.constant_(self.sigma.bias, 0.5)  # softplus(0.5) ~ 0.97

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``z`` (B, N, D) -> (mean (B, N, H), std (B, N, H))."""
        b, n, d = z.shape
        k, h = self.components, self.horizon
        pi = torch.softmax(self.pi(z), dim=-1)  # (B, N, k)
        mu = self.mu(z).view(b, n, k, d)  # (B, N, k, D)
        sigma = nn.functional.softplus(self.sigma(z)) + 1e-3  # (B, N, k)
        d2 = (z[:, :, None, :] - mu).square().mean(-1)  # (B, N, k)
        g = torch.exp(-d2 / (2.0 * sigma.square()))  # (B, N, k)
        comp = g[..., None] * self.weight(z).view(b, n, k, h) + self.bias  # (B, N, k, H)
        mean = (pi[..., None] * comp).sum(2)  # (B, N, H)
        if self.spread_trains_mean:
            var = (pi[..., None] * (comp - mean[:, :, None]).square()).sum(2)  # (B, N, H)
        else:
            w, c, m = pi.detach(), comp.detach(), mean.detach()
            var = (w[..., None] * (c - m[:, :, None]).square()).sum(2)  # (B, N, H)
        return mean, torch.sqrt(var + 1e-6)
