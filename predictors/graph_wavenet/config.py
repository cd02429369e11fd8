"""Hyper-parameters of Graph WaveNet (Wu, Pan, Long, Jiang and Zhang, IJCAI 2019)."""

from __future__ import annotations

from dataclasses import dataclass

from predictors.config_checks import EmbedKernelsField


@dataclass(frozen=True)
class GraphWaveNetConfig:
    """Configuration of :class:`predictors.graph_wavenet.model.GraphWaveNet`.

    The defaults are the published ones (Wu et al., Sec. 4 and the reference code): 4 blocks of
    2 gated TCN + graph convolution layers with dilations 1 and 2 and kernel 2 (receptive field
    13 frames), 32 residual and dilation channels, 256 skip channels, 512 end channels,
    diffusion order ``K = 2``, node embeddings of size 10 for the self-adaptive adjacency and
    dropout 0.3 (also the paper under study's value, Sec. V-B).

    Attributes:
        residual_channels: Channels of the residual stream (start 1x1 conv output).
        dilation_channels: Channels of the gated TCN output.
        skip_channels: Channels of every skip connection.
        end_channels: Channels of the first output 1x1 convolution.
        kernel_size: Length of the dilated causal convolution kernels (>= 2).
        blocks: Number of blocks; the dilation restarts at 1 in each.
        layers_per_block: Layers per block, dilations ``1, 2, 4, ...`` within a block.
        diffusion_order: ``K``, the number of diffusion steps per transition matrix (>= 1).
        embedding_dim: Size of the node embeddings ``E1``, ``E2`` of the adaptive adjacency.
        dropout: Dropout probability after each graph convolution, in ``[0, 1)``.
        adaptive_adjacency: Learn ``A_adp = softmax(relu(E1 E2^T))`` (Wu et al., Sec. 3.2).
        use_fixed_supports: Diffuse along the forward and backward transition matrices of the
            given adjacency (Wu et al., Sec. 3.2). With neither this nor ``adaptive_adjacency``
            the graph convolution becomes a 1x1 convolution (a plain WaveNet, as in the
            reference code).
    """

    residual_channels: int = 32
    dilation_channels: int = 32
    skip_channels: int = 256
    end_channels: int = 512
    kernel_size: int = 2
    blocks: int = 4
    layers_per_block: int = 2
    diffusion_order: int = 2
    embedding_dim: int = 10
    dropout: float = 0.3
    adaptive_adjacency: bool = True
    use_fixed_supports: bool = True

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
            "blocks",
            "layers_per_block",
            "diffusion_order",
            "embedding_dim",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if (
            not isinstance(self.kernel_size, int)
            or isinstance(self.kernel_size, bool)
            or self.kernel_size < 2
        ):
            raise ValueError(f"kernel_size must be an int >= 2, got {self.kernel_size!r}")
        if self.blocks * self.layers_per_block < 2:
            raise ValueError(
                "blocks * layers_per_block must be >= 2: only the skip output of the last layer "
                f"reaches the output, so one layer has no graph convolution (got blocks="
                f"{self.blocks}, layers_per_block={self.layers_per_block})"
            )
        if (
            isinstance(self.dropout, bool)
            or not isinstance(self.dropout, (int, float))
            or not 0.0 <= self.dropout < 1.0
        ):
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout!r}")
        for name in ("adaptive_adjacency", "use_fixed_supports"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")

    def dilations(self) -> tuple[int, ...]:
        """The dilation of every layer in order: ``(1, 2, ..., 1, 2, ...)`` per block."""
        return tuple(2**i for _ in range(self.blocks) for i in range(self.layers_per_block))

    def receptive_field(self) -> int:
        """The number of input frames the last output sees (13 for the defaults).

        Returns:
            ``1 + sum_layers (kernel_size - 1) * dilation``.
        """
        return 1 + sum((self.kernel_size - 1) * d for d in self.dilations())


@dataclass(frozen=True)
class GraphWaveNetEmbedConfig(EmbedKernelsField, GraphWaveNetConfig):
    """GraphWaveNet behind the Gaussian-kernel embedding (the paper's Eq. 3 plug-in, Sec. V-B).

    Its fields are the backbone's, then ``embed_kernels``
    (:class:`~predictors.config_checks.EmbedKernelsField`).
    """
