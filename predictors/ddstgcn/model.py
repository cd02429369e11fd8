"""DDSTGCN (Sun, Jiang, Hu, Duan, Guo, Wang, Gao and Yin, "Dual Dynamic Spatial-Temporal Graph
Convolution Network for Traffic Prediction", IEEE T-ITS 23(12), 2022), written from the paper's
description and the authors' reference code (github.com/j1o2h3n/DDSTGCN), in plain PyTorch.

The idea: besides the sector graph (nodes = sectors), the model convolves over its *dual
hypergraph* (the dual hypergraph transformation): every kept edge ``(i, j)`` of the graph becomes
a *vertex* of the hypergraph, and every sector ``n`` becomes a *hyperedge* that holds all the
kept edges touching ``n``. So the dual incidence ``H`` is ``(edges, nodes)``: the transpose of
the graph's node-edge incidence ``M`` (``(nodes, edges)``, ``M[i, e] = M[j, e] = 1`` for
``e = (i, j)``; :func:`node_edge_incidence`). Node features live on the graph, edge features on
the hypergraph, and each branch makes the other one *dynamic*:

* the graph's edge weights are input-dependent: edge features built from the node states go
  through a hypergraph convolution and a sigmoid, and scale the transition matrices;
* the hypergraph's hyperedge weights ``W`` are input-dependent: a graph convolution of the node
  states gives one weight per sector (= hyperedge) and sample.

Architecture (the reference's ``ddstgcn``; ``x`` is ``(batch, channels, nodes, frames)``, ``e``
is ``(batch, channels, edges, frames)``)::

    input (batch, frames, nodes, features), left zero-padded to the receptive field (13)
      -> BatchNorm (affine=False) -> start 1x1 conv              (features -> residual)
      -> layer x layers:
           graph branch:  h = gatedTCN(x)                 tanh(conv) * sigmoid(conv)
                          P_f', P_b' = P_f * sigmoid(s_f), P_b * sigmoid(s_b)^T     (dynamic)
                            s = HGConv_all(edge attention of x)   over all graph edges
                          g = BN(DiffusionConv(h; P_f', P_b', A_adp))   -> residual / 2
           hyper branch:  e = [H_src' x, H_dst' x, 1 - a_ij / max A]   node -> edge
                          e = gatedTCN(e)         H' = H * (U V): learnable rank-r masks
                          W = GCN(mean_t x; P_f, P_b)             one weight per hyperedge
                          q = BN(HGConv(e; Dv^-1/2 H W De^-1 H^T Dv^-1/2))     -> residual / 2
           x = BN([g, T' q] + x)     edge -> node fusion (T' = masked mean over incident
                                     edges), concatenation, residual
           skip += 1x1 conv(x), last frame only           (skip channels)
      -> leaky_relu(sum of skips) -> 1x1 conv (end) -> leaky_relu -> 1x1 conv (horizon)
      -> (batch, horizon, nodes)

The diffusion and hypergraph convolutions mix their ``1 + K`` terms with a ``(1, kernel)``
convolution of dilation ``dilation`` (the reference's ``linear_``), so every layer shortens the
sequence by ``2 (kernel - 1) dilation`` frames: 13 -> 9 -> 5 -> 1 for the defaults. As in
Graph WaveNet, the whole forecast comes out of the last 1x1 convolution at once.

**Hypergraph normalisation (follows the reference, not HGNN's symmetric form).** The hypergraph
operator is ``G = Dv^-1/2 H W De^-1 H^T Dv^-1/2`` with the hyperedge side normalised by
``De^-1`` (the reference's ``util.load_hadj``: ``G1 = invDE * HT * DV2`` with
``invDE = DE^-1``), not ``De^-1/2``. ``Dv`` and ``De`` are the row and column sums of the
unweighted ``H`` (the reference's ``W = ones`` when computing them); the learned / dynamic ``W``
enters only in the middle. See :func:`hypergraph_operator`.

**Which edges.** The hypergraph branch uses the top-k edges (:func:`topk_edges`, the reference's
``load_hadj``): an edge ``(i, j)``, ``i != j``, with positive weight is kept when ``j`` is among
the ``top_k`` strongest out-neighbours of ``i`` *or* ``i`` among the ``top_k`` strongest
in-neighbours of ``j``; every node also gets a self-loop edge ``(i, i)``, so every hyperedge is
non-empty (this makes one sector, or a graph with no edges, work: the hypergraph then has only
self-loop vertices). The dynamic graph weights use every positive entry of the adjacency, as the
reference's ``indices``.

Three computations are rearranged, with the same numbers up to float round-off (tested against
the direct forms): the edge TCN convolves the node states and gathers the result to the edges
(:class:`EdgeGatedTCN`); the hypergraph convolution applies ``G`` after its mixing convolution
by Horner's rule (:class:`HypergraphConv`); and every sparse operator along the node / edge
axis (the endpoint selectors, both hypergraphs' factors, the edge-to-node fusion, the dynamic
supports ``P_f * S_f``, ``P_b * S_b^T``) is applied by its nonzeros, ``O(nnz)`` instead of a
dense ``O(E N)`` or ``O(N^2)`` product (:mod:`predictors.sparse_products`; the learnable masks
are read at the nonzeros, ``(U V)[e, n] = U[e] . V[:, n]``). Only ``A_adp`` is dense.

Deviations from the reference code, and why:

* It fixes the batch size inside the model (``repeat([batch_size, 1, 1])``) and moves every
  tensor to CUDA; here any batch size and any device work (buffers and ``device=x.device``).
* The fixed supports are the forward / backward random-walk matrices ``A / rowsum(A)`` and
  ``A^T / rowsum(A^T)`` (:func:`predictors.graph_ops.transition_matrices`, as Graph WaveNet),
  where the reference feeds ``D^-1/2 A^T D^-1/2`` and its transpose.
* The static edge feature is ``1 - a_ij / max(A)`` (0 for self-loops); the reference uses
  ``1 - a_ij`` for adjacencies that are already in ``[0, 1]``.
* The edge-attention weights (the reference's ``spatial_attention_layer``: ``W1``..``W4``) are
  drawn from ``N(0, 1 / fan_in)`` instead of ``N(0, 1)`` so that the edge sigmoid is not
  saturated at initialisation.
* Ties among equally strong neighbours are broken towards the lower node index (stable sort;
  ``torch.topk`` is arbitrary), and the top-k selection reads the adjacency as float32, so a
  checkpoint (which stores the adjacency as float32) rebuilds exactly the same hypergraph.
* The mixing convolutions use ``kernel_size`` and ``dilation`` (the reference hard-codes
  ``(1, 2)`` and 2, which are the defaults here); the skip convolutions read the residual
  channels (the reference declares ``dilation_channels``, equal in its setting).
* Squeezes that would drop a batch of 1 (``torch.squeeze`` in the reference) are not used, and
  a batch norm that meets a single value per channel in training (one sector, batch of one,
  on the last layer's single frame) normalises with its running statistics (:class:`BatchNorm`)
  instead of raising.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from predictors.ddstgcn.blocks import (
    BatchNorm,
    DiffusionConv,
    EdgeGatedTCN,
    EdgeScorer,
    HypergraphConv,
    apply_hypergraph,
    hypergraph_factors,
    hypergraph_operator,
)
from predictors.ddstgcn.config import DDSTGCNConfig
from predictors.ddstgcn.edges import (
    _as_float32_adjacency,
    node_edge_incidence,
    positive_edges,
    topk_edges,
)
from predictors.embedding import EmbeddedBackbone
from predictors.graph_ops import (
    check_model_input,
    check_model_sizes,
    derive_now_and_after_load,
    transition_matrices,
)
from predictors.graph_wavenet.model import GatedTCN
from predictors.sparse_products import SparseMatrix, SparsePattern, matmul_nodes

# The building blocks and the edge helpers are re-exported: they were defined here before
# blocks.py and edges.py.
__all__ = [
    "DDSTGCN",
    "BatchNorm",
    "DiffusionConv",
    "EdgeGatedTCN",
    "EdgeScorer",
    "EmbeddedDDSTGCN",
    "HypergraphConv",
    "apply_hypergraph",
    "hypergraph_factors",
    "hypergraph_operator",
    "node_edge_incidence",
    "positive_edges",
    "topk_edges",
]


# ----------------------------------------------------------------------------- the model
class DDSTGCN(nn.Module):
    """DDSTGCN forecaster of the next ``horizon`` frames of every node.

    Fixed graph structure, computed once here and kept in buffers (restored by
    ``load_state_dict``): ``supports`` ``(2, N, N)`` (``P_f``, ``P_b``); ``graph_edges``
    ``(E_all, 2)`` (every positive adjacency entry) with the factors ``graph_left``
    ``(E_all, N)`` / ``graph_right`` ``(N, E_all)`` of their dual hypergraph; ``hyper_edges``
    ``(E, 2)`` (:func:`topk_edges`) with ``hyper_left`` ``(E, N)`` / ``hyper_right``
    ``(N, E)``, the endpoint selectors ``edge_source`` / ``edge_target`` ``(E, N)``
    (``H_src``, ``H_dst``), the edge-to-node averaging ``edge_to_node`` ``(N, E)`` (rows of ``H^T``
    divided by their sums) and the static edge feature ``edge_feature`` ``(E,)``
    (``1 - a_ij / max A``, 0 on self-loops). The sparsity patterns of these operators (the
    graph's edges, the incidences, the selectors) are non-persistent :class:`SparsePattern`
    submodules, rebuilt from the adjacency (no ``state_dict`` keys); the products use the
    buffers' values at the nonzeros. ``graph_flat_forward`` / ``graph_flat_backward`` (the flat
    ``(N, N)`` positions of the edges) are kept for the checkpoint format.

    Learnable structure: the adaptive adjacency ``softmax(relu(E1 E2^T))``
    (``embedding_source`` / ``embedding_target`` ``(N, embedding_dim)``, standard normal);
    rank-``incidence_rank`` masks on the node-to-edge selectors and on ``edge_to_node``
    (uniform ``[0, 1)`` factors, as the reference); static hyperedge weights of the all-edges
    dual hypergraph for the forward and backward edge scorers (uniform ``[0, 1)``).

    Args:
        config: Hyper-parameters.
        num_nodes: Number of sectors ``N >= 1``.
        in_features: Features per sector and frame ``F >= 1``.
        input_frames: Length of the input window, >= 1 (padded with zeros on the left to the
            receptive field when shorter; only the last ``receptive_field`` frames are used
            when longer).
        horizon: Number of future frames to predict, >= 1.
        adjacency: ``(N, N)`` non-negative adjacency (asymmetric and zero rows allowed).

    Raises:
        ValueError: On a non-positive size or an invalid adjacency.
    """

    supports: torch.Tensor
    graph_edges: torch.Tensor
    graph_flat_forward: torch.Tensor
    graph_flat_backward: torch.Tensor
    graph_left: torch.Tensor
    graph_right: torch.Tensor
    hyper_edges: torch.Tensor
    hyper_left: torch.Tensor
    hyper_right: torch.Tensor
    edge_source: torch.Tensor
    edge_target: torch.Tensor
    edge_to_node: torch.Tensor
    edge_feature: torch.Tensor

    def __init__(
        self,
        config: DDSTGCNConfig,
        num_nodes: int,
        in_features: int,
        input_frames: int,
        horizon: int,
        adjacency: np.ndarray,
    ) -> None:
        super().__init__()
        check_model_sizes(num_nodes, in_features, input_frames, horizon, adjacency)
        adj = _as_float32_adjacency(adjacency)
        self.config = config
        self.num_nodes = num_nodes
        self.in_features = in_features
        self.input_frames = input_frames
        self.horizon = horizon
        self.receptive_field = config.receptive_field()
        n = num_nodes

        # The graph: transition matrices and every edge, for the dynamic edge weights.
        forward, backward = transition_matrices(adj)
        self.register_buffer("supports", torch.from_numpy(np.stack([forward, backward])))
        graph_edges = positive_edges(adj)  # (E_all, 2)
        self.num_graph_edges = int(graph_edges.shape[0])
        self.register_buffer("graph_edges", torch.from_numpy(graph_edges))
        flat_forward = graph_edges[:, 0] * n + graph_edges[:, 1]  # P_f[i, j] for e = (i, j)
        flat_backward = graph_edges[:, 1] * n + graph_edges[:, 0]  # P_b[j, i] for e = (i, j)
        self.register_buffer("graph_flat_forward", torch.from_numpy(flat_forward))
        self.register_buffer("graph_flat_backward", torch.from_numpy(flat_backward))
        graph_left, graph_right = hypergraph_factors(
            torch.from_numpy(node_edge_incidence(graph_edges, n).T.copy())
        )
        self.register_buffer("graph_left", graph_left)  # (E_all, N)
        self.register_buffer("graph_right", graph_right)  # (N, E_all)

        # The dual hypergraph of the top-k edges: vertices = edges, hyperedges = nodes.
        hyper_edges = topk_edges(adj, config.top_k)  # (E, 2)
        self.num_hyper_edges = int(hyper_edges.shape[0])
        num_e = self.num_hyper_edges
        incidence = torch.from_numpy(node_edge_incidence(hyper_edges, n).T.copy())  # (E, N)
        hyper_left, hyper_right = hypergraph_factors(incidence)
        self.register_buffer("hyper_edges", torch.from_numpy(hyper_edges))
        self.register_buffer("hyper_left", hyper_left)  # (E, N)
        self.register_buffer("hyper_right", hyper_right)  # (N, E)
        # Loaded weights of another graph (same sizes) bring other edges: the patterns follow.
        derive_now_and_after_load(self)
        index = np.arange(num_e)
        source = np.zeros((num_e, n), dtype=np.float32)
        source[index, hyper_edges[:, 0]] = 1.0
        target = np.zeros((num_e, n), dtype=np.float32)
        target[index, hyper_edges[:, 1]] = 1.0
        self.register_buffer("edge_source", torch.from_numpy(source))  # (E, N): H_src
        self.register_buffer("edge_target", torch.from_numpy(target))  # (E, N): H_dst
        to_node = incidence.T / incidence.T.sum(dim=1, keepdim=True)  # (N, E); rows >= 1 edge
        self.register_buffer("edge_to_node", to_node)
        scale = float(adj.max())
        weight = adj[hyper_edges[:, 0], hyper_edges[:, 1]] / (scale if scale > 0 else 1.0)
        feature = np.where(hyper_edges[:, 0] == hyper_edges[:, 1], 0.0, 1.0 - weight)
        self.register_buffer("edge_feature", torch.from_numpy(feature.astype(np.float32)))

        # Learnable structure.
        rank = config.incidence_rank
        self.embedding_source = nn.Parameter(torch.randn(n, config.embedding_dim))
        self.embedding_target = nn.Parameter(torch.randn(n, config.embedding_dim))
        self.node_to_edge_left = nn.Parameter(torch.rand(num_e, rank))
        self.node_to_edge_right = nn.Parameter(torch.rand(rank, n))
        self.edge_to_node_left = nn.Parameter(torch.rand(n, rank))
        self.edge_to_node_right = nn.Parameter(torch.rand(rank, num_e))
        self.graph_weight_forward = nn.Parameter(torch.rand(n))
        self.graph_weight_backward = nn.Parameter(torch.rand(n))

        res, dil, skip = config.residual_channels, config.dilation_channels, config.skip_channels
        half = res // 2
        k, d, p = config.kernel_size, config.dilation, config.dropout
        frames = config.frames_per_layer()
        self.start_norm = nn.BatchNorm2d(in_features, affine=False)
        self.start_conv = nn.Conv2d(in_features, res, kernel_size=1)
        layers = range(config.layers)
        self.tcns = nn.ModuleList(GatedTCN(res, dil, k, d) for _ in layers)
        self.edge_tcns = nn.ModuleList(EdgeGatedTCN(res, dil, k, d) for _ in layers)
        self.scorers_forward = nn.ModuleList(EdgeScorer(res, frames[i], p) for i in layers)
        self.scorers_backward = nn.ModuleList(EdgeScorer(res, frames[i], p) for i in layers)
        # The GCN of the time-averaged node states that gives the hyperedge weights
        # (the reference's gcn(c_in, 1, support_len=2, order=1): [x, P_f x, P_b x] -> 1).
        self.weight_convs = nn.ModuleList(nn.Conv1d(3 * res, 1, kernel_size=1) for _ in layers)
        self.weight_dropout = nn.Dropout(p)
        self.graph_convs = nn.ModuleList(
            DiffusionConv(dil, half, config.diffusion_order, 3, k, d, p) for _ in layers
        )
        self.hyper_convs = nn.ModuleList(
            HypergraphConv(dil, half, config.hypergraph_order, k, d, p) for _ in layers
        )
        self.graph_norms = nn.ModuleList(BatchNorm(half) for _ in layers)
        self.hyper_norms = nn.ModuleList(BatchNorm(half) for _ in layers)
        self.norms = nn.ModuleList(BatchNorm(res) for _ in layers)
        self.skip_convs = nn.ModuleList(nn.Conv2d(res, skip, kernel_size=1) for _ in layers)
        self.end_conv_1 = nn.Conv2d(skip, config.end_channels, kernel_size=1)
        self.end_conv_2 = nn.Conv2d(config.end_channels, horizon, kernel_size=1)

    def adaptive_adjacency(self) -> torch.Tensor:
        """The self-adaptive adjacency ``softmax(relu(E1 E2^T))``, rows summing to 1. # (N, N)"""
        scores = torch.relu(self.embedding_source @ self.embedding_target.T)  # (nodes, nodes)
        return torch.softmax(scores, dim=1)

    def forward_operators(self) -> dict[str, SparseMatrix]:
        """The hypergraph branch's operators: the buffers and masks at their nonzeros only.

        Returns:
            ``to_source`` / ``to_target`` ``(E, N)`` (``H_src`` / ``H_dst`` times the mask
            ``U V``), ``to_node`` ``(N, E)`` (``edge_to_node`` times its mask), ``hyper_left``
            ``(E, N)`` and ``hyper_right`` ``(N, E)`` (the fixed factors of ``G``).
        """
        n2e = (self.node_to_edge_left, self.node_to_edge_right)  # the (E, N) mask U V
        e2n = (self.edge_to_node_left, self.edge_to_node_right)  # the (N, E) mask
        out = {}
        for name, pattern, buffer, mask in (
            ("to_source", self.source_pattern, self.edge_source, n2e),
            ("to_target", self.target_pattern, self.edge_target, n2e),
            ("to_node", self.hyper_right_pattern, self.edge_to_node, e2n),
            ("hyper_left", self.hyper_left_pattern, self.hyper_left, None),
            ("hyper_right", self.hyper_right_pattern, self.hyper_right, None),
        ):
            values = buffer[pattern.rows, pattern.cols]  # (nnz,)
            if mask is not None:  # (U V)[r, c] = U[r] . V[:, c], at the nonzeros only
                values = values * (mask[0][pattern.rows] * mask[1][:, pattern.cols].T).sum(dim=1)
            out[name] = pattern.matrix(values)
        return out

    def fixed_supports(self) -> list[torch.Tensor | SparseMatrix]:
        """``[P_f, P_b]`` as sparse ``(N, N)`` matrices on the graph's edges (dense without)."""
        if self.num_graph_edges == 0:
            return [self.supports[0], self.supports[1]]
        return [
            self.forward_pattern.gather(self.supports[0]),  # P_f[i, j] at (i, j)
            self.backward_pattern.gather(self.supports[1]),  # P_b[j, i] at (j, i)
        ]

    def dynamic_operators(self, x: torch.Tensor, layer: int) -> list[torch.Tensor | SparseMatrix]:
        """The graph branch's supports of one layer: dynamic ``P_f``, ``P_b`` and ``A_adp``.

        Args:
            x: ``(batch, residual, nodes, frames)``, the layer's input.
            layer: Layer index.

        Returns:
            ``[P_f * S_f, P_b * S_b^T, A_adp]``: two sparse ``(N, N)`` matrices with values per
            sample ``(batch, E_all)`` (nonzero on the graph's edges only), and the dense
            ``(N, N)`` ``A_adp``. Without graph edges the first two are the (zero) dense ``P``.
        """
        adaptive = self.adaptive_adjacency()
        fixed = self.fixed_supports()
        if self.num_graph_edges == 0:  # no edge to weigh: the fixed supports are all zero
            return [*fixed, adaptive]
        graph_left = self.graph_left_pattern.gather(self.graph_left)  # (E_all, N)
        graph_right = self.graph_right_pattern.gather(self.graph_right)  # (N, E_all)
        out: list[torch.Tensor | SparseMatrix] = []
        for p, scorers, weight, pattern in (
            (fixed[0], self.scorers_forward, self.graph_weight_forward, self.forward_pattern),
            (fixed[1], self.scorers_backward, self.graph_weight_backward, self.backward_pattern),
        ):
            assert isinstance(p, SparseMatrix)
            s = scorers[layer](x, self.graph_edges, graph_left, graph_right, weight)  # (b, E_all)
            # P_f[i, j] s_e at (i, j), P_b[j, i] s_e at (j, i): values (batch, E_all)
            out.append(p._replace(values=p.values * s[:, pattern.order]))
        return [*out, adaptive]

    def dynamic_supports(self, x: torch.Tensor, layer: int) -> list[torch.Tensor]:
        """:meth:`dynamic_operators` as dense matrices, two ``(batch, N, N)``, one ``(N, N)``."""
        operators = self.dynamic_operators(x, layer)
        return [m.to_dense() if isinstance(m, SparseMatrix) else m for m in operators]

    def derive_from_buffers(self) -> None:
        """The sparse patterns of the graph's edges ``(E_all, 2)`` and the top-k ``(E, 2)``,
        from the persistent edge buffers, on their device (again after ``load_state_dict``)."""
        graph_edges = self.graph_edges.cpu().numpy()
        hyper_edges = self.hyper_edges.cpu().numpy()
        device = self.graph_edges.device

        def pattern(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]) -> SparsePattern:
            return SparsePattern(rows, cols, shape).to(device)

        n = self.num_nodes
        num_all, num_e = len(graph_edges), len(hyper_edges)
        ends, edge_index = np.nonzero(node_edge_incidence(graph_edges, n))  # M's nonzeros
        self.graph_left_pattern = pattern(edge_index, ends, (num_all, n))
        self.graph_right_pattern = pattern(ends, edge_index, (n, num_all))
        self.forward_pattern = pattern(graph_edges[:, 0], graph_edges[:, 1], (n, n))
        self.backward_pattern = pattern(graph_edges[:, 1], graph_edges[:, 0], (n, n))
        edge_index, ends = np.nonzero(node_edge_incidence(hyper_edges, n).T)  # H's nonzeros
        self.hyper_left_pattern = pattern(edge_index, ends, (num_e, n))
        self.hyper_right_pattern = pattern(ends, edge_index, (n, num_e))  # and to_node
        index = np.arange(num_e)
        self.source_pattern = pattern(index, hyper_edges[:, 0], (num_e, n))
        self.target_pattern = pattern(index, hyper_edges[:, 1], (num_e, n))

    def hyperedge_weights(self, x: torch.Tensor, layer: int) -> torch.Tensor:
        """The dynamic hyperedge weights ``W`` of one layer: a GCN of the time-mean node state.

        Args:
            x: ``(batch, residual, nodes, frames)``, the layer's input.
            layer: Layer index.

        Returns:
            ``(batch, nodes)``: one weight per hyperedge (= sector) and sample.
        """
        m = x.mean(dim=-1)  # (batch, residual, nodes)
        terms = [m] + [matmul_nodes(s, m[..., None])[..., 0] for s in self.fixed_supports()]
        w = self.weight_dropout(self.weight_convs[layer](torch.cat(terms, dim=1)))
        return w[:, 0]  # (batch, nodes)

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
            h = nn.functional.pad(h, (self.receptive_field - frames, 0))  # zeros: the past
        elif frames > self.receptive_field:
            h = h[..., -self.receptive_field :]  # (batch, features, nodes, receptive_field)
        h = self.start_conv(self.start_norm(h))  # (batch, residual, nodes, 13)

        ops = self.forward_operators()
        skip: torch.Tensor | None = None
        for i in range(self.config.layers):
            residual = h  # (batch, residual, nodes, frames_i)
            # Hypergraph branch: node states -> edge (= hypergraph vertex) features
            # [a_e x_i, b_e x_j, 1 - a_ij], then the gated TCN.
            e = self.edge_tcns[i](h, ops["to_source"], ops["to_target"], self.edge_feature)
            # e: (batch, dilation, E, frames_i - (k - 1) d)
            weights = self.hyperedge_weights(residual, i)  # (batch, nodes)
            e = self.hyper_convs[i](e, ops["hyper_left"], ops["hyper_right"], weights)
            e = self.hyper_norms[i](e)  # (batch, residual / 2, E, frames_{i+1})

            # Graph branch: gated TCN, then diffusion over the dynamic supports.
            g = self.tcns[i](h)  # (batch, dilation, nodes, frames_i - (k - 1) d)
            g = self.graph_convs[i](g, self.dynamic_operators(residual, i))
            g = self.graph_norms[i](g)  # (batch, residual / 2, nodes, frames_{i+1})

            # Fusion: edge features back to their nodes, concatenated with the graph branch.
            back = matmul_nodes(ops["to_node"], e)  # (batch, residual / 2, N, f)
            h = torch.cat([g, back], dim=1)  # (batch, residual, nodes, frames_{i+1})
            h = self.norms[i](h + residual[..., -h.shape[-1] :])
            # Only the last frame of the summed skips reaches the output (the reference crops
            # every skip to the next, shorter one), and a 1x1 conv acts frame by frame.
            s = self.skip_convs[i](h[..., -1:])  # (batch, skip, nodes, 1)
            skip = s if skip is None else skip + s
        assert skip is not None  # layers >= 1
        out = nn.functional.leaky_relu(skip)  # (batch, skip, nodes, 1)
        out = nn.functional.leaky_relu(self.end_conv_1(out))  # (batch, end, nodes, 1)
        return self.end_conv_2(out).squeeze(-1)  # (batch, horizon, nodes)


class EmbeddedDDSTGCN(EmbeddedBackbone):
    """DDSTGCN fed through the Gaussian-kernel embedding (Eq. 3; ``ddstgcn+embed``).

    Takes a :class:`~predictors.ddstgcn.config.DDSTGCNEmbedConfig`; see
    :class:`predictors.embedding.EmbeddedBackbone`.
    """

    backbone_cls = DDSTGCN
