"""Graph WaveNet (Wu, Pan, Long, Jiang and Zhang, "Graph WaveNet for Deep Spatial-Temporal
Graph Modeling", IJCAI 2019), written from the paper's description.

Architecture (Fig. 3 of the paper)::

    input (batch, frames, nodes, features), left zero-padded to the receptive field
      -> start 1x1 conv                          (features -> residual channels)
      -> layer x (blocks * layers_per_block):
           gated dilated causal TCN  h = tanh(filter(x)) * sigmoid(gate(x))      (Sec. 3.3)
           skip  += 1x1 conv(h), last frame only                                (skip channels)
           x = BatchNorm(GCN(h) + x)   diffusion conv over P_f, P_b, A_adp      (Sec. 3.2)
      -> ReLU(sum of skips) -> 1x1 conv (end channels) -> ReLU -> 1x1 conv (horizon)
      -> (batch, horizon, nodes)

As in the reference, the whole forecast (all ``horizon`` frames) comes out of the last 1x1
convolution at once. The last layer's graph convolution, residual and batch norm would feed
nothing (only skip connections reach the output), so they are not built.

Internally every tensor is laid out ``(batch, channels, nodes, frames)``.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from predictors.embedding import EmbeddedBackbone
from predictors.graph_ops import (
    SparseOperators,
    check_model_input,
    check_model_sizes,
    diffuse,
    transition_matrices,
)
from predictors.graph_wavenet.config import GraphWaveNetConfig

__all__ = ["EmbeddedGraphWaveNet", "GraphWaveNet"]


def _diffuse(support: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """One diffusion step ``P X`` on every channel and frame.

    Args:
        support: ``(nodes, nodes)`` transition matrix ``P``; row ``i`` weights node ``i``'s
            neighbours.
        x: ``(batch, channels, nodes, frames)``.

    Returns:
        ``(batch, channels, nodes, frames)`` with ``out[:, :, i] = sum_j P[i, j] x[:, :, j]``.
    """
    return diffuse(support, x)


class DiffusionGraphConv(nn.Module):
    """Diffusion graph convolution (Wu et al., Sec. 3.2; the paper under study's D-GCN).

    ``Z = sum_{k=0..K} sum_s P_s^k X W_{k,s}`` over the supports ``P_s`` (forward
    ``P_f = A / rowsum(A)``, backward ``P_b = A^T / rowsum(A^T)`` and the self-adaptive
    ``A_adp``): the input and its ``K`` diffusion steps along every support are concatenated on
    the channel axis and mixed by one 1x1 convolution (the shared ``k = 0`` term ``X W_0``
    appears once), followed by dropout.

    Args:
        c_in: Input channels.
        c_out: Output channels.
        order: ``K``, diffusion steps per support.
        num_supports: Number of supports passed to :meth:`forward`.
        dropout: Dropout probability on the output.
    """

    def __init__(
        self, c_in: int, c_out: int, order: int, num_supports: int, dropout: float
    ) -> None:
        super().__init__()
        self.order = order
        self.mlp = nn.Conv2d(c_in * (1 + order * num_supports), c_out, kernel_size=1)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, supports: list[torch.Tensor]) -> torch.Tensor:
        """Applies the diffusion convolution.

        Args:
            x: ``(batch, c_in, nodes, frames)``.
            supports: ``(nodes, nodes)`` transition matrices, ``num_supports`` of them.

        Returns:
            ``(batch, c_out, nodes, frames)``.
        """
        terms = [x]
        for support in supports:
            h = x
            for _ in range(self.order):
                h = _diffuse(support, h)  # (batch, c_in, nodes, frames): P^k X
                terms.append(h)
        h = torch.cat(terms, dim=1)  # (batch, c_in * (1 + K * supports), nodes, frames)
        return self.dropout(self.mlp(h))  # (batch, c_out, nodes, frames)


class GatedTCN(nn.Module):
    """Gated dilated causal temporal convolution (Wu et al., Sec. 3.3).

    ``h = tanh(Theta_1 * x + b) * sigmoid(Theta_2 * x + c)`` with two ``(1, kernel)``
    convolutions of dilation ``d`` along the frame axis and no padding, so the sequence is
    ``(kernel - 1) d`` frames shorter and each output depends only on past frames.

    Args:
        c_in: Input channels.
        c_out: Output channels.
        kernel: Kernel length in frames.
        dilation: Dilation ``d``.
    """

    def __init__(self, c_in: int, c_out: int, kernel: int, dilation: int) -> None:
        super().__init__()
        self.filter = nn.Conv2d(c_in, c_out, kernel_size=(1, kernel), dilation=(1, dilation))
        self.gate = nn.Conv2d(c_in, c_out, kernel_size=(1, kernel), dilation=(1, dilation))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Applies the gated TCN.

        Args:
            x: ``(batch, c_in, nodes, frames)``.

        Returns:
            ``(batch, c_out, nodes, frames - (kernel - 1) * dilation)``.
        """
        return torch.tanh(self.filter(x)) * torch.sigmoid(self.gate(x))


class GraphWaveNet(nn.Module):
    """Graph WaveNet forecaster of the next ``horizon`` frames of every node (Wu et al., Fig. 3).

    The forward and backward transition matrices of ``adjacency`` are computed once here and
    kept in the ``supports`` buffer, ``(2, nodes, nodes)`` (absent when
    ``use_fixed_supports=False``). With ``adaptive_adjacency=True`` the learnable node
    embeddings ``embedding_source`` (``E1``) and ``embedding_target`` (``E2``), each
    ``(nodes, embedding_dim)`` and drawn from a standard normal as in the reference, give
    ``A_adp = softmax(relu(E1 E2^T))`` (row-wise softmax) at every forward pass.

    The input is zero-padded on the left to the receptive field (13 frames for the
    defaults) when shorter, as in the reference; when longer, only its last ``receptive_field``
    frames are used, since no output depends on older ones.

    Args:
        config: Hyper-parameters.
        num_nodes: Number of sectors ``N >= 1``.
        in_features: Features per sector and frame ``F >= 1``.
        input_frames: Length of the input window, >= 1.
        horizon: Number of future frames to predict, >= 1.
        adjacency: ``(N, N)`` non-negative adjacency (asymmetric and zero rows allowed).

    Raises:
        ValueError: On a non-positive size or an invalid adjacency.
    """

    supports: torch.Tensor | None
    embedding_source: nn.Parameter | None
    embedding_target: nn.Parameter | None

    def __init__(
        self,
        config: GraphWaveNetConfig,
        num_nodes: int,
        in_features: int,
        input_frames: int,
        horizon: int,
        adjacency: np.ndarray,
    ) -> None:
        super().__init__()
        adj = check_model_sizes(num_nodes, in_features, input_frames, horizon, adjacency)
        self.config = config
        self.num_nodes = num_nodes
        self.in_features = in_features
        self.input_frames = input_frames
        self.horizon = horizon
        self.receptive_field = config.receptive_field()

        self.sparse_operators = SparseOperators()  # P_f, P_b as CSR on large sparse graphs
        if config.use_fixed_supports:
            forward, backward = transition_matrices(adj)
            self.register_buffer("supports", torch.from_numpy(np.stack([forward, backward])))
        else:
            self.register_buffer("supports", None)
        if config.adaptive_adjacency:
            self.embedding_source = nn.Parameter(torch.randn(num_nodes, config.embedding_dim))
            self.embedding_target = nn.Parameter(torch.randn(num_nodes, config.embedding_dim))
        else:
            self.embedding_source = None
            self.embedding_target = None
        num_supports = 2 * int(config.use_fixed_supports) + int(config.adaptive_adjacency)

        res, dil, skip = config.residual_channels, config.dilation_channels, config.skip_channels
        self.start_conv = nn.Conv2d(in_features, res, kernel_size=1)
        dilations = config.dilations()
        self.tcns = nn.ModuleList(GatedTCN(res, dil, config.kernel_size, d) for d in dilations)
        self.skip_convs = nn.ModuleList(nn.Conv2d(dil, skip, kernel_size=1) for _ in dilations)
        # Graph convolution (or 1x1 conv without graph) and batch norm of every layer but the
        # last, whose residual stream would feed nothing.
        graph_convs: list[nn.Module] = []
        for _ in dilations[:-1]:
            if num_supports > 0:
                graph_convs.append(
                    DiffusionGraphConv(
                        dil, res, config.diffusion_order, num_supports, config.dropout
                    )
                )
            else:
                graph_convs.append(nn.Conv2d(dil, res, kernel_size=1))
        self.graph_convs = nn.ModuleList(graph_convs)
        self.norms = nn.ModuleList(nn.BatchNorm2d(res) for _ in dilations[:-1])
        self.end_conv_1 = nn.Conv2d(skip, config.end_channels, kernel_size=1)
        self.end_conv_2 = nn.Conv2d(config.end_channels, horizon, kernel_size=1)

    def adaptive_adjacency(self) -> torch.Tensor | None:
        """The self-adaptive adjacency ``softmax(relu(E1 E2^T))`` (Wu et al., Sec. 3.2).

        Returns:
            ``(nodes, nodes)`` with rows summing to 1, or ``None`` when disabled.
        """
        if self.embedding_source is None or self.embedding_target is None:
            return None
        scores = torch.relu(self.embedding_source @ self.embedding_target.T)  # (nodes, nodes)
        return torch.softmax(scores, dim=1)

    def _supports(self) -> list[torch.Tensor]:
        """All transition matrices of this forward pass: ``[P_f, P_b]`` and/or ``A_adp``."""
        supports: list[torch.Tensor] = []
        if self.supports is not None:
            sparse = self.sparse_operators
            supports.extend([sparse.get(self.supports[0]), sparse.get(self.supports[1])])
        adaptive = self.adaptive_adjacency()
        if adaptive is not None:
            supports.append(adaptive)
        return supports

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Predicts the next ``horizon`` frames.

        Args:
            x: ``(batch, input_frames, num_nodes, in_features)`` float32, already z-scored.

        Returns:
            ``(batch, horizon, num_nodes)``: the (scaled) count of each future frame.

        Raises:
            ValueError: If ``x`` does not have the shape the model was built for.
        """
        check_model_input(x, self.input_frames, self.num_nodes, self.in_features)
        h = x.permute(0, 3, 2, 1)  # (batch, features, nodes, frames)
        frames = h.shape[-1]
        if frames < self.receptive_field:
            h = nn.functional.pad(
                h, (self.receptive_field - frames, 0)
            )  # zeros on the left (the past)
        elif frames > self.receptive_field:
            h = h[..., -self.receptive_field :]  # (batch, features, nodes, receptive_field)
        supports = self._supports()

        h = self.start_conv(h)  # (batch, residual, nodes, receptive_field)
        # The output reads only the last frame of the summed skip connections (the reference
        # crops every earlier skip to the shorter later ones, ending at one frame), and a 1x1
        # convolution acts frame by frame, so each skip conv is applied to the last frame only.
        skip: torch.Tensor | None = None
        last = len(self.tcns) - 1
        for i, (tcn, skip_conv) in enumerate(zip(self.tcns, self.skip_convs, strict=True)):
            residual = h  # (batch, residual, nodes, frames_i)
            h = tcn(h)  # (batch, dilation, nodes, frames_i - (kernel - 1) d_i)
            s = skip_conv(h[..., -1:])  # (batch, skip, nodes, 1)
            skip = s if skip is None else skip + s
            if i == last:
                break
            graph_conv = self.graph_convs[i]
            if isinstance(graph_conv, DiffusionGraphConv):
                h = graph_conv(h, supports)  # (batch, residual, nodes, frames_{i+1})
            else:
                h = graph_conv(h)
            h = h + residual[..., -h.shape[-1] :]
            h = self.norms[i](h)
        assert skip is not None  # the config guarantees at least two layers
        out = torch.relu(skip)  # (batch, skip, nodes, 1)
        out = torch.relu(self.end_conv_1(out))  # (batch, end, nodes, 1)
        return self.end_conv_2(out).squeeze(-1)  # (batch, horizon, nodes)


class EmbeddedGraphWaveNet(EmbeddedBackbone):
    """GraphWaveNet fed through the Gaussian-kernel embedding (Eq. 3; ``graph-wavenet+embed``).

    Takes a :class:`~predictors.graph_wavenet.config.GraphWaveNetEmbedConfig`; see
    :class:`predictors.embedding.EmbeddedBackbone`.
    """

    backbone_cls = GraphWaveNet
