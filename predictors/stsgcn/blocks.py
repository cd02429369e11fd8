"""STSGCN's fully connected layers: the per-window STSGCM weights and the per-horizon outputs."""

from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["GroupedLinear", "HorizonOutputs"]


class GroupedLinear(nn.Module):
    """``groups`` independent fully connected layers applied to ``groups`` inputs at once.

    Group ``g`` maps ``x[:, g]`` with its own ``W_g`` and ``b_g``. The weights are drawn
    uniformly with variance ``gain^2 / c_in`` and the biases are 0. With ``groups = 1`` the one
    layer is shared by every group of the input (the "sharing" STSGCM).

    Args:
        groups: Number of independent layers.
        c_in: Input channels.
        c_out: Output channels.
        gain: Initialisation gain (2 before a GLU, ``sqrt(2)`` before a ReLU).
    """

    def __init__(self, groups: int, c_in: int, c_out: int, gain: float) -> None:
        super().__init__()
        bound = gain * math.sqrt(3.0 / c_in)  # uniform(-b, b) has variance b^2 / 3
        self.weight = nn.Parameter(torch.empty(groups, c_in, c_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.zeros(groups, c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Applies the layers.

        Args:
            x: ``(groups', batch, rows, c_in)``; ``groups' == groups`` or, with one group, any.

        Returns:
            ``(groups', batch, rows, c_out)``.
        """
        g, b, r, c = x.shape
        if self.weight.shape[0] == 1:  # shared: one matrix product over everything
            out = torch.addmm(self.bias[0], x.reshape(g * b * r, c), self.weight[0])
        else:  # out[g] = bias[g] + x[g] W[g], with the bias add fused
            out = torch.baddbmm(self.bias[:, None, :], x.reshape(g, b * r, c), self.weight)
        return out.reshape(g, b, r, -1)


class HorizonOutputs(nn.Module):
    """One two-layer fully connected output network per horizon step (Song et al., Fig. 3).

    Each node's remaining frames are flattened to ``frames * channels`` features (frame-major,
    as in the reference) and step ``h`` predicts ``y_h = FC_h2(ReLU(FC_h1(features)))``; the
    ``horizon`` networks have separate weights (computed together with stacked weights).

    Args:
        frames: Frames left after the STSGCLs.
        channels: Channels of the last STSGCL.
        hidden: Hidden units of each network (128 in the reference).
        horizon: Number of networks (future frames).
    """

    def __init__(self, frames: int, channels: int, hidden: int, horizon: int) -> None:
        super().__init__()
        c_in = frames * channels
        bound1, bound2 = 1.0 / math.sqrt(c_in), 1.0 / math.sqrt(hidden)
        self.weight1 = nn.Parameter(torch.empty(horizon, c_in, hidden).uniform_(-bound1, bound1))
        self.bias1 = nn.Parameter(torch.empty(horizon, hidden).uniform_(-bound1, bound1))
        self.weight2 = nn.Parameter(torch.empty(horizon, hidden).uniform_(-bound2, bound2))
        self.bias2 = nn.Parameter(torch.empty(horizon).uniform_(-bound2, bound2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Maps the STSGCL features to the forecast.

        Args:
            x: ``(frames, batch, nodes, channels)`` (frame-major, see :class:`STSGCN`).

        Returns:
            ``(batch, horizon, nodes)``.
        """
        t, b, n, c = x.shape
        horizon, k, hidden = self.weight1.shape
        h = x.permute(1, 2, 0, 3).reshape(b * n, t * c)  # (batch nodes, frames * channels)
        # All first layers in one matrix product: (k, horizon * hidden) holds W_h1 side by side;
        # the bias add is fused into it and the ReLU is applied in place.
        w1 = self.weight1.permute(1, 0, 2).reshape(k, horizon * hidden)
        h = torch.addmm(self.bias1.reshape(-1), h, w1).relu_()  # (batch nodes, horizon hidden)
        # All second layers in one matrix product too: y_h = h_h . w_h2 + b_h2 with the
        # block-diagonal (horizon hidden, horizon) matrix of the w_h2 (the other entries are 0),
        # instead of element-wise products and sums over the (batch nodes, horizon hidden)
        # hidden units.
        eye = torch.eye(horizon, dtype=h.dtype, device=h.device)
        w2 = (self.weight2[:, :, None] * eye[:, None, :]).reshape(horizon * hidden, horizon)
        y = torch.addmm(self.bias2, h, w2)  # (batch nodes, horizon)
        return y.view(b, n, horizon).transpose(1, 2)  # (batch, horizon, nodes)
