"""The graphs of D2STGNN (Shao et al., VLDB 2022) and the diffusion along them.

* :func:`graph_powers`: the masked powers ``P^k ⊙ (1 - I)``, ``k = 1 .. k_s``, of a transition
  matrix, formed (``(N, N)`` or ``(batch, N, N)`` each; for inspection and tests).
* :class:`DynamicGraphLearner`: the per-sample dynamic transition matrices (dynamic graph
  learning), ``(batch, 2, N, N)``.
* :class:`DiffusionGraphs`: the transition matrices of one forward pass and the products
  ``(P^k ⊙ (1 - I)) X`` of the localized convolution, **without forming any power**:

      P^k X = P (P^{k-1} X)              k_s products of ``P`` with the signal (Horner)
      (P^k ⊙ (1 - I)) X = P^k X - diag(P^k) ⊙ X

  where ``diag(P)`` is read off ``P`` and ``diag(P^2)_i = sum_j P_ij P_ji`` (only ``k >= 3``
  forms ``P^{k-1}``). The same numbers as multiplying by the formed masked powers, up to float
  round-off, at ``k_s`` matrix-signal products per graph and no ``N^3`` product (forming
  ``P @ P`` and its gradient was about 15 % of the diffusion's arithmetic at 700 nodes, and
  the masked copies as much memory as the graphs themselves). The per-sample graphs of both
  directions are applied in one batched product (``[P_f; P_b] X``), the static ones in one
  ``(S N, N) @ (N, B T d)`` product (:mod:`predictors.d2stgnn.products`).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from predictors.d2stgnn.products import product, shared_product

__all__ = ["DiffusionGraphs", "DynamicGraphLearner", "graph_powers", "power_diagonals"]

# Added to the static transition matrix before it masks the dynamic scores (the reference's).
_MASK_FLOOR = 1e-7


def graph_powers(graph: torch.Tensor, order: int) -> list[torch.Tensor]:
    """The masked powers ``P^k ⊙ (1 - I)`` for ``k = 1 .. order``, formed.

    As in the reference, each power is taken of the unmasked matrix and then its diagonal is
    zeroed: the diffusion model only carries what arrives from *other* nodes, a node's own
    history being the inherent model's business. (The model itself applies them through
    :class:`DiffusionGraphs`, without forming them.)

    Args:
        graph: ``(N, N)`` or ``(batch, N, N)`` transition matrix.
        order: ``k_s >= 1``.

    Returns:
        ``order`` tensors of the shape of ``graph``.
    """
    n = graph.shape[-1]
    mask = 1.0 - torch.eye(n, device=graph.device, dtype=graph.dtype)  # (N, N)
    powers = []
    power = graph
    for k in range(order):
        if k > 0:
            power = power @ graph
        powers.append(power * mask)
    return powers


def power_diagonals(graph: torch.Tensor, order: int) -> torch.Tensor:
    """``diag(P^k)`` for ``k = 1 .. order``, forming only the powers ``P^2 .. P^{order-1}``.

    Args:
        graph: ``(..., N, N)`` transition matrices.
        order: ``k_s >= 1``.

    Returns:
        ``(..., order, N)``: row ``k - 1`` holds ``diag(P^k)``.
    """
    diagonals = [torch.diagonal(graph, dim1=-2, dim2=-1)]  # (..., N) each
    transposed = graph.transpose(-1, -2)
    power = graph  # P^k, k = len(diagonals)
    for k in range(1, order):
        diagonals.append((power * transposed).sum(dim=-1))  # diag(P^k P)_i = sum_j P^k_ij P_ji
        if k + 1 < order:
            power = power @ graph
    return torch.stack(diagonals, dim=-2)


class DiffusionGraphs:
    """The transition matrices of one forward pass and their masked-power products.

    The supports, in the order of the convolution's mixing weights: for every dynamic graph
    its masked powers ``k = 1 .. order``, then the same for every static graph. Build one per
    forward pass.

    Args:
        order: ``k_s >= 1``.
        dynamic: Per-sample graphs or None. # (batch, G, N, N)
        static: Graphs shared by the batch or None. # (S, N, N)

    Attributes:
        order: ``k_s``.
        dynamic: As given.
        static: As given.
        dynamic_diagonals: ``diag(P^k)`` of the dynamic graphs or None. # (batch, G, order, N)
        static_diagonals: Of the static ones or None. # (S, order, N)
    """

    def __init__(
        self, order: int, dynamic: torch.Tensor | None = None, static: torch.Tensor | None = None
    ) -> None:
        self.order = order
        self.dynamic = dynamic
        self.static = static
        self.dynamic_diagonals = None if dynamic is None else power_diagonals(dynamic, order)
        self.static_diagonals = None if static is None else power_diagonals(static, order)
        self._dynamic = dynamic
        self._static = static

    def __len__(self) -> int:
        """The number of supports (masked powers)."""
        graphs = sum(g.shape[-3] for g in (self.dynamic, self.static) if g is not None)
        return graphs * self.order

    def diffuse(self, signal: torch.Tensor) -> list[torch.Tensor]:
        """``(P^k ⊙ (1 - I)) X`` for every support, without forming the powers.

        Args:
            signal: ``X``, diffused over its node axis. # (batch, frames, nodes, channels)

        Returns:
            ``len(self)`` tensors ``(batch, frames, nodes, channels)`` (strided views), in the
            order of the supports.
        """
        b, t, n, d = signal.shape
        c = t * d
        terms: list[torch.Tensor] = []
        if self._dynamic is not None and self.dynamic_diagonals is not None:
            g = self._dynamic.shape[1]
            x = signal.transpose(1, 2).reshape(b, n, c)  # (batch, nodes, t d)
            power = shared_product(self._dynamic, x)  # P_i X, (batch G, nodes, t d)
            orders = []
            for k in range(self.order):
                if k > 0:
                    power = product(self._dynamic, power)  # P_i^{k+1} X
                diagonal = self.dynamic_diagonals[:, :, k, :, None]  # (batch, G, nodes, 1)
                masked = torch.addcmul(power.view(b, g, n, c), diagonal, x[:, None], value=-1.0)
                orders.append(masked)  # (batch, G, nodes, t d)
            for i in range(g):
                terms.extend(o[:, i].view(b, n, t, d).transpose(1, 2) for o in orders)
        if self._static is not None and self.static_diagonals is not None:
            s = self._static.shape[0]
            x = signal.permute(2, 0, 1, 3).reshape(1, n, b * c)  # (1, nodes, batch t d)
            power = shared_product(self._static, x)  # P_i X, (S, nodes, batch t d)
            orders = []
            for k in range(self.order):
                if k > 0:
                    power = product(self._static, power)
                diagonal = self.static_diagonals[:, k, :, None]  # (S, nodes, 1)
                orders.append(torch.addcmul(power, diagonal, x, value=-1.0))  # (S, n, b t d)
            for i in range(s):
                terms.extend(o[i].view(n, b, t, d).permute(1, 2, 0, 3) for o in orders)
        return terms


class DynamicGraphLearner(nn.Module):
    """The dynamic graph learning module: per-sample transition matrices.

    For each sample, a node's feature is ``FC(history of its counts) || T^D || T^W || E``
    (the time embeddings of the last input frame; ``E = E_d`` for the forward and ``E_u`` for
    the backward graph). The scores ``softmax(Q K^T / sqrt(d))`` (shared ``W_Q``, ``W_K``) are
    multiplied element-wise by the static transition matrix plus ``1e-7`` (the mask of the
    paper: the dynamic graph keeps the static one's support) and row-normalised. The softmax's
    own normaliser cancels in the row normalisation, so this is computed as one softmax,
    ``softmax(Q K^T / sqrt(d) + log(M + 1e-7))`` (the same matrix; its rows never sum to 0).

    Args:
        frames: Input frames ``T`` (the history FC's input size).
        hidden: ``d``.
        node_dim: Node embedding size.
        time_dim: Total time-embedding size of a frame (0 without time features).
        order: ``k_s``.
        dropout: Dropout probability in the history FC.
    """

    def __init__(
        self, frames: int, hidden: int, node_dim: int, time_dim: int, order: int, dropout: float
    ) -> None:
        super().__init__()
        self.hidden = hidden
        self.order = order
        self.history_fc_1 = nn.Linear(frames, 2 * hidden)
        self.history_norm = nn.LayerNorm(2 * hidden)
        self.history_dropout = nn.Dropout(dropout)
        self.history_fc_2 = nn.Linear(2 * hidden, hidden)
        features = hidden + time_dim + node_dim
        self.query = nn.Linear(features, hidden, bias=False)
        self.key = nn.Linear(features, hidden, bias=False)

    def graphs(
        self,
        counts: torch.Tensor,
        source: torch.Tensor,
        target: torch.Tensor,
        time_last: torch.Tensor | None,
        masks: torch.Tensor,
    ) -> torch.Tensor:
        """The forward and backward dynamic graphs (row-stochastic, not yet masked powers).

        Args:
            counts: The scaled count history. # (batch, frames, nodes)
            source: ``E_u``. # (nodes, node_dim)
            target: ``E_d``. # (nodes, node_dim)
            time_last: Time embeddings of the last frame or None. # (batch, nodes, time_dim)
            masks: Forward and backward transition matrices. # (2, nodes, nodes)

        Returns:
            # (batch, 2, nodes, nodes): the forward graph, then the backward one.
        """
        b = counts.shape[0]
        h = torch.relu(self.history_fc_1(counts.transpose(1, 2)))  # (batch, nodes, 2 hidden)
        h = self.history_fc_2(self.history_dropout(self.history_norm(h)))  # (batch, nodes, d)
        parts = [h] if time_last is None else [h, time_last]
        emb = torch.stack([target, source])  # (2, nodes, node_dim)
        feats = torch.cat(
            [*(p[:, None].expand(b, 2, *p.shape[1:]) for p in parts), emb.expand(b, *emb.shape)],
            dim=-1,
        )  # (batch, 2, nodes, features)
        q, k = self.query(feats), self.key(feats)  # (batch, 2, nodes, hidden)
        scores = torch.matmul(q, k.transpose(-1, -2)).div_(math.sqrt(self.hidden))
        scores = scores.add_(torch.log(masks + _MASK_FLOOR))  # (batch, 2, nodes, nodes)
        return torch.softmax(scores, dim=-1)

    def forward(
        self,
        counts: torch.Tensor,
        source: torch.Tensor,
        target: torch.Tensor,
        time_last: torch.Tensor | None,
        masks: torch.Tensor,
    ) -> list[torch.Tensor]:
        """The masked powers of :meth:`graphs`, formed: ``2 k_s`` matrices ``(batch, nodes,
        nodes)``, the forward graph's, then the backward one's. Arguments as :meth:`graphs`."""
        graphs = self.graphs(counts, source, target, time_last, masks)
        return [*graph_powers(graphs[:, 0], self.order), *graph_powers(graphs[:, 1], self.order)]
