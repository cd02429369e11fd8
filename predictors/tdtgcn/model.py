"""TDTGCN, the Temporal Decoupled Tri-Spatial Graph Convolutional Network (paper Sec. IV-A and
the caption of its TDTGCN figure), written from the paper's description.

Architecture::

    input (batch, frames, nodes, features), z-scored
      -> MSTSF block:
           Gaussian-kernel embedding (Eq. 3): + X~ and the kernel activations as channels
           start 1x1 conv -> h0 (channels)
           FFT top-k periods, 2-D CNN per period, amplitude-softmax fusion   (TimesNet)
           DWT bands (PyWavelets operators, differentiable), 1x1 mix
           1x1 fuse of [h0, FFT(h0), DWT(h0)]
      -> left zero-pad to the receptive field when the window is shorter
      -> 3-D ST-GCN block x 4 (dilations 1, 2, 1, 2), residual + batch norm:
           G-TCN (Eq. 5) -> D-GCN (Eq. 6) + DH-GCN (Eq. 7, dual transformation) + Hetero-GCN
           skip connection from every block
      -> ReLU(sum of skips) -> conv over the remaining frames -> ReLU: the latent X~ (D per node)
      -> reverse mapping (mixture, Eq. 4): mean and spread
      -> ModelOutput(mean (batch, horizon, nodes), std, aux_loss = embedding reconstruction)

The fixed graph matrices come from the adjacency the model is given
(:func:`predictors.tdtgcn.blocks.graph_structures`) and are buffers. Every switch of
:class:`~predictors.tdtgcn.config.TDTGCNConfig` removes its part.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from predictors.embedding import GaussianKernelEmbedding
from predictors.graph_ops import (
    SparseOperators,
    check_model_input,
    check_model_sizes,
    derive_now_and_after_load,
)
from predictors.tdtgcn.blocks import (
    DWTBands,
    FFTPeriodBlock,
    GraphTensors,
    IncidencePairs,
    ReverseMapping,
    STBlock,
    graph_structures,
    incidence_pairs,
)
from predictors.tdtgcn.config import TDTGCNConfig
from predictors.tdtgcn.hypergraph import PairPattern, pair_pattern
from predictors.train import ModelOutput

__all__ = ["MSTSF", "TDTGCN"]


class MSTSF(nn.Module):
    """Multi-scale time-series feature fusion block (Sec. IV-A, left of the TDTGCN figure).

    Args:
        config: Hyper-parameters (``use_embedding``, ``use_fft``, ``use_dwt`` and sizes).
        in_features: Input features per sector and frame.
        frames: Input window length.
    """

    def __init__(self, config: TDTGCNConfig, in_features: int, frames: int) -> None:
        super().__init__()
        c = config.channels
        self.embedding = (
            GaussianKernelEmbedding(frames, config.embed_kernels) if config.use_embedding else None
        )
        f_in = in_features + (self.embedding.extra_features if self.embedding is not None else 0)
        self.start = nn.Conv2d(f_in, c, kernel_size=1)
        self.fft = (
            FFTPeriodBlock(c, frames, config.k_top, config.period_kernel)
            if config.use_fft and frames >= 2
            else None
        )
        self.dwt = (
            DWTBands(c, frames, config.wavelet, config.dwt_levels) if config.use_dwt else None
        )
        parts = 1 + int(self.fft is not None) + int(self.dwt is not None)
        self.fuse = nn.Conv2d(c * parts, c, kernel_size=1) if parts > 1 else None

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``x`` (B, T, N, F) -> (features (B, C, N, T), reconstruction loss or None)."""
        aux = None
        if self.embedding is not None:
            emb = self.embedding(x)
            x, aux = emb.features, emb.loss  # (B, T, N, F + 1 + k)
        h0 = self.start(x.permute(0, 3, 2, 1))  # (B, C, N, T)
        parts = [h0]
        if self.fft is not None:
            parts.append(self.fft(h0))
        if self.dwt is not None:
            parts.append(self.dwt(h0))
        if self.fuse is None:
            return h0, aux
        return self.fuse(torch.cat(parts, dim=1)), aux


class TDTGCN(nn.Module):
    """TDTGCN forecaster of the next ``horizon`` frames of every sector (paper Sec. IV-A).

    Buffers (from ``adjacency``): ``supports`` ``(2, N, N)`` (``P_f``, ``P_b``), ``incidence``
    ``(N, E)``, ``edge_rows`` / ``edge_cols`` (its nonzeros), ``edge_distance`` ``(E,)`` and
    ``relation_transitions`` ``(R, N, N)``; not saved: ``pair_*``, the hyperedges' end pairs
    (:func:`~predictors.tdtgcn.hypergraph.incidence_pairs`), and ``pair_pattern``, their sparse
    pattern on large sparse graphs (derived from ``incidence``, again after
    ``load_state_dict``). There the hypergraph operators are applied by their nonzeros and the
    relation transitions with at most 5 % nonzeros as CSR: equal to the dense products up to
    float round-off (tests compare them); below 128 sectors nothing changes. Parameters
    ``embedding_source`` / ``embedding_target`` ``(N, node_embedding_dim)`` give ``A_adp =
    softmax(relu(E1 E2^T))`` (with the D-GCN).

    Args:
        config: Hyper-parameters.
        num_nodes: Sectors ``N >= 1``.
        in_features: Features per sector and frame ``F >= 1`` (the scaled count first).
        input_frames: Window length ``>= 1``.
        horizon: Frames forecast ``>= 1``.
        adjacency: ``(N, N)`` non-negative adjacency.

    Raises:
        ValueError: On a non-positive size or an invalid adjacency.
    """

    supports: torch.Tensor
    incidence: torch.Tensor
    edge_rows: torch.Tensor
    edge_cols: torch.Tensor
    edge_distance: torch.Tensor
    relation_transitions: torch.Tensor
    pair_rows: torch.Tensor
    pair_cols: torch.Tensor
    pair_edges: torch.Tensor
    pair_nz_rows: torch.Tensor
    pair_nz_cols: torch.Tensor
    pair_pattern: PairPattern | None
    embedding_source: nn.Parameter | None
    embedding_target: nn.Parameter | None

    def __init__(
        self,
        config: TDTGCNConfig,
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
        self.frames = max(input_frames, self.receptive_field)  # after left padding

        g = graph_structures(adj, config.strong_quantile)
        rows, cols = np.nonzero(g.incidence)
        self.sparse_operators = SparseOperators()  # P_f, P_b as CSR on large sparse graphs
        self.register_buffer("supports", torch.from_numpy(np.stack([g.forward, g.backward])))
        self.register_buffer("incidence", torch.from_numpy(g.incidence))
        self.register_buffer("edge_rows", torch.from_numpy(rows.astype(np.int64)))
        self.register_buffer("edge_cols", torch.from_numpy(cols.astype(np.int64)))
        self.register_buffer("edge_distance", torch.from_numpy(g.edge_distance))
        self.register_buffer("relation_transitions", torch.from_numpy(g.relation_transitions))
        derive_now_and_after_load(self)  # the end pairs, again after load_state_dict
        if config.use_dgcn:
            dim = config.node_embedding_dim
            self.embedding_source = nn.Parameter(torch.randn(num_nodes, dim))
            self.embedding_target = nn.Parameter(torch.randn(num_nodes, dim))
        else:
            self.embedding_source = None
            self.embedding_target = None

        c = config.channels
        self.mstsf = MSTSF(config, in_features, input_frames)
        self.blocks = nn.ModuleList(
            STBlock(
                c,
                config.skip_channels,
                config.kernel_size,
                d,
                config.diffusion_order,
                num_supports=3 if config.use_dgcn else 0,
                incidence=g.incidence if config.use_hypergraph else None,
                num_relations=g.relations.shape[0] if config.use_hetero else 0,
                dropout=config.dropout,
            )
            for d in config.dilations()
        )
        remaining = self.frames - (self.receptive_field - 1)
        self.end = nn.Conv2d(config.skip_channels, config.end_channels, kernel_size=(1, remaining))
        d_lat = config.end_channels
        self.decoder: nn.Module = (
            ReverseMapping(d_lat, horizon, config.mixture_components, config.spread_trains_mean)
            if config.use_reverse_mapping
            else nn.Linear(d_lat, horizon)
        )

    def adaptive_adjacency(self) -> torch.Tensor | None:
        """``A_adp = softmax(relu(E1 E2^T))`` row-wise (Eq. 6) # (N, N), None without D-GCN."""
        if self.embedding_source is None or self.embedding_target is None:
            return None
        return torch.softmax(torch.relu(self.embedding_source @ self.embedding_target.T), dim=1)

    def derive_from_buffers(self) -> None:
        """The hyperedges' end pairs and their sparse pattern, from ``incidence``: derived, not
        saved (checkpoints keep their keys), and built again after ``load_state_dict`` (weights
        of another graph of the same size bring that graph's incidence)."""
        pairs = incidence_pairs(self.incidence.detach().cpu().numpy())
        pairs = IncidencePairs(*(p.to(self.incidence.device) for p in pairs))
        for field, value in zip(IncidencePairs._fields, pairs, strict=True):
            self.register_buffer(f"pair_{field}", value, persistent=False)
        self.pair_pattern = pair_pattern(pairs, self.num_nodes)

    def graph_tensors(self) -> GraphTensors:
        """The graph matrices of this forward pass."""
        adaptive = self.adaptive_adjacency()
        sparse = self.sparse_operators
        fixed = [sparse.get(self.supports[0]), sparse.get(self.supports[1])]
        supports = [] if adaptive is None else [*fixed, adaptive]
        relations: torch.Tensor | list[torch.Tensor] = self.relation_transitions
        as_csr = [sparse.get(relations[r]) for r in range(self.relation_transitions.shape[0])]
        if any(op.layout == torch.sparse_csr for op in as_csr):
            relations = as_csr  # the sparse ones as CSR, the others (two-hop) stay dense
        return GraphTensors(
            supports=supports,
            incidence=self.incidence,
            edge_rows=self.edge_rows,
            edge_cols=self.edge_cols,
            edge_distance=self.edge_distance,
            relation_transitions=relations,
            pairs=IncidencePairs(
                self.pair_rows,
                self.pair_cols,
                self.pair_edges,
                self.pair_nz_rows,
                self.pair_nz_cols,
            ),
            pair_pattern=self.pair_pattern,
        )

    def latent(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The latent ``X~`` per sector (B, N, D) and the embedding's reconstruction loss."""
        check_model_input(x, self.input_frames, self.num_nodes, self.in_features)
        h, aux = self.mstsf(x)  # (B, C, N, I)
        if h.shape[-1] < self.frames:
            h = nn.functional.pad(h, (self.frames - h.shape[-1], 0))  # (B, C, N, frames)
        graph = self.graph_tensors()
        skip: torch.Tensor | None = None
        for block in self.blocks:
            h, s = block(h, graph)  # (B, C, N, T'), (B, S, N, T')
            skip = s if skip is None else skip[..., -s.shape[-1] :] + s
        assert skip is not None
        z = torch.relu(self.end(torch.relu(skip)))  # (B, D, N, 1)
        return z[..., 0].transpose(1, 2), aux  # (B, N, D)

    def forward(self, x: torch.Tensor) -> ModelOutput:
        """Predicts the next ``horizon`` frames.

        Args:
            x: ``(batch, input_frames, num_nodes, in_features)`` float32, z-scored.

        Returns:
            ``ModelOutput``: ``mean`` ``(batch, horizon, num_nodes)`` scaled counts; ``std``
            (same shape, the reverse mapping's spread; None with ``use_reverse_mapping=False``);
            ``aux_loss``, the embedding's reconstruction term (None without the embedding).

        Raises:
            ValueError: If ``x`` does not have the shape the model was built for.
        """
        z, aux = self.latent(x)  # (B, N, D)
        if isinstance(self.decoder, ReverseMapping):
            mean, std = self.decoder(z)  # (B, N, H) each
            return ModelOutput(mean.transpose(1, 2), std.transpose(1, 2), aux)
        return ModelOutput(self.decoder(z).transpose(1, 2), None, aux)
