"""STSGCN (Song, Lin, Guo and Wan, "Spatial-Temporal Synchronous Graph Convolutional Networks: A
New Framework for Spatial-Temporal Network Data Forecasting", AAAI 2020), written from the paper's
description, with the reference code's (``Davidham3/STSGCN``) sizes and learnable mask.

Architecture (Fig. 3 of the paper)::

    input (batch, frames T, nodes N, features)
      -> input layer: fully connected + ReLU          (features -> embedding channels C)
      -> STSGCL x num_layers                          (T -> T - 2 frames each, 12 -> 4)
           h += temporal embedding (T, C) + spatial embedding (N, C)
           for every window of 3 consecutive frames t..t+2 (T - 2 positions):
             STSGCM_t (its own weights, "individual"):
               z_0 = the window's 3N nodes                       (batch, 3N, C)
               z_l = GLU(A~ z_{l-1})  l = 1..gcn_layers           (batch, 3N, C')
                     = (A~ z W1 + b1) * sigmoid(A~ z W2 + b2)
               out_t = max_l crop(z_l)   crop: the middle frame's N nodes  (batch, N, C')
           dropout
      -> one output layer per horizon step h:         (batch, N, T_out * C')
           y_h = FC_h2(ReLU(FC_h1(.)))               (hidden 128, then 1 output)
      -> (batch, horizon, nodes)

The localized spatial-temporal graph (:func:`localized_adjacency`) is the ``3N x 3N`` matrix
with the spatial adjacency ``A`` on the three diagonal blocks, the identity on the blocks that
join each node to itself at the neighbouring frame, and self-loops (the reference's
``construct_adj`` sets the diagonal to 1)::

    A' = [[A + I, I,     0    ],
          [I,     A + I, I    ],
          [0,     I,     A + I]]     (the diagonal is set to 1, whatever A's diagonal holds)

The graph convolution multiplies by ``A~ = M * P`` (element-wise), where ``P`` is the row
normalisation of ``A'`` (``P = A' / rowsum(A')``, :func:`predictors.graph_ops.transition_matrix`;
``out_i = sum_j P_ij h_j``, so node ``i`` averages its out-neighbours, the self-loop included)
and ``M`` is the learnable mask of the reference code: one ``(3N, 3N)`` parameter shared by every
layer and module, initialised to 1 where ``A'`` is non-zero and 0 elsewhere (so the entries
off the graph get no gradient and stay 0).

Deviations from the paper / reference and why:

* Row normalisation of ``A'``: the reference multiplies by the raw 0/1 adjacency, but this
  package's adjacencies are weighted (Gaussian kernel, or the ``(1 - I) / (N - 1)`` default), so
  the rows are normalised to keep the scale of every node's aggregate at one; the mask can still
  re-weight every edge. Asymmetric adjacencies and all-zero rows are used as they are (each row
  of ``A'`` has at least its self-loop, so none is zero).
* Initialisation: the reference initialises every weight with MXNet's
  ``Xavier(magnitude=3e-4)`` (uniform, nearly zero). Twelve stacked GLU graph convolutions
  then pass almost nothing of the input to the output (with PyTorch's ``nn.Linear`` default
  too: at the defaults the initial forecast varies by ~3e-6 between random inputs, against
  ~3e-2 here), so the graph convolutions are initialised to keep the variance: weights
  uniform with variance ``4 / fan_in`` before a GLU (the GLU initialisation of Gehring et al.,
  ConvS2S, 2017, Sec. 3.5) or ``2 / fan_in`` before a ReLU (He et al., 2015), biases 0. The
  input and output layers keep the ``nn.Linear`` default; the embeddings keep the reference's
  near-zero Xavier-magnitude-``3e-4`` initialisation.
* Dropout after each STSGCL (0.3, the paper under study's value; the reference has none,
  ``dropout=0.0`` restores it) so that the predictor's MC-dropout uncertainty has something to
  sample.
* The reference trains with a Huber loss; here the loss is the trainer's
  (:class:`~predictors.train.TrainConfig`).
* The per-horizon output layers are computed together with stacked weights
  (:class:`HorizonOutputs`): mathematically the same as separate modules, and much faster
  than a Python loop over 15 small ones.

How the graph convolutions are computed (:mod:`predictors.stsgcn.localized`; the same sums as the
dense ``(3N, 3N)`` product, equal to it up to float round-off, outputs and gradients, the
mask's included: ``tests/predictors/test_stsgcn_equivalence.py`` keeps the dense form):

* ``A~`` is applied as a sparse CSR matrix, never as a dense ``(3N, 3N)`` product: ``A + I``
  has ~9 entries per row at 700 sectors (not 700), the identity links 1 or 2 and the corner
  blocks none. Only the entries of ``A~`` on the graph are gathered from ``M * P``
  (:meth:`STSGCN.graph`), and the mask's gradient is the sampled product at those entries
  (elsewhere it is 0, as through the dense product).
* The first graph convolution of a window reads its 3 frames where they are (window ``w``'s
  block ``k`` is frame ``w + k``) instead of a stacked ``(windows, 3N)`` copy of the input.
* Each graph convolution ``act(A~ z W_w + b_w)`` runs window by window inside one autograd
  function with reused scratch buffers, and keeps only its input for the backward pass,
  which recomputes ``A~ z`` and ``A~ z W_w + b_w``: a third of the activation memory, and
  none of the fresh ``(windows, 3N, batch, 2C)`` tensors whose allocation cost as much as
  their matrix products on one CPU thread.

Between the STSGCLs the tensors are frame-major, ``(frames, batch, nodes, channels)`` (so that
dropout draws the same masks for a seed as before); inside an STSGCL they are node-major,
``(frames, nodes, batch, channels)``, so that every window is one contiguous
``(3N, batch * channels)`` matrix for the sparse products.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from predictors.embedding import EmbeddedBackbone
from predictors.graph_ops import (
    check_model_input,
    check_model_sizes,
    transition_matrix,
    validate_adjacency,
)
from predictors.stsgcn.blocks import GroupedLinear, HorizonOutputs
from predictors.stsgcn.config import WINDOW, STSGCNConfig
from predictors.stsgcn.localized import BoundGraph, GraphPattern, graph_convolution

__all__ = [
    "STSGCL",
    "STSGCN",
    "BoundGraph",
    "EmbeddedSTSGCN",
    "GroupedLinear",
    "HorizonOutputs",
    "localized_adjacency",
]

# The reference's embedding initialiser, MXNet ``Xavier(magnitude=0.0003)``.
_EMBEDDING_MAGNITUDE = 3e-4


def localized_adjacency(
    adjacency: npt.ArrayLike, steps: int = WINDOW, self_loops: bool = True
) -> npt.NDArray[np.float64]:
    """The localized spatial-temporal graph over ``steps`` consecutive frames (Song et al.).

    Node ``i`` of frame ``k`` (``0 <= k < steps``) has index ``k N + i``. The diagonal blocks
    hold the spatial adjacency ``A``; the blocks next to them hold the identity (each node
    linked, both ways, to itself at the previous and next frame); with ``self_loops`` the
    diagonal is then set to 1, as in the reference's ``construct_adj``.

    Args:
        adjacency: A valid ``(N, N)`` adjacency (asymmetric and all-zero rows allowed).
        steps: Number of consecutive frames (3 in the paper).
        self_loops: Set the diagonal to 1.

    Returns:
        The ``(steps N, steps N)`` float64 matrix (unnormalised).

    Raises:
        ValueError: On an invalid adjacency or ``steps < 1``.
    """
    a = validate_adjacency(adjacency)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    n = a.shape[0]
    out = np.zeros((steps * n, steps * n))
    eye = np.eye(n)
    for k in range(steps):
        out[k * n : (k + 1) * n, k * n : (k + 1) * n] = a
    for k in range(steps - 1):
        out[k * n : (k + 1) * n, (k + 1) * n : (k + 2) * n] = eye  # frame k -> k + 1
        out[(k + 1) * n : (k + 2) * n, k * n : (k + 1) * n] = eye  # frame k + 1 -> k
    if self_loops:
        np.fill_diagonal(out, 1.0)
    return out


class STSGCL(nn.Module):
    """A spatial-temporal synchronous graph convolutional layer (Song et al., Sec. "STSGCL").

    Adds the temporal and spatial embeddings to its input, then runs an STSGCM on every window
    of 3 consecutive frames (``frames - 2`` of them, each with its own weights unless
    ``individual`` is False). An STSGCM applies ``gcn_layers`` graph convolutions on the
    localized graph, ``z_l = act(A~ z_{l-1} W_l + b_l)``, crops the middle frame's ``N`` nodes
    of each ``z_l`` and takes their element-wise maximum (the "aggregation").

    Args:
        num_nodes: ``N``.
        frames: Input frames ``T >= 3``.
        c_in: Input channels.
        c_out: Filters of every graph convolution.
        gcn_layers: Graph convolutions per STSGCM.
        activation: ``"glu"`` or ``"relu"``.
        individual: One STSGCM per window position (else one shared by all).
        temporal_embedding: Learn a ``(T, c_in)`` temporal embedding.
        spatial_embedding: Learn a ``(N, c_in)`` spatial embedding.
    """

    temporal_emb: nn.Parameter | None
    spatial_emb: nn.Parameter | None

    def __init__(
        self,
        num_nodes: int,
        frames: int,
        c_in: int,
        c_out: int,
        gcn_layers: int,
        activation: str,
        individual: bool,
        temporal_embedding: bool,
        spatial_embedding: bool,
    ) -> None:
        super().__init__()
        if frames < WINDOW:
            raise ValueError(f"an STSGCL needs >= {WINDOW} frames, got {frames}")
        self.num_nodes = num_nodes
        self.frames = frames
        self.windows = frames - WINDOW + 1
        self.glu = activation == "glu"
        groups = self.windows if individual else 1
        width = 2 * c_out if self.glu else c_out  # GLU: both halves (W1, W2) in one layer
        gain = 2.0 if self.glu else math.sqrt(2.0)  # variance-keeping (ConvS2S / He)
        self.gcns = nn.ModuleList(
            GroupedLinear(groups, c_in if layer == 0 else c_out, width, gain)
            for layer in range(gcn_layers)
        )
        # MXNet Xavier(magnitude=3e-4), uniform, "avg" fan: (1, T, 1, C) and (1, 1, N, C).
        if temporal_embedding:
            scale = math.sqrt(_EMBEDDING_MAGNITUDE / ((frames + 1) * c_in / 2))
            self.temporal_emb = nn.Parameter(torch.empty(frames, c_in).uniform_(-scale, scale))
        else:
            self.temporal_emb = None
        if spatial_embedding:
            scale = math.sqrt(_EMBEDDING_MAGNITUDE / (num_nodes * c_in))
            self.spatial_emb = nn.Parameter(torch.empty(num_nodes, c_in).uniform_(-scale, scale))
        else:
            self.spatial_emb = None

    def forward(self, x: torch.Tensor, adjacency: torch.Tensor | BoundGraph) -> torch.Tensor:
        """Applies the layer.

        Args:
            x: ``(frames, batch, nodes, c_in)`` (frame-major, see :class:`STSGCN`).
            adjacency: The localized adjacency ``A~`` (normalised and masked): the model's
                :class:`~predictors.stsgcn.localized.BoundGraph`, or a dense ``(3N, 3N)`` matrix
                (its non-zero entries are used, and receive the gradient).

        Returns:
            ``(frames - 2, batch, nodes, c_out)``.
        """
        n = self.num_nodes
        graph = (
            adjacency if isinstance(adjacency, BoundGraph) else BoundGraph.from_dense(adjacency, n)
        )
        # Node-major inside the layer, so that every window is one (3N, batch c) matrix.
        h = x.transpose(1, 2).contiguous()  # (frames, nodes, batch, c_in)
        embedding = None
        if self.temporal_emb is not None:
            embedding = self.temporal_emb[:, None, :]  # (frames, 1, c_in)
        if self.spatial_emb is not None:
            spatial = self.spatial_emb[None]  # (1, nodes, c_in)
            embedding = spatial if embedding is None else embedding + spatial
        if embedding is not None:
            h = h + embedding[:, :, None, :]  # (frames, nodes, batch, c_in)
        # Node-major frames: window w's block k (its node k N + i is node i of frame w + k) is
        # frame w + k, so the first graph convolution reads the frames without stacking them.
        z = h  # (frames, nodes, batch, c_in), then (windows, 3 or 1, nodes, batch, c_out)
        out: torch.Tensor | None = None
        last = len(self.gcns) - 1
        for layer, gcn in enumerate(self.gcns):
            assert isinstance(gcn, GroupedLinear)
            # Only the middle frame of the last layer is kept (cropped), so only its N rows of
            # A~ z are computed there: the same result for a third of that layer's work.
            rows = (1,) if layer == last else tuple(range(WINDOW))
            # GLU: (A~zW1 + b1) * sigmoid(A~zW2 + b2), W and b of the window's STSGCM.
            z, middle = graph_convolution(
                graph, z, gcn.weight, gcn.bias, frames=layer == 0, rows=rows, glu=self.glu
            )  # (windows, rows, nodes, batch, c_out), (windows, nodes, batch, c_out)
            assert middle is not None  # rows hold the middle block
            out = middle if out is None else torch.maximum(out, middle)
        assert out is not None  # gcn_layers >= 1
        # Frame-major again: dropout then draws the same mask for a seed as on any frame-major
        # tensor (the random numbers follow the memory order).
        return out.transpose(1, 2).contiguous()  # (frames - 2, batch, nodes, c_out)


class STSGCN(nn.Module):
    """STSGCN forecaster of the next ``horizon`` frames of every node (Song et al., Fig. 3).

    The row-normalised localized adjacency is computed once here and kept in the
    ``localized`` buffer, ``(3N, 3N)``; with ``learnable_mask`` the ``mask`` parameter
    (same shape) multiplies it element-wise at every forward pass.

    Args:
        config: Hyper-parameters.
        num_nodes: Number of sectors ``N >= 1``.
        in_features: Features per sector and frame ``F >= 1``.
        input_frames: Length of the input window; at least ``config.min_input_frames()``
            (``2 * num_layers + 1``: 9 for the defaults, 3 for one STSGCL; the paper uses 12).
        horizon: Number of future frames to predict, >= 1.
        adjacency: ``(N, N)`` non-negative adjacency (asymmetric and zero rows allowed).

    Raises:
        ValueError: On a non-positive size, an invalid adjacency or a too-short input window.
    """

    localized: torch.Tensor
    mask: nn.Parameter | None

    def __init__(
        self,
        config: STSGCNConfig,
        num_nodes: int,
        in_features: int,
        input_frames: int,
        horizon: int,
        adjacency: np.ndarray,
    ) -> None:
        super().__init__()
        adj = check_model_sizes(num_nodes, in_features, input_frames, horizon, adjacency)
        remaining = config.output_frames(input_frames)
        if remaining < 1:
            raise ValueError(
                f"input_frames={input_frames} is too short: {config.num_layers} STSGCLs with "
                f"windows of {WINDOW} frames need at least {config.min_input_frames()} input "
                "frames (each STSGCL removes 2)"
            )
        self.config = config
        self.num_nodes = num_nodes
        self.in_features = in_features
        self.input_frames = input_frames
        self.horizon = horizon

        raw = localized_adjacency(adj)  # (3N, 3N)
        self.register_buffer("localized", torch.from_numpy(transition_matrix(raw)))
        self._graph_pattern: GraphPattern | None = None  # the support, sparse; see _pattern
        self._pattern_key: tuple[int, int, str] | None = None
        if config.learnable_mask:
            self.mask = nn.Parameter(torch.from_numpy((raw != 0).astype(np.float32)))
        else:
            self.mask = None

        self.input_layer = nn.Linear(in_features, config.embedding_channels)
        layers = []
        c_in, frames = config.embedding_channels, input_frames
        for _ in range(config.num_layers):
            layers.append(
                STSGCL(
                    num_nodes,
                    frames,
                    c_in,
                    config.hidden_channels,
                    config.gcn_layers,
                    config.activation,
                    config.individual_modules,
                    config.temporal_embedding,
                    config.spatial_embedding,
                )
            )
            c_in, frames = config.hidden_channels, frames - (WINDOW - 1)
        self.layers = nn.ModuleList(layers)
        self.dropout = nn.Dropout(config.dropout)
        self.output = HorizonOutputs(remaining, c_in, config.output_hidden, horizon)

    def adjacency(self) -> torch.Tensor:
        """The localized adjacency of this forward pass, ``A~ = M * P`` (or ``P``).

        Returns:
            ``(3N, 3N)`` (dense; the forward pass uses :meth:`graph`, its non-zero entries).
        """
        if self.mask is None:
            return self.localized
        return self.mask * self.localized

    def graph(self) -> BoundGraph:
        """``A~ = M * P`` (or ``P``) on the support of ``P``, as sparse CSR bands.

        The same entries as :meth:`adjacency` (the others are 0 there, whatever the mask
        holds), gathered without forming the dense product; the mask's gradient flows back to
        those entries only, as through the dense product.

        Returns:
            The bound graph for :func:`~predictors.stsgcn.localized.graph_convolution`.
        """
        pattern = self._pattern()
        values = self.localized.reshape(-1)[pattern.index]  # (nnz,)
        if self.mask is not None:
            values = self.mask.reshape(-1)[pattern.index] * values
        return pattern.bind(values)

    def _pattern(self) -> GraphPattern:
        """The block pattern of the ``localized`` buffer's support, rebuilt when it changes.

        Kept by the buffer's storage, version counter and device, so that loading other
        weights (``load_state_dict`` copies in place), a copy of the model or a move to
        another device builds a new one instead of using a stale pattern.
        """
        key = (
            self.localized.untyped_storage().data_ptr(),
            self.localized._version,
            str(self.localized.device),
        )
        if self._pattern_key != key:
            self._graph_pattern = GraphPattern(self.localized != 0, self.num_nodes)
            self._pattern_key = key
        assert self._graph_pattern is not None
        return self._graph_pattern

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
        graph = self.graph()  # A~ on its non-zero entries
        h = x.transpose(0, 1)  # (frames, batch, nodes, features)
        h = torch.relu(self.input_layer(h))  # (frames, batch, nodes, embedding_channels)
        for layer in self.layers:
            h = self.dropout(layer(h, graph))  # (frames - 2, batch, nodes, hidden)
        return self.output(h)  # (batch, horizon, nodes)


class EmbeddedSTSGCN(EmbeddedBackbone):
    """STSGCN fed through the Gaussian-kernel embedding (Eq. 3; ``stsgcn+embed``).

    Takes a :class:`~predictors.stsgcn.config.STSGCNEmbedConfig`; see
    :class:`predictors.embedding.EmbeddedBackbone`.
    """

    backbone_cls = STSGCN
