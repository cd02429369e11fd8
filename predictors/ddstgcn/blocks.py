"""The building blocks of DDSTGCN (:mod:`predictors.ddstgcn.model`), each usable and tested alone.

* :func:`hypergraph_factors`, :func:`hypergraph_operator`, :func:`apply_hypergraph`: the
  hypergraph operator ``G = Dv^-1/2 H W De^-1 H^T Dv^-1/2`` (the reference's ``De^-1``
  normalisation), its two fixed factors and its product with node or edge features.
* :class:`BatchNorm`: ``BatchNorm2d`` that also trains on a single value per channel.
* :class:`DiffusionConv`: the graph branch's diffusion convolution over (dynamic) supports.
* :class:`HypergraphConv`: the hypergraph branch's convolution with dynamic hyperedge weights.
* :class:`EdgeGatedTCN`: the hypergraph branch's gated TCN on the edge features.
* :class:`EdgeScorer`: the dynamic weight of every graph edge (edge attention + one hypergraph
  convolution step + sigmoid).

Every operator along the node / edge axis (supports, hypergraph factors, endpoint selectors)
may be a dense matrix or a :class:`~predictors.sparse_products.SparseMatrix`; the model passes
the sparse form of its sparse ones (:func:`~predictors.sparse_products.matmul_nodes`), which is
the same product in ``O(nnz)`` instead of ``O(rows columns)``.

Every tensor inside is laid out ``(batch, channels, nodes or edges, frames)`` unless said
otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from predictors.sparse_products import SparseMatrix, hstack, matmul_nodes, sparse_mm

__all__ = [
    "BatchNorm",
    "DiffusionConv",
    "EdgeGatedTCN",
    "EdgeScorer",
    "HypergraphConv",
    "apply_hypergraph",
    "hypergraph_factors",
    "hypergraph_operator",
]


# ----------------------------------------------------------------------------- the operator G
def _inverse(values: torch.Tensor, power: float) -> torch.Tensor:
    """``values ** -power`` where positive, 0 elsewhere (isolated vertices / empty hyperedges)."""
    out = torch.zeros_like(values)
    positive = values > 0
    out[positive] = values[positive] ** (-power)
    return out


def hypergraph_factors(incidence: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The two fixed factors of the hypergraph operator (the reference's ``G0`` and ``G1``).

    ``G = left diag(w) right`` with ``left = Dv^-1/2 H`` and ``right = De^-1 H^T Dv^-1/2``;
    ``Dv`` (vertex degrees) and ``De`` (hyperedge degrees) are the row and column sums of the
    unweighted ``H``. The hyperedge side uses ``De^-1`` as the reference does (not HGNN's
    ``De^-1/2``). Zero degrees give zero rows / columns.

    Args:
        incidence: ``H``, ``(vertices, hyperedges)`` non-negative.

    Returns:
        ``left`` ``(vertices, hyperedges)`` and ``right`` ``(hyperedges, vertices)``.
    """
    dv_inv_sqrt = _inverse(incidence.sum(dim=1), 0.5)  # (vertices,)
    de_inv = _inverse(incidence.sum(dim=0), 1.0)  # (hyperedges,)
    left = dv_inv_sqrt[:, None] * incidence  # (vertices, hyperedges)
    right = de_inv[:, None] * incidence.T * dv_inv_sqrt[None, :]  # (hyperedges, vertices)
    return left, right


def hypergraph_operator(incidence: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """The hypergraph convolution operator ``G = Dv^-1/2 H W De^-1 H^T Dv^-1/2``.

    Convolving features ``X`` (one row per vertex) is ``G X Theta``. The model never forms
    ``G``: it applies the factors (:func:`apply_hypergraph`), which is the same product.

    Args:
        incidence: ``H``, ``(vertices, hyperedges)``.
        weights: The diagonal of ``W``, ``(hyperedges,)`` or batched ``(batch, hyperedges)``.

    Returns:
        ``(vertices, vertices)``, or ``(batch, vertices, vertices)`` for batched weights.
    """
    left, right = hypergraph_factors(incidence)
    return torch.einsum("ve,...e,eu->...vu", left, weights, right)


def apply_hypergraph(
    x: torch.Tensor,
    left: torch.Tensor | SparseMatrix,
    right: torch.Tensor | SparseMatrix,
    weights: torch.Tensor,
) -> torch.Tensor:
    """``G X`` on every channel and frame, through the factors: ``left (w * (right X))``.

    Args:
        x: ``(batch, channels, vertices, frames)``.
        left: ``(vertices, hyperedges)`` from :func:`hypergraph_factors`, dense or sparse.
        right: ``(hyperedges, vertices)`` from :func:`hypergraph_factors`, dense or sparse.
        weights: Hyperedge weights ``(hyperedges,)`` or per sample ``(batch, hyperedges)``.

    Returns:
        ``(batch, channels, vertices, frames)``.
    """
    z = matmul_nodes(right, x)  # (batch, channels, hyperedges, frames)
    w = weights[:, None, :, None] if weights.dim() == 2 else weights[None, None, :, None]
    return matmul_nodes(left, z * w)  # (batch, channels, vertices, frames)


# ----------------------------------------------------------------------------- the layers
class BatchNorm(nn.BatchNorm2d):
    """``BatchNorm2d`` that also trains on a single value per channel.

    The last layer works on one frame, so one sector in a batch of one gives one value per
    channel, for which batch statistics do not exist (``BatchNorm2d`` raises). Such a call
    normalises with the running statistics instead and leaves them unchanged; any other call is
    plain ``BatchNorm2d``.
    """

    def forward(self, input: torch.Tensor) -> torch.Tensor:
        """Normalises ``input`` ``(batch, channels, height, width)``."""
        if self.training and input.numel() == input.shape[1]:
            return nn.functional.batch_norm(
                input,
                self.running_mean,
                self.running_var,
                self.weight,
                self.bias,
                training=False,
                eps=self.eps,
            )
        return super().forward(input)


def _term_convs(mlp: nn.Conv2d, x: torch.Tensor, terms: int, dilation: int) -> list[torch.Tensor]:
    """``Y_k = conv_k(X)``: the mixing convolution's ``k``-th slice of input channels on ``X``.

    ``mlp`` mixes ``terms`` blocks of ``c_in`` channels; one convolution of ``x`` ``(batch,
    c_in, V, t)`` with the weight regrouped ``(c_out, terms c_in, 1, k) -> (terms c_out, c_in,
    1, k)`` gives every ``Y_k``, each ``(batch, c_out, V, t')``, without the bias.
    """
    c_out, c_in = mlp.out_channels, mlp.in_channels // terms
    weight = mlp.weight.view(c_out, terms, c_in, *mlp.kernel_size)
    weight = weight.transpose(0, 1).reshape(terms * c_out, c_in, *mlp.kernel_size)
    y = nn.functional.conv2d(x, weight, dilation=(1, dilation))
    # unbind's backward stacks the gradients (slicing's would zero-fill a full tensor per term)
    return list(y.view(y.shape[0], terms, c_out, *y.shape[2:]).unbind(1))


class DiffusionConv(nn.Module):
    """Diffusion graph convolution over (dynamic) supports (the reference's ``dgcn``).

    ``Z = conv([X, P_1 X, .., P_1^K X, P_2 X, ..])``: the input and its ``K`` diffusion steps
    along every support, concatenated on the channel axis and mixed by one ``(1, kernel)``
    convolution of dilation ``dilation`` (so the output is ``(kernel - 1) dilation`` frames
    shorter), then dropout.

    Computed like :class:`HypergraphConv`, without the concatenation: ``P`` acts on the node
    axis and the convolution on channels and frames, so they commute, and the sum is
    ``Y_0 + sum_s P_s (Y_s1 + P_s (Y_s2 + ..))`` with ``Y = conv_slice(X)`` (Horner's rule per
    support): the same numbers, with the supports applied to ``c_out`` channels and shorter
    frames instead of ``c_in`` channels.

    Args:
        c_in: Input channels.
        c_out: Output channels.
        order: ``K``.
        num_supports: Supports passed to :meth:`forward`.
        kernel: Temporal kernel of the mixing convolution.
        dilation: Its dilation.
        dropout: Dropout probability on the output.
    """

    def __init__(
        self,
        c_in: int,
        c_out: int,
        order: int,
        num_supports: int,
        kernel: int,
        dilation: int,
        dropout: float,
    ) -> None:
        super().__init__()
        self.order = order
        self.num_supports = num_supports
        self.dilation = dilation
        self.mlp = nn.Conv2d(
            c_in * (1 + order * num_supports),
            c_out,
            kernel_size=(1, kernel),
            dilation=(1, dilation),
        )
        self.dropout = nn.Dropout(dropout)

    def forward(
        self, x: torch.Tensor, supports: Sequence[torch.Tensor | SparseMatrix]
    ) -> torch.Tensor:
        """Applies the convolution.

        Args:
            x: ``(batch, c_in, nodes, frames)``.
            supports: ``(nodes, nodes)`` or ``(batch, nodes, nodes)`` matrices, dense or sparse.

        Returns:
            ``(batch, c_out, nodes, frames - (kernel - 1) dilation)``.
        """
        if len(supports) != self.num_supports:
            raise ValueError(f"expected {self.num_supports} supports, got {len(supports)}")
        k = self.order
        ys = _term_convs(self.mlp, x, 1 + k * len(supports), self.dilation)  # (b, c_out, N, t')
        out = ys[0]
        for s, support in enumerate(supports):
            h = ys[k * s + k]  # the term of P_s^K
            for j in range(k - 1, 0, -1):  # Horner: Y_s1 + P_s (Y_s2 + P_s (..))
                h = ys[k * s + j] + matmul_nodes(support, h)
            out = out + matmul_nodes(support, h)
        assert self.mlp.bias is not None
        return self.dropout(out + self.mlp.bias[None, :, None, None])


class HypergraphConv(nn.Module):
    """Hypergraph convolution with dynamic hyperedge weights (the reference's ``dhgcn``).

    ``Z = conv([X, G X, .., G^K X])`` with ``G = Dv^-1/2 H W De^-1 H^T Dv^-1/2`` and ``W``
    given per sample, mixed like :class:`DiffusionConv` by a ``(1, kernel)`` dilated
    convolution (the ``Theta`` of ``G X Theta``), then dropout.

    Computed without the concatenation: ``G`` acts on the vertex axis and the convolution on
    channels and frames, so they commute, and ``conv([X, G X, G^2 X]) = Y_0 + G (Y_1 + G Y_2)``
    with ``Y_k = conv_k(X)`` (the weight's ``k``-th slice of input channels). The same numbers,
    with ``G`` applied to ``c_out`` channels and shorter frames instead of ``c_in`` channels.

    Args:
        c_in: Input channels.
        c_out: Output channels.
        order: ``K``, the powers of ``G``.
        kernel: Temporal kernel of the mixing convolution.
        dilation: Its dilation.
        dropout: Dropout probability on the output.
    """

    def __init__(
        self, c_in: int, c_out: int, order: int, kernel: int, dilation: int, dropout: float
    ) -> None:
        super().__init__()
        self.order = order
        self.c_in = c_in
        self.dilation = dilation
        self.mlp = nn.Conv2d(
            c_in * (1 + order), c_out, kernel_size=(1, kernel), dilation=(1, dilation)
        )
        self.dropout = nn.Dropout(dropout)

    def forward(
        self,
        x: torch.Tensor,
        left: torch.Tensor | SparseMatrix,
        right: torch.Tensor | SparseMatrix,
        weights: torch.Tensor,
    ) -> torch.Tensor:
        """Applies the convolution.

        Args:
            x: ``(batch, c_in, vertices, frames)``.
            left: ``(vertices, hyperedges)`` from :func:`hypergraph_factors`, dense or sparse.
            right: ``(hyperedges, vertices)`` from :func:`hypergraph_factors`, dense or sparse.
            weights: ``(batch, hyperedges)`` or ``(hyperedges,)``.

        Returns:
            ``(batch, c_out, vertices, frames - (kernel - 1) dilation)``.
        """
        ys = _term_convs(self.mlp, x, self.order + 1, self.dilation)  # (b, c_out, V, t') each
        out = ys[self.order]
        for k in range(self.order - 1, -1, -1):  # Horner: Y_0 + G (Y_1 + G (Y_2 + ..))
            out = ys[k] + apply_hypergraph(out, left, right, weights)
        assert self.mlp.bias is not None
        return self.dropout(out + self.mlp.bias[None, :, None, None])


class EdgeGatedTCN(nn.Module):
    """The gated TCN of the hypergraph branch, on the edge features ``[a_e x_i, b_e x_j, f_e]``.

    Edge ``e = (i, j)`` (a vertex of the dual hypergraph) gets the masked states of its two
    endpoints and the static feature ``f_e``; ``h = tanh(conv_f(.)) * sigmoid(conv_g(.))``
    with two ``(1, kernel)`` convolutions of dilation ``d`` over those ``2 C + 1`` channels
    (the reference's ``filter_convs_h`` / ``gate_convs_h``). Since a convolution is linear and
    acts on every vertex alone, ``conv([a_e x_i, b_e x_j, f_e]) = a_e (W_s * x)_i +
    b_e (W_t * x)_j + f_e sum(W_f) + bias``: the two state parts are convolved on the ``N``
    nodes and then gathered to the ``E`` edges by the scaled selectors, the same numbers as
    convolving the gathered ``(batch, 2 C + 1, E, frames)`` tensor, several times cheaper
    (``E`` is up to ``(2 k + 1) N``). Sparse selectors (one nonzero per row) make the gather
    one sparse product ``[H_src' H_dst'] [W_s * x; W_t * x]``, ``O(E)`` per channel and frame
    instead of the dense ``O(E N)``.

    Args:
        channels: ``C``, channels of the node states.
        c_out: Output channels.
        kernel: Kernel length in frames.
        dilation: Dilation ``d``.
    """

    def __init__(self, channels: int, c_out: int, kernel: int, dilation: int) -> None:
        super().__init__()
        self.channels = channels
        self.dilation = dilation
        self.filter = nn.Conv2d(2 * channels + 1, c_out, (1, kernel), dilation=(1, dilation))
        self.gate = nn.Conv2d(2 * channels + 1, c_out, (1, kernel), dilation=(1, dilation))

    def forward(
        self,
        x: torch.Tensor,
        to_source: torch.Tensor | SparseMatrix,
        to_target: torch.Tensor | SparseMatrix,
        feature: torch.Tensor,
    ) -> torch.Tensor:
        """Applies the gated TCN to the edge features.

        Args:
            x: ``(batch, C, nodes, frames)`` node states.
            to_source: ``(E, nodes)`` the masked source selector: ``a_e`` at ``(e, i)``, dense
                or sparse.
            to_target: ``(E, nodes)`` the masked target selector: ``b_e`` at ``(e, j)``.
            feature: ``(E,)`` the static edge feature ``f_e``.

        Returns:
            ``(batch, c_out, E, frames - (kernel - 1) d)``.
        """
        c, c_out = self.channels, self.filter.out_channels
        f_source, f_target, f_feature = self.filter.weight.split([c, c, 1], dim=1)
        g_source, g_target, g_feature = self.gate.weight.split([c, c, 1], dim=1)
        # One convolution on the nodes for the four state parts, (batch, 4 c_out, N, t').
        weight = torch.cat([f_source, g_source, f_target, g_target], dim=0)
        y = nn.functional.conv2d(x, weight, dilation=(1, self.dilation))
        b, n, t = y.shape[0], y.shape[2], y.shape[3]
        y = y.view(b, 2, 2 * c_out, n, t)  # (batch, source/target, 2 c_out, N, t')
        if isinstance(to_source, SparseMatrix) and isinstance(to_target, SparseMatrix):
            selector = hstack(to_source, to_target)  # (E, 2 N): [H_src' H_dst']
            rows = y.permute(1, 3, 0, 2, 4).reshape(2 * n, b * 2 * c_out * t)  # (2 N, b 2c t')
            gathered = sparse_mm(selector, rows)  # (E, batch 2 c_out t')
            out = gathered.view(-1, b, 2 * c_out, t).permute(1, 2, 0, 3)  # (b, 2 c_out, E, t')
        else:
            dense = [
                m.to_dense() if isinstance(m, SparseMatrix) else m for m in (to_source, to_target)
            ]
            selectors = torch.stack(dense)  # (2, E, N)
            out = torch.einsum("sen,bscnt->bcet", selectors, y)  # (batch, 2 c_out, E, t')
        assert self.filter.bias is not None and self.gate.bias is not None
        feature_weight = torch.cat([f_feature, g_feature]).sum(dim=(1, 2, 3))  # (2 c_out,)
        bias = torch.cat([self.filter.bias, self.gate.bias])  # (2 c_out,)
        constant = feature_weight[:, None] * feature[None, :] + bias[:, None]  # (2 c_out, E)
        out = out + constant[None, :, :, None]
        filter_part, gate_part = out.chunk(2, dim=1)  # (chunk's backward does not zero-fill)
        return torch.tanh(filter_part) * torch.sigmoid(gate_part)


class EdgeScorer(nn.Module):
    """The dynamic weight of every graph edge (the reference's ``spatial_attention_layer``
    followed by ``hgcn_edge_At`` and a sigmoid).

    For edge ``e = (i, j)``: ``u_e = [x_i^T w_1 W_3, x_j^T w_2 W_4]`` (``w_1, w_2`` weigh the
    frames, ``W_3, W_4`` halve the channels), a 1x1 convolution, then one hypergraph convolution
    step over the dual hypergraph of *all* graph edges with learnable static hyperedge weights,
    ``s_e = sigmoid(conv([u, G u]))``.

    Args:
        channels: Channels of the node states (even).
        frames: Frames of the node states at this layer.
        dropout: Dropout probability before the sigmoid.
    """

    def __init__(self, channels: int, frames: int, dropout: float) -> None:
        super().__init__()
        half = channels // 2
        self.time_source = nn.Parameter(torch.randn(frames) / math.sqrt(frames))
        self.time_target = nn.Parameter(torch.randn(frames) / math.sqrt(frames))
        self.channel_source = nn.Parameter(torch.randn(channels, half) / math.sqrt(channels))
        self.channel_target = nn.Parameter(torch.randn(channels, half) / math.sqrt(channels))
        self.out_conv = nn.Conv2d(2 * half, channels, kernel_size=1)
        self.mlp = nn.Conv2d(2 * channels, 1, kernel_size=1)
        self.dropout = nn.Dropout(dropout)

    def forward(
        self,
        x: torch.Tensor,
        edges: torch.Tensor,
        left: torch.Tensor | SparseMatrix,
        right: torch.Tensor | SparseMatrix,
        weights: torch.Tensor,
    ) -> torch.Tensor:
        """Scores the edges.

        Args:
            x: ``(batch, channels, nodes, frames)`` node states.
            edges: ``(E, 2)`` int64 ``(i, j)``.
            left: ``(E, nodes)`` factor of the all-edges dual hypergraph, dense or sparse.
            right: ``(nodes, E)`` factor, dense or sparse.
            weights: ``(nodes,)`` static hyperedge weights.

        Returns:
            ``(batch, E)`` in ``(0, 1)``.
        """
        h = x.permute(0, 2, 1, 3)  # (batch, nodes, channels, frames)
        source = (h @ self.time_source) @ self.channel_source  # (batch, nodes, half)
        target = (h @ self.time_target) @ self.channel_target  # (batch, nodes, half)
        u = torch.cat([source[:, edges[:, 0]], target[:, edges[:, 1]]], dim=2)  # (b, E, 2 half)
        # The 1x1 convolutions as the matrix products they are (no im2col for one frame).
        u = nn.functional.linear(u, self.out_conv.weight[:, :, 0, 0], self.out_conv.bias)
        u = u.transpose(1, 2).unsqueeze(-1)  # (batch, channels, E, 1)
        gu = apply_hypergraph(u, left, right, weights)  # (batch, channels, E, 1)
        w_u, w_gu = self.mlp.weight[0, :, 0, 0].chunk(2)  # (channels,) each: conv([u, G u])
        assert self.mlp.bias is not None
        s = torch.einsum("c,bce->be", w_u, u[..., 0]) + torch.einsum("c,bce->be", w_gu, gu[..., 0])
        s = self.dropout((s + self.mlp.bias)[:, None, :, None])  # (batch, 1, E, 1)
        return torch.sigmoid(s[:, 0, :, 0])  # (batch, E)
