"""Hyper-parameters of TDTGCN (paper Sec. IV-A, Fig. "TDTGCN"; DESIGN 5)."""

from __future__ import annotations

from dataclasses import dataclass

import pywt

__all__ = ["ABLATION_FLAGS", "TDTGCNConfig"]

ABLATION_FLAGS = (  # each switches one component off (see TDTGCNConfig)
    "use_fft",
    "use_dwt",
    "use_embedding",
    "use_reverse_mapping",
    "use_dgcn",
    "use_hypergraph",
    "use_hetero",
)


@dataclass(frozen=True)
class TDTGCNConfig:
    """Configuration of :class:`predictors.tdtgcn.model.TDTGCN`.

    The paper's settings (Sec. V-B) are the defaults where it gives them: 4 main blocks, G-TCN
    dilation alternating 1 and 2, dropout 0.3 (the 12 input frames are the data pipeline's
    ``input_frames``, Adam lr 5e-4 / weight decay 1e-4 are :class:`~predictors.train.TrainConfig`
    defaults). The rest is not in the paper and follows Graph WaveNet (kernel 2, diffusion order
    2, node embeddings of 10), TimesNet (``k_top = 3``) or is small for CPU runs.

    Attributes:
        channels: Channels of the residual stream (MSTSF output and every block).
        skip_channels: Channels of each block's skip connection.
        end_channels: Size ``D`` of the latent ``X~`` per sector handed to the decoder.
        blocks: Number of 3-D spatio-temporal GCN blocks.
        dilation_cycle: G-TCN dilations, repeated over the blocks (``(1, 2)``: 1, 2, 1, 2).
        kernel_size: G-TCN kernel length (>= 2).
        diffusion_order: ``K``: diffusion steps ``i = 1..K`` after the ``i = 0`` term, in the
            D-GCN (Eq. 6), the DH-GCN (Eq. 7, powers of ``Psi_adp``) and the Hetero-GCN.
        node_embedding_dim: Size of the node embeddings of ``A_adp = softmax(relu(E1 E2^T))``.
        k_top: Dominant FFT frequencies kept by the MSTSF block (TimesNet).
        period_kernel: Kernel of the 2-D CNN over each period-reshaped series (odd).
        wavelet: A PyWavelets discrete wavelet name (``"db1"`` = Haar, ``"db2"``, ``"sym2"``...).
        dwt_levels: Decomposition levels; capped at ``pywt.dwt_max_level`` of the window.
        embed_kernels: ``k`` centres of the Gaussian-kernel embedding (Eq. 3).
        mixture_components: ``k`` components of the reverse-mapping mixture (Eq. 4).
        strong_quantile: Relation types: a link is "strong" when its symmetrised weight is at
            least this quantile of the positive weights, else "weak".
        dropout: Dropout probability after every graph convolution.
        use_fft: FFT period branch of the MSTSF block.
        use_dwt: DWT band branch of the MSTSF block.
        use_embedding: Gaussian-kernel embedding of the input (and its reconstruction loss).
        use_reverse_mapping: Mixture decoder (Eq. 4) and its uncertainty; off: a linear head.
        use_dgcn: Diffusion GCN (Eq. 6) in every block.
        use_hypergraph: Diffusion hypergraph GCN with the dual transformation (Eq. 7).
        use_hetero: Heterogeneous GCN over the relation types plus the feature reduction.
        spread_trains_mean: The reverse mapping's spread keeps its gradient into the mixture,
            so the trainer's NLL term on it also trains the point forecast (the form before
            the audit, docs/tdtgcn.md; the paper defines no spread). Off by default: the
            spread is the mixture's, detached, and the mean is trained by the loss alone.
    """

    channels: int = 32
    skip_channels: int = 64
    end_channels: int = 64
    blocks: int = 4
    dilation_cycle: tuple[int, ...] = (1, 2)
    kernel_size: int = 2
    diffusion_order: int = 2
    node_embedding_dim: int = 10
    k_top: int = 3
    period_kernel: int = 3
    wavelet: str = "db1"
    dwt_levels: int = 2
    embed_kernels: int = 16
    mixture_components: int = 8
    strong_quantile: float = 0.5
    dropout: float = 0.3
    use_fft: bool = True
    use_dwt: bool = True
    use_embedding: bool = True
    use_reverse_mapping: bool = True
    use_dgcn: bool = True
    use_hypergraph: bool = True
    use_hetero: bool = True
    spread_trains_mean: bool = False

    def __post_init__(self) -> None:
        """Validates every field.

        Raises:
            ValueError: Naming the first invalid field.
        """
        if isinstance(self.dilation_cycle, list):  # e.g. read back from JSON
            object.__setattr__(self, "dilation_cycle", tuple(self.dilation_cycle))
        for name in (
            "channels",
            "skip_channels",
            "end_channels",
            "blocks",
            "diffusion_order",
            "node_embedding_dim",
            "k_top",
            "period_kernel",
            "dwt_levels",
            "embed_kernels",
            "mixture_components",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        k = self.kernel_size
        if not isinstance(k, int) or isinstance(k, bool) or k < 2:
            raise ValueError(f"kernel_size must be an int >= 2, got {k!r}")
        if self.period_kernel % 2 != 1:
            raise ValueError(f"period_kernel must be odd, got {self.period_kernel}")
        cycle = self.dilation_cycle
        if (
            not isinstance(cycle, tuple)
            or not cycle
            or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 1 for d in cycle)
        ):
            raise ValueError(f"dilation_cycle must be a tuple of ints >= 1, got {cycle!r}")
        if not isinstance(self.wavelet, str) or self.wavelet not in pywt.wavelist(kind="discrete"):
            raise ValueError(f"wavelet must be a PyWavelets discrete wavelet, got {self.wavelet!r}")
        q = self.strong_quantile
        if isinstance(q, bool) or not isinstance(q, (int, float)) or not 0.0 <= q <= 1.0:
            raise ValueError(f"strong_quantile must be in [0, 1], got {q!r}")
        p = self.dropout
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= p < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {p!r}")
        for name in (*ABLATION_FLAGS, "spread_trains_mean"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")

    def dilations(self) -> tuple[int, ...]:
        """The G-TCN dilation of every block (``1, 2, 1, 2`` for the defaults)."""
        return tuple(self.dilation_cycle[i % len(self.dilation_cycle)] for i in range(self.blocks))

    def receptive_field(self) -> int:
        """Frames the output sees: ``1 + sum (kernel - 1) * d`` (7 for the defaults)."""
        return 1 + sum((self.kernel_size - 1) * d for d in self.dilations())

    @staticmethod
    def ablation_flags() -> tuple[str, ...]:
        """The names of the component switches."""
        return ABLATION_FLAGS
