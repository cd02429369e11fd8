"""The parts of D2STGNN (Shao et al., VLDB 2022), each usable and testable on its own.

* :class:`EstimationGate`: the estimation gate, splitting ``X = X_dif + X_inh`` per node and
  frame from the node and time embeddings (the paper's decoupling framework).
* :func:`residual_decomposition`: ``LayerNorm(X - ReLU(backcast))`` (decoupling framework).
* :class:`LocalizedSTConv`: the localized spatial-temporal diffusion convolution over ``k_t``
  frames and ``k_s`` hops (the paper's diffusion model).
* :class:`DiffusionBlock`: that convolution with its forecast and backcast branches.
* :class:`InherentBlock`: GRU + multi-head self-attention with positional encoding, with its
  forecast and backcast branches (the paper's inherent model).
* Re-exported from :mod:`predictors.d2stgnn.graphs`: :func:`graph_powers` (the masked powers
  ``P^k ⊙ (1 - I)``, formed) and :class:`DynamicGraphLearner` (the per-sample dynamic graphs).

Every tensor inside is laid out ``(batch, frames, nodes, channels)`` unless said otherwise.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from predictors.d2stgnn.attention import attend_new_key, attend_sequence
from predictors.d2stgnn.graphs import DiffusionGraphs, DynamicGraphLearner, graph_powers

__all__ = [
    "DiffusionBlock",
    "DynamicGraphLearner",
    "EstimationGate",
    "InherentBlock",
    "LocalizedSTConv",
    "PositionalEncoding",
    "graph_powers",
    "residual_decomposition",
]


def residual_decomposition(
    x: torch.Tensor, backcast: torch.Tensor, norm: nn.Module
) -> torch.Tensor:
    """Residual decomposition ``norm(X - ReLU(backcast))`` (the reference's form).

    Args:
        x: The block's input signal. # (batch, frames, nodes, hidden)
        backcast: What the block's model explains of it. # (batch, frames, nodes, hidden)
        norm: A ``LayerNorm`` over the hidden channels.

    Returns:
        The rest, for the next block. # (batch, frames, nodes, hidden)
    """
    return norm(x - torch.relu(backcast))


class EstimationGate(nn.Module):
    """The estimation gate: the share of each node's signal that is diffusion.

    ``gate = sigmoid(FC_2(ReLU(FC_1(T^D_t || T^W_t || E_u || E_d))))``, one value in ``(0, 1)``
    per sample, frame and node, shared by all hidden channels; ``X_dif = gate * X`` goes to the
    diffusion block and ``X_inh = X - X_dif = (1 - gate) * X`` is the inherent rest. ``FC_1``
    is applied as ``W_T (T^D_t || T^W_t) + (W_E (E_u || E_d) + b)``, the node part once per
    call rather than once per sample and frame.

    Args:
        node_dim: Size of each node embedding.
        time_dim: Total size of the time embeddings of a frame (0 without time features).
        hidden: Hidden units of the MLP.
    """

    def __init__(self, node_dim: int, time_dim: int, hidden: int) -> None:
        super().__init__()
        self.fc_1 = nn.Linear(2 * node_dim + time_dim, hidden)
        self.fc_2 = nn.Linear(hidden, 1)

    def gate(
        self,
        source: torch.Tensor,
        target: torch.Tensor,
        time_emb: torch.Tensor | None,
        batch: int,
        frames: int,
    ) -> torch.Tensor:
        """The gate values.

        Args:
            source: ``E_u``. # (nodes, node_dim)
            target: ``E_d``. # (nodes, node_dim)
            time_emb: Time embeddings of the last ``frames`` frames or None.
                # (batch, frames, nodes, time_dim)
            batch: Batch size.
            frames: Frames of the signal.

        Returns:
            # (batch, frames, nodes, 1), in (0, 1)
        """
        nodes = torch.cat([source, target], dim=-1)  # (nodes, 2 node_dim)
        weight = self.fc_1.weight  # (hidden, time_dim + 2 node_dim): time columns first
        time_dim = weight.shape[1] - nodes.shape[1]
        pre = nn.functional.linear(nodes, weight[:, time_dim:], self.fc_1.bias)  # (nodes, hidden)
        if time_emb is None:
            pre = pre.expand(batch, frames, *pre.shape)
        else:
            time_part = nn.functional.linear(time_emb, weight[:, :time_dim])
            pre = time_part + pre  # (batch, frames, nodes, hidden)
        return torch.sigmoid(self.fc_2(torch.relu(pre)))

    def forward(
        self,
        x: torch.Tensor,
        source: torch.Tensor,
        target: torch.Tensor,
        time_emb: torch.Tensor | None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Splits ``x`` into its estimated diffusion and inherent parts.

        Args:
            x: The hidden signal. # (batch, frames, nodes, hidden)
            source: ``E_u``. # (nodes, node_dim)
            target: ``E_d``. # (nodes, node_dim)
            time_emb: Time embeddings of the same frames, or None.
                # (batch, frames, nodes, time_dim)

        Returns:
            ``(X_dif, X_inh)`` with ``X_dif + X_inh == X``; each (batch, frames, nodes, hidden).
        """
        gate = self.gate(source, target, time_emb, x.shape[0], x.shape[1])
        x_dif = x * gate
        return x_dif, x - x_dif


class LocalizedSTConv(nn.Module):
    """The localized spatial-temporal diffusion convolution (diffusion model).

    For the window ``X_{t-k_t+1} .. X_t`` of every output frame ``t``::

        H_j  = ReLU(W_t [X_{t-k_t+1} || .. || X_t])_j      one joint FC over the window
        out  = FC( mean_j H_j  ||  { sum_j P^k_s H_j  for every matrix s, k = 1 .. k_s } ) + drop

    ``sum_j P H_j`` is the reference's product of the localized spatial-temporal matrix
    ``[P, .., P]`` (``N x k_t N``, the same masked power for every frame of the window) with
    the window stacked on the node axis; it is computed here as ``P (sum_j H_j)``, the same
    number. With :class:`~predictors.d2stgnn.graphs.DiffusionGraphs` the masked powers are
    applied without being formed (``P (P^{k-1} X)`` less the diagonal's share); a list of
    formed matrices is applied one by one. The sequence gets ``k_t - 1`` frames shorter.

    Args:
        hidden: Channels in and out.
        kernel: ``k_t``.
        num_supports: Matrices passed to :meth:`forward` (powers included).
        dropout: Dropout probability on the output.
    """

    def __init__(self, hidden: int, kernel: int, num_supports: int, dropout: float) -> None:
        super().__init__()
        self.kernel = kernel
        self.temporal = nn.Linear(kernel * hidden, kernel * hidden, bias=False)
        self.mix = nn.Linear(hidden * (1 + num_supports), hidden)
        self.dropout = nn.Dropout(dropout)

    def forward(
        self, x: torch.Tensor, supports: DiffusionGraphs | list[torch.Tensor]
    ) -> torch.Tensor:
        """Applies the convolution.

        Args:
            x: ``(batch, frames, nodes, hidden)``, ``frames >= k_t``.
            supports: The graphs of the pass, or the masked transition-matrix powers
                themselves, each ``(nodes, nodes)`` (static) or ``(batch, nodes, nodes)``
                (dynamic, per sample).

        Returns:
            ``(batch, frames - k_t + 1, nodes, hidden)``.
        """
        b, _, n, d = x.shape
        k = self.kernel
        windows = x.unfold(1, k, 1)  # (batch, t', nodes, hidden, k_t), frames in order
        t_out = windows.shape[1]
        windows = windows.permute(0, 1, 2, 4, 3).reshape(b, t_out, n, k * d)
        h = torch.relu(self.temporal(windows)).view(b, t_out, n, k, d)
        terms = [h.mean(dim=3)]  # (batch, t', nodes, hidden): X_0
        total = h.sum(dim=3)  # (batch, t', nodes, hidden): sum over the window
        if isinstance(supports, DiffusionGraphs):
            terms.extend(supports.diffuse(total))
        else:
            for support in supports:
                if support.dim() == 2:
                    terms.append(torch.einsum("ij,btjd->btid", support, total))
                else:
                    terms.append(torch.einsum("bij,btjd->btid", support, total))
        out = self.mix(torch.cat(terms, dim=-1))  # (batch, t', nodes, hidden)
        return self.dropout(out)


class DiffusionBlock(nn.Module):
    """The diffusion block: diffusion model, forecast and backcast branches.

    * Diffusion model: :class:`LocalizedSTConv` on the gated signal ``X_dif``.
    * Forecast branch: auto-regressive in the hidden space, as in the reference: the last
      output frame is the first forecast state; each next one is the convolution of the last
      ``k_t`` states (completed with the most recent frames of ``X_dif``). ``steps`` states,
      each mapped to ``forecast_dim`` channels.
    * Backcast branch: an FC of the convolution output; the residual decomposition hands
      ``LayerNorm(X - ReLU(backcast))`` (on the last frames of the layer input ``X``) to the
      inherent block.

    Args:
        hidden: Hidden channels.
        kernel: ``k_t``.
        num_supports: Matrices of the convolution.
        forecast_dim: Channels of the forecast states.
        steps: Forecast states.
        dropout: Dropout probability.
    """

    def __init__(
        self,
        hidden: int,
        kernel: int,
        num_supports: int,
        forecast_dim: int,
        steps: int,
        dropout: float,
    ) -> None:
        super().__init__()
        self.kernel = kernel
        self.steps = steps
        self.conv = LocalizedSTConv(hidden, kernel, num_supports, dropout)
        self.forecast_fc = nn.Linear(hidden, forecast_dim)
        self.backcast_fc = nn.Linear(hidden, hidden)
        self.norm = nn.LayerNorm(hidden)

    def forward(
        self,
        x: torch.Tensor,
        x_dif: torch.Tensor,
        supports: DiffusionGraphs | list[torch.Tensor],
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`states`, then the forecast projection: ``(rest, forecast)``, the forecast
        ``(batch, steps, nodes, forecast_dim)``. Arguments as :meth:`states`."""
        rest, states = self.states(x, x_dif, supports)
        return rest, self.forecast_fc(states)  # (batch, steps, nodes, forecast_dim)

    def states(
        self,
        x: torch.Tensor,
        x_dif: torch.Tensor,
        supports: DiffusionGraphs | list[torch.Tensor],
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Runs the block up to the forecast projection ``forecast_fc``.

        Args:
            x: The layer input. # (batch, frames, nodes, hidden)
            x_dif: Its gated diffusion part. # (batch, frames, nodes, hidden)
            supports: See :meth:`LocalizedSTConv.forward`.

        Returns:
            ``(rest, states)``: the input of the inherent block
            ``(batch, frames - k_t + 1, nodes, hidden)`` and the forecast states in the hidden
            space ``(batch, steps, nodes, hidden)``.
        """
        hidden = self.conv(x_dif, supports)  # (batch, frames', nodes, hidden)
        states = [hidden[:, -1:]]  # (batch, 1, nodes, hidden) each
        for _ in range(self.steps - 1):
            recent = states[-self.kernel :]
            missing = self.kernel - len(recent)
            if missing > 0:
                recent = [x_dif[:, x_dif.shape[1] - missing :], *recent]
            states.append(self.conv(torch.cat(recent, dim=1), supports))
        backcast = self.backcast_fc(hidden)  # (batch, frames', nodes, hidden)
        rest = residual_decomposition(x[:, x.shape[1] - hidden.shape[1] :], backcast, self.norm)
        return rest, torch.cat(states, dim=1)


class PositionalEncoding(nn.Module):
    """The sinusoidal positional encoding of the Transformer, with dropout.

    Args:
        dim: Channels (any size; odd ones drop the last cosine).
        max_len: Positions precomputed.
        dropout: Dropout probability after the addition.
    """

    pe: torch.Tensor

    def __init__(self, dim: int, max_len: int, dropout: float) -> None:
        super().__init__()
        position = torch.arange(max_len, dtype=torch.float32)[:, None]  # (max_len, 1)
        freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(1e4) / dim))
        pe = torch.zeros(max_len, dim)
        pe[:, 0::2] = torch.sin(position * freq)
        pe[:, 1::2] = torch.cos(position * freq[: dim // 2])
        self.register_buffer("pe", pe[:, None, :], persistent=False)  # (max_len, 1, dim)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, offset: int = 0) -> torch.Tensor:
        """``dropout(x + PE[offset : offset + len])``.

        Args:
            x: ``(frames, rows, dim)``, sequence first.
            offset: Position of the first frame.

        Returns:
            ``(frames, rows, dim)``.
        """
        return self.dropout(x + self.pe[offset : offset + x.shape[0]])


class InherentBlock(nn.Module):
    """The inherent block: GRU + self-attention, forecast and backcast branches.

    Per node, the GRU runs over the frames; the positional encoding is added to its states and a
    multi-head self-attention over the frames gives ``Z``. Forecast branch (auto-regressive, as
    in the reference): the first state is ``Z`` of the last frame; each next one feeds the last
    state to the GRU cell, encodes the new GRU state at its position, appends it to the keys and
    attends from it (every key and value is projected once and kept, see
    :mod:`predictors.d2stgnn.attention`). Backcast: an FC of ``Z``, removed from the input by
    the residual decomposition (not built for the last layer, whose rest would feed nothing).

    Args:
        hidden: Hidden channels.
        heads: Attention heads.
        forecast_dim: Channels of the forecast states.
        steps: Forecast states.
        max_len: Frames plus forecast states (for the positional encoding).
        dropout: Dropout probability.
        backcast: Build the backcast branch and residual decomposition.
    """

    backcast_fc: nn.Linear | None
    norm: nn.LayerNorm | None

    def __init__(
        self,
        hidden: int,
        heads: int,
        forecast_dim: int,
        steps: int,
        max_len: int,
        dropout: float,
        backcast: bool = True,
    ) -> None:
        super().__init__()
        self.steps = steps
        self.gru = nn.GRUCell(hidden, hidden)
        self.rnn_dropout = nn.Dropout(dropout)
        self.position = PositionalEncoding(hidden, max_len, dropout)
        self.attention = nn.MultiheadAttention(hidden, heads, dropout=dropout)
        self.attention_dropout = nn.Dropout(dropout)
        self.forecast_fc = nn.Linear(hidden, forecast_dim)
        self.backcast_fc = nn.Linear(hidden, hidden) if backcast else None
        self.norm = nn.LayerNorm(hidden) if backcast else None

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor]:
        """:meth:`states`, then the forecast projection: ``(rest, forecast)``, the forecast
        ``(batch, steps, nodes, forecast_dim)``."""
        rest, states = self.states(x)
        return rest, self.forecast_fc(states)  # (batch, steps, nodes, forecast_dim)

    def states(self, x: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor]:
        """Runs the block up to the forecast projection ``forecast_fc``.

        Args:
            x: The inherent signal. # (batch, frames, nodes, hidden)

        Returns:
            ``(rest, states)``: the next layer's input ``(batch, frames, nodes, hidden)`` (None
            without the backcast branch) and the forecast states in the hidden space
            ``(batch, steps, nodes, hidden)`` (a strided view).
        """
        b, t, n, d = x.shape
        seq = x.permute(1, 0, 2, 3).reshape(t, b * n, d)  # (frames, batch * nodes, hidden)
        state = seq.new_zeros(b * n, d)
        states = []
        for i in range(t):
            state = self.gru(seq[i], state)
            states.append(state)
        keys = self.position(self.rnn_dropout(torch.stack(states)))  # (frames, b n, hidden)
        z, cache = attend_sequence(self.attention, keys)
        z = self.attention_dropout(z)  # (frames, batch * nodes, hidden)
        outputs = [z[-1:]]
        for step in range(1, self.steps):
            state = self.gru(outputs[-1][0], state)
            new_key = self.position(self.rnn_dropout(state[None]), offset=t + step - 1)
            out, cache = attend_new_key(self.attention, new_key, cache)  # keys so far + new
            outputs.append(self.attention_dropout(out))  # (1, batch * nodes, hidden)
        forecast = torch.cat(outputs, dim=0).reshape(self.steps, b, n, d).transpose(0, 1)
        if self.backcast_fc is None or self.norm is None:
            return None, forecast
        backcast = self.backcast_fc(z.reshape(t, b, n, d).transpose(0, 1))
        return residual_decomposition(x, backcast, self.norm), forecast
