"""STGCN (Yu, Yin and Zhu, "Spatio-Temporal Graph Convolutional Networks: A Deep Learning
Framework for Traffic Forecasting", IJCAI 2018), written from the paper's description.

Architecture (Fig. 2 of the paper)::

    input (batch, frames, nodes, features)
      -> ST-Conv block x num_blocks   (gated temporal conv -> Chebyshev graph conv + ReLU
                                        -> gated temporal conv -> layer norm -> dropout)
      -> output layer                 (temporal conv over all remaining frames (GLU)
                                        -> layer norm -> 1x1 conv (sigmoid)
                                        -> fully connected 1x1 conv to `horizon` outputs)
      -> (batch, horizon, nodes)

Deviation from the paper: the original output layer emits a single step (multi-step forecasts
are produced by feeding predictions back in); here the final fully connected layer emits all
``horizon`` frames at once, one output channel per future frame.

Internally every tensor is laid out ``(batch, channels, nodes, frames)`` so that the temporal
convolutions are ``Conv2d`` with ``(1, Kt)`` kernels.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch
from torch import nn

from predictors.embedding import EmbeddedBackbone
from predictors.graph_ops import (
    chebyshev_polynomials,
    check_model_input,
    check_model_sizes,
    scaled_laplacian,
)
from predictors.stgcn.config import STGCNConfig

__all__ = ["STGCN", "EmbeddedSTGCN"]

Activation = Literal["glu", "relu", "sigmoid", "linear"]


class ChannelAlign(nn.Module):
    """Matches the channel count of a residual input (Yu et al., Sec. 3.3 and reference code).

    A 1x1 convolution without bias when the input has more channels than needed (bottleneck),
    zero padding of the channel axis when it has fewer, the identity otherwise.

    Args:
        c_in: Input channels.
        c_out: Wanted channels.
    """

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.c_in = c_in
        self.c_out = c_out
        self.proj = nn.Conv2d(c_in, c_out, kernel_size=1, bias=False) if c_in > c_out else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Aligns ``x``.

        Args:
            x: ``(batch, c_in, nodes, frames)``.

        Returns:
            ``(batch, c_out, nodes, frames)``.
        """
        if self.proj is not None:
            return self.proj(x)
        if self.c_in < self.c_out:
            return nn.functional.pad(
                x, (0, 0, 0, 0, 0, self.c_out - self.c_in)
            )  # zero channels appended
        return x


class TemporalConv(nn.Module):
    """Temporal convolution layer along the frame axis (Yu et al., Sec. 3.3, Eq. 7).

    A ``(1, Kt)`` convolution without padding shortens the sequence by ``Kt - 1`` frames. With
    ``activation="glu"`` it emits ``2 c_out`` channels split into ``P`` and ``Q`` and returns
    ``(P + residual) * sigmoid(Q)`` (the gated linear unit of Eq. 7 with the residual connection
    of Sec. 3.3); ``"relu"`` returns ``relu(conv + residual)``, ``"sigmoid"`` ``sigmoid(conv)``
    and ``"linear"`` the bare convolution. The residual is the input aligned to ``c_out``
    channels (:class:`ChannelAlign`) and cropped to its last ``frames - Kt + 1`` frames.

    Args:
        c_in: Input channels.
        c_out: Output channels.
        kernel: ``Kt``, the kernel length in frames.
        activation: One of ``"glu"``, ``"relu"``, ``"sigmoid"``, ``"linear"``.
    """

    def __init__(self, c_in: int, c_out: int, kernel: int, activation: Activation = "glu") -> None:
        super().__init__()
        self.kernel = kernel
        self.c_out = c_out
        self.activation = activation
        width = 2 * c_out if activation == "glu" else c_out
        self.conv = nn.Conv2d(c_in, width, kernel_size=(1, kernel))
        self.align = ChannelAlign(c_in, c_out) if activation in ("glu", "relu") else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Applies the temporal convolution.

        Args:
            x: ``(batch, c_in, nodes, frames)``.

        Returns:
            ``(batch, c_out, nodes, frames - Kt + 1)``.
        """
        # Same sums as ``self.conv(x)``, faster at large N: a channels-last weight runs oneDNN's
        # channels-last (1, Kt) kernel (about 1.3x on 700 sectors), and the GLU's halves P and
        # Q come from two convolutions with the two halves of the weight, so that the backward
        # pass adds two input gradients instead of concatenating a (batch, 2 c_out, ...) one.
        weight = self.conv.weight.contiguous(memory_format=torch.channels_last)
        bias = self.conv.bias
        assert bias is not None  # built with a bias
        if self.activation == "glu":
            c = self.c_out
            p = nn.functional.conv2d(x, weight[:c], bias[:c])  # (batch, c_out, nodes, frames')
            q = nn.functional.conv2d(x, weight[c:], bias[c:])
            return (p + self._residual(x)) * torch.sigmoid(q)
        out = nn.functional.conv2d(x, weight, bias)  # (batch, c_out, nodes, frames - Kt + 1)
        if self.activation == "relu":
            return torch.relu(out + self._residual(x))
        return torch.sigmoid(out) if self.activation == "sigmoid" else out

    def _residual(self, x: torch.Tensor) -> torch.Tensor:
        """The input aligned to ``c_out`` channels, its last ``frames - Kt + 1`` frames."""
        assert self.align is not None  # "glu" and "relu" have one
        return self.align(x)[:, :, :, self.kernel - 1 :]  # (batch, c_out, nodes, frames')


class ChebGraphConv(nn.Module):
    """Spatial graph convolution layer with Chebyshev filters (Yu et al., Sec. 3.2, Eqs. 3, 6).

    ``y = ReLU(sum_k T_k(L~) x Theta_k + b + residual)``: each frame is filtered on the graph
    with ``Ks`` Chebyshev polynomials of the scaled Laplacian, the ``Ks * c_in`` results are
    mixed into ``c_out`` channels by one learnable ``Theta`` (a 1x1 convolution), and the
    channel-aligned input is added before the ReLU (the residual of the reference code).

    Args:
        c_in: Input channels.
        c_out: Output channels.
        order: ``Ks``, the number of Chebyshev polynomials.
    """

    def __init__(self, c_in: int, c_out: int, order: int) -> None:
        super().__init__()
        self.order = order
        self.theta = nn.Conv2d(order * c_in, c_out, kernel_size=1)
        self.align = ChannelAlign(c_in, c_out)

    def forward(self, x: torch.Tensor, cheb: torch.Tensor) -> torch.Tensor:
        """Applies the graph convolution to every frame.

        The channels are mixed before the graph filters: ``sum_k T_k(L~) (x Theta_k)`` is the
        same sum as ``Theta`` applied to the stacked ``T_k(L~) x`` (the node and channel
        products commute), but the ``(nodes, nodes)`` products then run on ``c_out`` channels
        instead of ``c_in`` (16 instead of 64 for the defaults), and ``T_0 = I`` (always, see
        :func:`~predictors.graph_ops.chebyshev_polynomials`) is no product at all. Equal to the
        stacked form up to float round-off.

        Args:
            x: ``(batch, c_in, nodes, frames)``.
            cheb: ``(Ks, nodes, nodes)``, the Chebyshev polynomials ``T_k(L~)``, ``T_0 = I``.

        Returns:
            ``(batch, c_out, nodes, frames)``.
        """
        b, c, n, t = x.shape
        c_out = self.theta.out_channels
        # theta's input channel k * c_in + c is T_k x's channel c: regroup its weight by k.
        weight = self.theta.weight.reshape(c_out, self.order, c, 1, 1).transpose(0, 1)
        mixed = nn.functional.conv2d(x, weight.reshape(self.order * c_out, c, 1, 1))
        mixed = mixed.reshape(b, self.order, c_out, n, t)  # (batch, Ks, c_out, nodes, frames)
        bias = self.theta.bias
        assert bias is not None  # theta is built with a bias
        out = mixed[:, 0] + bias[:, None, None]  # T_0 = I
        if self.order > 1:
            # sum_k sum_j T_k[i, j] mixed[:, k, :, j]: one product over (k, j) for all k >= 1.
            stacked = mixed[:, 1:].permute(0, 2, 4, 1, 3)  # (batch, c_out, frames, Ks-1, nodes)
            stacked = stacked.reshape(b * c_out * t, (self.order - 1) * n)
            filters = cheb[1:].transpose(1, 2).reshape((self.order - 1) * n, n)  # ((k, j), i)
            graph = (stacked @ filters).reshape(b, c_out, t, n).transpose(2, 3)
            out = out + graph  # (batch, c_out, nodes, frames)
        return torch.relu(out + self.align(x))  # (batch, c_out, nodes, frames)


class NodeChannelLayerNorm(nn.Module):
    """Layer normalisation over (nodes, channels) of each frame, as in Yu et al.'s blocks.

    Args:
        num_nodes: Number of graph nodes.
        channels: Number of channels.
    """

    def __init__(self, num_nodes: int, channels: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm([num_nodes, channels])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalises ``x``.

        Args:
            x: ``(batch, channels, nodes, frames)``.

        Returns:
            ``(batch, channels, nodes, frames)``.
        """
        y = self.norm(x.permute(0, 3, 2, 1))  # (batch, frames, nodes, channels)
        return y.permute(0, 3, 2, 1)


class STConvBlock(nn.Module):
    """One spatio-temporal convolutional block (Yu et al., Sec. 3.4, Eq. 8, Fig. 2 middle).

    ``v' = Dropout(LayerNorm(Gamma_1 *T ReLU(Theta *G (Gamma_0 *T v))))``: a gated temporal
    convolution, a Chebyshev graph convolution with ReLU, a second gated temporal convolution,
    layer normalisation over (nodes, channels) and dropout. Shortens the sequence by
    ``2 (Kt - 1)`` frames.

    Args:
        c_in: Input channels.
        channels: Output channels of the three layers ``(temporal, spatial, temporal)``.
        num_nodes: Number of graph nodes (for the layer norm).
        temporal_kernel: ``Kt``.
        cheb_order: ``Ks``.
        dropout: Dropout probability.
    """

    def __init__(
        self,
        c_in: int,
        channels: tuple[int, int, int],
        num_nodes: int,
        temporal_kernel: int,
        cheb_order: int,
        dropout: float,
    ) -> None:
        super().__init__()
        c_t1, c_s, c_t2 = channels
        self.temporal1 = TemporalConv(c_in, c_t1, temporal_kernel, "glu")
        self.spatial = ChebGraphConv(c_t1, c_s, cheb_order)
        self.temporal2 = TemporalConv(c_s, c_t2, temporal_kernel, "glu")
        self.norm = NodeChannelLayerNorm(num_nodes, c_t2)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, cheb: torch.Tensor) -> torch.Tensor:
        """Applies the block.

        Args:
            x: ``(batch, c_in, nodes, frames)``.
            cheb: ``(Ks, nodes, nodes)`` Chebyshev polynomials.

        Returns:
            ``(batch, channels[2], nodes, frames - 2 (Kt - 1))``.
        """
        h = self.temporal1(x)  # (batch, c_t1, nodes, frames - Kt + 1)
        h = self.spatial(h, cheb)  # (batch, c_s, nodes, frames - Kt + 1)
        h = self.temporal2(h)  # (batch, c_t2, nodes, frames - 2 (Kt - 1))
        return self.dropout(self.norm(h))


class OutputLayer(nn.Module):
    """The output layer (Yu et al., Sec. 3.4, Fig. 2 right and reference code).

    A GLU temporal convolution whose kernel spans all remaining frames (collapsing them to
    one), layer normalisation, a 1x1 temporal convolution with sigmoid, and a fully connected
    1x1 convolution to ``horizon`` channels: one per future frame (the paper emits one).

    Args:
        channels: Channels of the last ST-Conv block.
        frames: Frames left after the ST-Conv blocks (>= 1).
        num_nodes: Number of graph nodes.
        horizon: Number of future frames to emit.
    """

    def __init__(self, channels: int, frames: int, num_nodes: int, horizon: int) -> None:
        super().__init__()
        self.temporal = TemporalConv(channels, channels, frames, "glu")
        self.norm = NodeChannelLayerNorm(num_nodes, channels)
        self.gate = TemporalConv(channels, channels, 1, "sigmoid")
        self.fc = nn.Conv2d(channels, horizon, kernel_size=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Maps the block features to the forecast.

        Args:
            x: ``(batch, channels, nodes, frames)``.

        Returns:
            ``(batch, horizon, nodes)``.
        """
        h = self.temporal(x)  # (batch, channels, nodes, 1)
        h = self.gate(self.norm(h))  # (batch, channels, nodes, 1)
        return self.fc(h).squeeze(-1)  # (batch, horizon, nodes)


class STGCN(nn.Module):
    """STGCN forecaster of the next ``horizon`` frames of every node (Yu et al., Fig. 2).

    The scaled Laplacian of the symmetrised adjacency and its Chebyshev polynomials are
    computed once here and kept in the ``cheb`` buffer, ``(Ks, nodes, nodes)``.

    Args:
        config: Hyper-parameters.
        num_nodes: Number of sectors ``N >= 1``.
        in_features: Features per sector and frame ``F >= 1``.
        input_frames: Length of the input window; at least ``config.min_input_frames()``
            (9 for the defaults; the paper uses 12).
        horizon: Number of future frames to predict, >= 1.
        adjacency: ``(N, N)`` non-negative adjacency (asymmetric allowed; it is symmetrised).

    Raises:
        ValueError: On a non-positive size, an invalid adjacency or a too-short input window.
    """

    cheb: torch.Tensor

    def __init__(
        self,
        config: STGCNConfig,
        num_nodes: int,
        in_features: int,
        input_frames: int,
        horizon: int,
        adjacency: np.ndarray,
    ) -> None:
        super().__init__()
        adj = check_model_sizes(num_nodes, in_features, input_frames, horizon, adjacency)
        remaining = input_frames - 2 * config.num_blocks * (config.temporal_kernel - 1)
        if remaining < 1:
            raise ValueError(
                f"input_frames={input_frames} is too short: {config.num_blocks} ST-Conv blocks "
                f"with temporal kernel {config.temporal_kernel} need at least "
                f"{config.min_input_frames()} input frames"
            )
        self.config = config
        self.num_nodes = num_nodes
        self.in_features = in_features
        self.input_frames = input_frames
        self.horizon = horizon

        cheb = chebyshev_polynomials(scaled_laplacian(adj), config.cheb_order)
        self.register_buffer("cheb", torch.from_numpy(cheb))  # (Ks, nodes, nodes)

        blocks = []
        c_in = in_features
        for _ in range(config.num_blocks):
            blocks.append(
                STConvBlock(
                    c_in,
                    config.channels,
                    num_nodes,
                    config.temporal_kernel,
                    config.cheb_order,
                    config.dropout,
                )
            )
            c_in = config.channels[2]
        self.blocks = nn.ModuleList(blocks)
        self.output = OutputLayer(c_in, remaining, num_nodes, horizon)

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
        for block in self.blocks:
            h = block(h, self.cheb)  # (batch, channels, nodes, frames')
        return self.output(h)  # (batch, horizon, nodes)


class EmbeddedSTGCN(EmbeddedBackbone):
    """STGCN fed through the Gaussian-kernel embedding (Eq. 3; ``stgcn+embed``).

    Takes a :class:`~predictors.stgcn.config.STGCNEmbedConfig`; see
    :class:`predictors.embedding.EmbeddedBackbone`.
    """

    backbone_cls = STGCN
