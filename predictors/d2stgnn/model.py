"""D2STGNN (Shao, Zhang, Wang, Wei and Xu, "Decoupled Dynamic Spatial-Temporal Graph Neural
Network for Traffic Forecasting", VLDB 2022), written from the paper's description and checked
against its reference code (github.com/zezhishao/D2STGNN).

Architecture (the paper's overview figure)::

    input (batch, frames, nodes, features), left-padded to the receptive field (11 frames)
      time of day / day of week -> embeddings T^D, T^W   node embeddings E_u, E_d
      dynamic graph learner(count history, E, T of the last frame, P_f, P_b)
        -> per-sample masked powers of the forward / backward dynamic graphs
      adaptive graph softmax(relu(E_u E_d^T)) -> masked powers
      X = FC(signal features)                                     (counts -> hidden)
      -> decoupled layer x num_layers:
           X_dif, X_inh = gate X, (1 - gate) X      estimation gate(E, T)
           rest, f_dif = diffusion block(X, X_dif)  localized ST conv; forecast / backcast;
                                                    rest = LN(X - ReLU(backcast))  (k_t-1 shorter)
           X, f_inh    = inherent block(rest)       GRU + MSA; forecast / backcast
      -> sum of all f_dif and f_inh         (batch, steps, nodes, forecast_dim)
         (one product of all blocks' states side by side with their forecast_fc weights)
      -> ReLU -> FC (output_hidden) -> ReLU -> FC (gap)   each state gives ``gap`` frames
      -> (batch, steps * gap, nodes), the first ``horizon`` frames -> (batch, horizon, nodes)

``steps = ceil(horizon / gap)`` (the reference has ``horizon = 12``, ``gap = 3``: 4 states).

Input features: feature 0 is the scaled count. ``time_of_day_feature`` (default 1) and
``day_of_week_feature`` (default 2) are read as this package's time features (time of day in
``[0, 1)``, day of week / 7) when they exist (index ``< in_features``) and become embedding
indices (``floor(t * time_of_day_slots)``, ``round(7 w)``, clamped to the tables); every other
feature is signal, embedded by the first FC (the reference uses the counts only; here the
``+embed`` variant's extra channels are signal too). Without time features the gate and the
dynamic graph learner use the node embeddings (and the count history) alone. With
``time_of_day=False`` and/or ``day_of_week=False`` in the data pipeline the features move;
set the two indices accordingly (or to None).

Deviations from the reference, and why:

* No fixed batch size: every reshape uses the input's own sizes.
* The dynamic graph learner normalises its history features with a ``LayerNorm`` instead of a
  ``BatchNorm1d`` over ``batch * nodes`` rows, which fails in training for one sample of one
  sector and makes a sample's graph depend on the other samples of its batch.
* In the inherent forecast branch the GRU carries its own state and each new state gets the
  positional encoding of its position once; the reference re-adds the encoding to the whole
  key sequence at every step (so the older keys accumulate it) and feeds the encoded,
  dropped-out state back into the GRU.
* ``horizon`` need not be a multiple of ``gap``: the last forecast state's extra frames are
  cut; inputs shorter than the receptive field are zero-padded on the left (the time features
  of the padding repeat the first frame's).
* ``sum_j P X_{t-j}`` of the localized convolution is computed as ``P sum_j X_{t-j}`` (the
  same number as the reference's ``N x k_t N`` matrix product, with less memory).
* The last layer's inherent block has no backcast branch / residual decomposition: only the
  forecast branches reach the output, so the reference's are unused weights (``d^2 + 3d``).

How the products are computed (the same numbers as the direct forms up to float round-off;
``tests/predictors/test_d2stgnn_equivalence.py`` keeps the direct forms and compares them):

* No power of a graph is formed: ``(P^k ⊙ (1 - I)) X = P (P^{k-1} X) - diag(P^k) ⊙ X``
  (:class:`~predictors.d2stgnn.graphs.DiffusionGraphs`); the forward and backward dynamic
  graphs are applied in one batched product, the static ones in one
  (:mod:`predictors.d2stgnn.products`).
  :meth:`D2STGNN.supports` still returns the formed masked powers, for inspection.
* The dynamic graph ``softmax(S) ⊙ (M + 1e-7)``, row-normalised, is ``softmax(S + log(M +
  1e-7))``: one softmax.
* The inherent block's attention projects each key and value once
  (:mod:`predictors.d2stgnn.attention`) instead of all of them at every forecast step.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from predictors.d2stgnn.blocks import (
    DiffusionBlock,
    DynamicGraphLearner,
    EstimationGate,
    InherentBlock,
    graph_powers,
)
from predictors.d2stgnn.config import D2STGNNConfig
from predictors.d2stgnn.graphs import DiffusionGraphs
from predictors.embedding import EmbeddedBackbone
from predictors.graph_ops import check_model_input, check_model_sizes, transition_matrices

__all__ = ["D2STGNN", "DecoupledLayer", "EmbeddedD2STGNN"]

_DAYS = 7


class DecoupledLayer(nn.Module):
    """One decoupled spatial-temporal layer: estimation gate, diffusion and inherent blocks.

    Args:
        config: Hyper-parameters.
        time_dim: Total time-embedding size of a frame (0 without time features).
        steps: Forecast states.
        max_len: Frames plus forecast states (positional encoding).
        last: The last layer: its inherent block has no backcast (its rest would feed nothing).
    """

    def __init__(
        self, config: D2STGNNConfig, time_dim: int, steps: int, max_len: int, last: bool = False
    ) -> None:
        super().__init__()
        self.gate = EstimationGate(config.node_dim, time_dim, config.gate_hidden)
        self.diffusion = DiffusionBlock(
            config.hidden_dim,
            config.temporal_kernel,
            config.num_supports(),
            config.forecast_dim,
            steps,
            config.dropout,
        )
        self.inherent = InherentBlock(
            config.hidden_dim,
            config.num_heads,
            config.forecast_dim,
            steps,
            max_len,
            config.dropout,
            backcast=not last,
        )

    def forward(
        self,
        x: torch.Tensor,
        supports: DiffusionGraphs | list[torch.Tensor],
        source: torch.Tensor,
        target: torch.Tensor,
        time_emb: torch.Tensor | None,
    ) -> tuple[torch.Tensor | None, torch.Tensor, torch.Tensor]:
        """:meth:`states`, then both blocks' forecast projections: ``(next input or None,
        diffusion forecast, inherent forecast)``, the forecasts ``(batch, steps, nodes,
        forecast_dim)``. Arguments as :meth:`states`."""
        out, states_dif, states_inh = self.states(x, supports, source, target, time_emb)
        forecast_dif = self.diffusion.forecast_fc(states_dif)
        return out, forecast_dif, self.inherent.forecast_fc(states_inh)

    def forecast_heads(self) -> tuple[nn.Linear, nn.Linear]:
        """The forecast projections of the diffusion and inherent blocks, in that order."""
        return self.diffusion.forecast_fc, self.inherent.forecast_fc

    def states(
        self,
        x: torch.Tensor,
        supports: DiffusionGraphs | list[torch.Tensor],
        source: torch.Tensor,
        target: torch.Tensor,
        time_emb: torch.Tensor | None,
    ) -> tuple[torch.Tensor | None, torch.Tensor, torch.Tensor]:
        """Runs the layer up to the blocks' forecast projections (the model applies all the
        layers' projections as one product).

        Args:
            x: ``(batch, frames, nodes, hidden)``.
            supports: The graphs of the pass (or their masked powers, formed).
            source: ``E_u``. # (nodes, node_dim)
            target: ``E_d``. # (nodes, node_dim)
            time_emb: Time embeddings of the whole (padded) input or None.
                # (batch, input frames, nodes, time_dim)

        Returns:
            ``(next input (batch, frames - k_t + 1, nodes, hidden) or None for the last layer,
            diffusion states, inherent states)``, the states ``(batch, steps, nodes, hidden)``.
        """
        t = x.shape[1]
        frames_emb = None if time_emb is None else time_emb[:, time_emb.shape[1] - t :]
        x_dif, _ = self.gate(x, source, target, frames_emb)
        rest, states_dif = self.diffusion.states(x, x_dif, supports)
        out, states_inh = self.inherent.states(rest)
        return out, states_dif, states_inh


class D2STGNN(nn.Module):
    """D2STGNN forecaster of the next ``horizon`` frames of every node (Shao et al.).

    Buffers: ``transitions`` ``(2, nodes, nodes)``, the forward and backward transition
    matrices of ``adjacency`` (the dynamic graphs' masks and, with ``predefined_graph``,
    supports of the convolution). Parameters of note: ``node_embedding_source`` (``E_u``) and
    ``node_embedding_target`` (``E_d``), ``(nodes, node_dim)``, and the tables
    ``time_of_day_embedding`` ``(time_of_day_slots, time_dim)`` and ``day_of_week_embedding``
    ``(7, time_dim)`` when the input has those features (Xavier-uniform, as in the reference).

    Args:
        config: Hyper-parameters.
        num_nodes: Number of sectors ``N >= 1``.
        in_features: Features per sector and frame ``F >= 1`` (the scaled count first).
        input_frames: Length of the input window, >= 1.
        horizon: Number of future frames to predict, >= 1.
        adjacency: ``(N, N)`` non-negative adjacency (asymmetric and zero rows allowed).

    Raises:
        ValueError: On a non-positive size or an invalid adjacency.
    """

    transitions: torch.Tensor
    time_of_day_embedding: nn.Parameter | None
    day_of_week_embedding: nn.Parameter | None
    graph_learner: DynamicGraphLearner | None

    def __init__(
        self,
        config: D2STGNNConfig,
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
        self.frames = max(input_frames, config.receptive_field())
        self.steps = math.ceil(horizon / config.gap)

        def present(index: int | None) -> int | None:
            return index if index is not None and index < in_features else None

        self.tod_feature = present(config.time_of_day_feature)
        self.dow_feature = present(config.day_of_week_feature)
        time_features = {i for i in (self.tod_feature, self.dow_feature) if i is not None}
        self.signal_features = [i for i in range(in_features) if i not in time_features]
        time_dim = config.time_dim * len(time_features)

        forward, backward = transition_matrices(adj)
        self.register_buffer("transitions", torch.from_numpy(np.stack([forward, backward])))
        self.node_embedding_source = nn.Parameter(torch.empty(num_nodes, config.node_dim))
        self.node_embedding_target = nn.Parameter(torch.empty(num_nodes, config.node_dim))
        nn.init.xavier_uniform_(self.node_embedding_source)
        nn.init.xavier_uniform_(self.node_embedding_target)
        self.time_of_day_embedding = None
        self.day_of_week_embedding = None
        if self.tod_feature is not None:
            self.time_of_day_embedding = nn.Parameter(
                nn.init.xavier_uniform_(torch.empty(config.time_of_day_slots, config.time_dim))
            )
        if self.dow_feature is not None:
            self.day_of_week_embedding = nn.Parameter(
                nn.init.xavier_uniform_(torch.empty(_DAYS, config.time_dim))
            )

        self.start = nn.Linear(len(self.signal_features), config.hidden_dim)
        self.graph_learner = (
            DynamicGraphLearner(
                self.frames,
                config.hidden_dim,
                config.node_dim,
                time_dim,
                config.spatial_order,
                config.dropout,
            )
            if config.dynamic_graph
            else None
        )
        max_len = self.frames + self.steps
        last = config.num_layers - 1
        self.layers = nn.ModuleList(
            DecoupledLayer(config, time_dim, self.steps, max_len, last=i == last)
            for i in range(config.num_layers)
        )
        self.out_fc_1 = nn.Linear(config.forecast_dim, config.output_hidden)
        self.out_fc_2 = nn.Linear(config.output_hidden, config.gap)

    def adaptive_graph(self) -> torch.Tensor:
        """The self-adaptive transition matrix ``softmax(relu(E_u E_d^T))`` (rows sum to 1)."""
        scores = self.node_embedding_source @ self.node_embedding_target.T  # (nodes, nodes)
        return torch.softmax(torch.relu(scores), dim=1)

    def _pad(self, x: torch.Tensor) -> torch.Tensor:
        """Left-pads ``x`` to the receptive field: zero signal, the first frame's time."""
        missing = self.frames - x.shape[1]
        if missing <= 0:
            return x
        pad = x[:, :1].expand(x.shape[0], missing, *x.shape[2:]).clone()
        pad[..., self.signal_features] = 0.0
        return torch.cat([pad, x], dim=1)  # (batch, frames, nodes, features)

    def time_embeddings(self, x: torch.Tensor) -> torch.Tensor | None:
        """``T^D || T^W`` of every frame, or None without time features.

        Args:
            x: ``(batch, frames, nodes, features)``.

        Returns:
            ``(batch, frames, nodes, time_dim * (number of time features))`` or None.
        """
        parts = []
        if self.time_of_day_embedding is not None and self.tod_feature is not None:
            slots = self.time_of_day_embedding.shape[0]
            index = torch.floor(x[..., self.tod_feature] * slots).clamp(0, slots - 1).long()
            parts.append(self.time_of_day_embedding[index])
        if self.day_of_week_embedding is not None and self.dow_feature is not None:
            index = torch.round(x[..., self.dow_feature] * _DAYS).clamp(0, _DAYS - 1).long()
            parts.append(self.day_of_week_embedding[index])
        return torch.cat(parts, dim=-1) if parts else None

    def supports(self, x: torch.Tensor, time_emb: torch.Tensor | None) -> list[torch.Tensor]:
        """All masked transition-matrix powers of this forward pass, formed.

        :meth:`forward` applies the same supports without forming them
        (:meth:`diffusion_graphs`); this is for inspection.

        Args:
            x: The padded input. # (batch, frames, nodes, features)
            time_emb: Its time embeddings or None. # (batch, frames, nodes, time_dim)

        Returns:
            The dynamic graphs' powers ``(batch, nodes, nodes)``, then the adaptive graph's and
            the pre-defined transition matrices' ``(nodes, nodes)``, as enabled.
        """
        order = self.config.spatial_order
        supports: list[torch.Tensor] = []
        if self.graph_learner is not None:
            supports.extend(
                self.graph_learner(
                    x[..., 0],
                    self.node_embedding_source,
                    self.node_embedding_target,
                    None if time_emb is None else time_emb[:, -1],
                    self.transitions,
                )
            )
        if self.config.adaptive_graph:
            supports.extend(graph_powers(self.adaptive_graph(), order))
        if self.config.predefined_graph:
            supports.extend(graph_powers(self.transitions[0], order))
            supports.extend(graph_powers(self.transitions[1], order))
        return supports

    def diffusion_graphs(self, x: torch.Tensor, time_emb: torch.Tensor | None) -> DiffusionGraphs:
        """The transition matrices of this forward pass, applied without forming powers.

        The same supports, in the same order, as :meth:`supports`.

        Args:
            x: The padded input. # (batch, frames, nodes, features)
            time_emb: Its time embeddings or None. # (batch, frames, nodes, time_dim)

        Returns:
            The dynamic graphs ``(batch, 2, nodes, nodes)`` and the static ones (the adaptive
            graph, then the pre-defined forward and backward matrices, as enabled).
        """
        dynamic = None
        if self.graph_learner is not None:
            dynamic = self.graph_learner.graphs(
                x[..., 0],
                self.node_embedding_source,
                self.node_embedding_target,
                None if time_emb is None else time_emb[:, -1],
                self.transitions,
            )
        static = []
        if self.config.adaptive_graph:
            static.append(self.adaptive_graph()[None])
        if self.config.predefined_graph:
            static.append(self.transitions)
        stacked = None if not static else static[0] if len(static) == 1 else torch.cat(static)
        return DiffusionGraphs(self.config.spatial_order, dynamic, stacked)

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
        x = self._pad(x)  # (batch, frames, nodes, features)
        time_emb = self.time_embeddings(x)
        supports = self.diffusion_graphs(x, time_emb)
        h: torch.Tensor | None = self.start(x[..., self.signal_features])  # (b, t, n, hidden)
        layers = [layer for layer in self.layers if isinstance(layer, DecoupledLayer)]
        states: list[torch.Tensor] = []
        for layer in layers:
            assert h is not None  # only the last layer returns None
            h, s_dif, s_inh = layer.states(
                h, supports, self.node_embedding_source, self.node_embedding_target, time_emb
            )
            states.extend([s_dif, s_inh])  # (batch, steps, nodes, hidden) each
        # The sum over blocks of forecast_fc(states): one product of all states side by side.
        heads = [fc for layer in layers for fc in layer.forecast_heads()]
        weight = torch.cat([fc.weight for fc in heads], dim=1)  # (forecast_dim, 2 L hidden)
        bias = torch.stack([fc.bias for fc in heads]).sum(dim=0)  # (forecast_dim,)
        forecast = nn.functional.linear(torch.cat(states, dim=-1), weight, bias)  # (b, s, n, fc)
        out = self.out_fc_2(torch.relu(self.out_fc_1(torch.relu(forecast))))  # (b, s, n, gap)
        b, s, n, g = out.shape
        out = out.permute(0, 1, 3, 2).reshape(b, s * g, n)  # frame s * gap + g
        return out[:, : self.horizon]  # (batch, horizon, nodes)


class EmbeddedD2STGNN(EmbeddedBackbone):
    """D2STGNN fed through the Gaussian-kernel embedding (Eq. 3; ``d2stgnn+embed``).

    Takes a :class:`~predictors.d2stgnn.config.D2STGNNEmbedConfig`; see
    :class:`predictors.embedding.EmbeddedBackbone`. The embedding's channels come after the
    input features, so the time features keep their indices.
    """

    backbone_cls = D2STGNN
