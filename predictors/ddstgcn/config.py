"""Hyper-parameters of DDSTGCN (Sun, Jiang, Hu, Duan, Guo, Wang, Gao and Yin, IEEE T-ITS 2022)."""

from __future__ import annotations

from dataclasses import dataclass

from predictors.config_checks import EmbedKernelsField


@dataclass(frozen=True)
class DDSTGCNConfig:
    """Configuration of :class:`predictors.ddstgcn.model.DDSTGCN`.

    The defaults are those of the authors' reference code (github.com/j1o2h3n/DDSTGCN,
    ``train.py`` / ``engine.py`` / ``model.py``); the paper's text was not available here, so
    no number below is taken from it:

    * ``--nhid 40``: 40 residual and 40 dilation channels, ``skip = 8 * nhid = 320``,
      ``end = 16 * nhid = 640`` (``engine.py``). These are *not* Graph WaveNet's 32 / 256 / 512.
    * ``blocks=3, layers=1`` with the dilation fixed at 2 in every layer and kernel 2
      (``ddstgcn.__init__``): here ``layers=3, dilation=2, kernel_size=2``. Each layer shortens
      the sequence by ``2 (kernel - 1) dilation`` (the gated TCN, then the dilated temporal
      convolution that mixes the graph / hypergraph terms), so the receptive field is
      ``1 + 3 * 4 = 13`` frames; the reference pads its 12-frame input by one frame to 13.
    * Diffusion order 2 on both branches (``dgcn`` / ``dhgcn``: ``order=2``), node embeddings of
      size 10 for the adaptive adjacency and rank-10 learnable masks on the incidences
      (``nodevec``, ``edge_node_vec``, ``node_edge_vec``: ``10``).
    * ``--top_k 4`` for the hypergraph's edges, ``--dropout 0.3`` (also the paper under
      study's value, Sec. V-B).

    **Hypergraph normalisation.** The hypergraph convolution follows the reference code,
    ``Dv^-1/2 H W De^-1 H^T Dv^-1/2`` (``util.load_hadj``: ``invDE = DE^-1``, ``DV2 = DV^-1/2``),
    i.e. the *hyperedge* side is normalised with ``De^-1``, not ``De^-1/2``, as in HGNN (Feng et
    al., AAAI 2019). ``Dv`` and ``De`` are the degrees of the unweighted incidence, as there.

    Attributes:
        residual_channels: Channels of the residual stream (even: each branch outputs half).
        dilation_channels: Channels of the gated TCN outputs (node and edge streams).
        skip_channels: Channels of every skip connection.
        end_channels: Channels of the first output 1x1 convolution.
        kernel_size: Length of the dilated causal temporal kernels (>= 2).
        dilation: Dilation of every temporal convolution (the reference fixes 2).
        layers: Number of dual (graph + hypergraph) spatio-temporal layers.
        diffusion_order: ``K`` of the diffusion convolution on the graph branch.
        hypergraph_order: Powers ``G, G^2, ..`` of the hypergraph operator on the hypergraph
            branch.
        embedding_dim: Size of the node embeddings ``E1``, ``E2`` of the adaptive adjacency.
        incidence_rank: Rank of the learnable masks on the node-to-edge and edge-to-node
            incidence matrices.
        top_k: Edges kept per node for the dual hypergraph: the ``top_k`` strongest out- and
            in-neighbours of every node (plus a self-loop per node).
        dropout: Dropout probability after every graph and hypergraph convolution, in ``[0, 1)``.
    """

    residual_channels: int = 40
    dilation_channels: int = 40
    skip_channels: int = 320
    end_channels: int = 640
    kernel_size: int = 2
    dilation: int = 2
    layers: int = 3
    diffusion_order: int = 2
    hypergraph_order: int = 2
    embedding_dim: int = 10
    incidence_rank: int = 10
    top_k: int = 4
    dropout: float = 0.3

    def __post_init__(self) -> None:
        """Validates every field.

        Raises:
            ValueError: Naming the first invalid field.
        """
        for name in (
            "residual_channels",
            "dilation_channels",
            "skip_channels",
            "end_channels",
            "dilation",
            "layers",
            "diffusion_order",
            "hypergraph_order",
            "embedding_dim",
            "incidence_rank",
            "top_k",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if self.residual_channels % 2 != 0:
            raise ValueError(
                "residual_channels must be even (the graph and hypergraph branches each give "
                f"half of them), got {self.residual_channels}"
            )
        if (
            not isinstance(self.kernel_size, int)
            or isinstance(self.kernel_size, bool)
            or self.kernel_size < 2
        ):
            raise ValueError(f"kernel_size must be an int >= 2, got {self.kernel_size!r}")
        if (
            isinstance(self.dropout, bool)
            or not isinstance(self.dropout, (int, float))
            or not 0.0 <= self.dropout < 1.0
        ):
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout!r}")

    def frames_per_layer(self) -> tuple[int, ...]:
        """The number of frames entering every layer, then the one frame left at the end.

        Returns:
            ``(13, 9, 5, 1)`` for the defaults: each layer removes ``2 (kernel - 1) dilation``.
        """
        step = 2 * (self.kernel_size - 1) * self.dilation
        return tuple(self.receptive_field() - i * step for i in range(self.layers + 1))

    def receptive_field(self) -> int:
        """The number of input frames the output sees (13 for the defaults).

        Returns:
            ``1 + layers * 2 (kernel_size - 1) dilation``.
        """
        return 1 + self.layers * 2 * (self.kernel_size - 1) * self.dilation


@dataclass(frozen=True)
class DDSTGCNEmbedConfig(EmbedKernelsField, DDSTGCNConfig):
    """DDSTGCN behind the Gaussian-kernel embedding (the paper's Eq. 3 plug-in, Sec. V-B).

    Its fields are the backbone's, then ``embed_kernels``
    (:class:`~predictors.config_checks.EmbedKernelsField`).
    """
