"""Hyper-parameters of STGCN (Yu, Yin and Zhu, IJCAI 2018), with the published defaults."""

from __future__ import annotations

from dataclasses import dataclass

from predictors.config_checks import EmbedKernelsField


@dataclass(frozen=True)
class STGCNConfig:
    """Configuration of :class:`predictors.stgcn.model.STGCN`.

    The defaults are the published ones (Yu et al., Sec. 4): two ST-Conv blocks whose three
    layers have 64, 16 and 64 channels, temporal kernel ``Kt = 3`` and Chebyshev kernel
    ``Ks = 3``. The dropout is the paper under study's 0.3 (Sec. V-B), applied after each block.

    Attributes:
        channels: Output channels of the three layers of each ST-Conv block: the first gated
            temporal convolution, the spatial graph convolution and the second gated temporal
            convolution.
        num_blocks: Number of ST-Conv blocks (each one shortens the sequence by ``2 (Kt - 1)``).
        temporal_kernel: ``Kt``, the length of the temporal convolution kernels (>= 1).
        cheb_order: ``Ks``, the number of Chebyshev polynomials ``T_0 .. T_{Ks-1}`` (>= 1).
        dropout: Dropout probability after each ST-Conv block, in ``[0, 1)``.
    """

    channels: tuple[int, int, int] = (64, 16, 64)
    num_blocks: int = 2
    temporal_kernel: int = 3
    cheb_order: int = 3
    dropout: float = 0.3

    def __post_init__(self) -> None:
        """Validates every field.

        Raises:
            ValueError: Naming the first invalid field.
        """
        if isinstance(self.channels, list):  # e.g. a config read back from JSON
            object.__setattr__(self, "channels", tuple(self.channels))
        if (
            not isinstance(self.channels, tuple)
            or len(self.channels) != 3
            or not all(isinstance(c, int) and not isinstance(c, bool) for c in self.channels)
            or min(self.channels) < 1
        ):
            raise ValueError(f"channels must be a tuple of three ints >= 1, got {self.channels!r}")
        for name in ("num_blocks", "temporal_kernel", "cheb_order"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if (
            isinstance(self.dropout, bool)
            or not isinstance(self.dropout, (int, float))
            or not 0.0 <= self.dropout < 1.0
        ):
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout!r}")

    def min_input_frames(self) -> int:
        """The shortest input that leaves at least one frame for the output layer.

        Returns:
            ``2 * num_blocks * (Kt - 1) + 1`` (9 for the defaults).
        """
        return 2 * self.num_blocks * (self.temporal_kernel - 1) + 1


@dataclass(frozen=True)
class STGCNEmbedConfig(EmbedKernelsField, STGCNConfig):
    """STGCN behind the Gaussian-kernel embedding (the paper's Eq. 3 plug-in, Sec. V-B).

    Its fields are the backbone's, then ``embed_kernels``
    (:class:`~predictors.config_checks.EmbedKernelsField`).
    """
