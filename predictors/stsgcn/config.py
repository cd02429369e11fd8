"""Hyper-parameters of STSGCN (Song, Lin, Guo and Wan, AAAI 2020), with the published defaults."""

from __future__ import annotations

from dataclasses import dataclass

from predictors.config_checks import EmbedKernelsField

__all__ = ["ACTIVATIONS", "WINDOW", "STSGCNConfig", "STSGCNEmbedConfig"]

WINDOW = 3
"""Frames per localized spatial-temporal graph (Song et al., Sec. "Localized ... Graph")."""

ACTIVATIONS = ("glu", "relu")


@dataclass(frozen=True)
class STSGCNConfig:
    """Configuration of :class:`predictors.stsgcn.model.STSGCN`.

    The defaults are the published ones. Song et al., Sec. "Experiments / Settings": 4 STSGCLs,
    each STSGCM with 3 graph convolutions of 64 filters, GLU activation, individual (non-shared)
    STSGCMs, spatial and temporal embeddings and the learnable mask (the full model of their
    ablation table). The reference code (``Davidham3/STSGCN``,
    ``config/PEMS08/individual_GLU_mask_emb.json`` and ``models/stsgcn.py``) gives the two
    sizes the paper leaves out: the input layer's 64 channels
    (``first_layer_embedding_size``) and the 128 hidden units of every output layer
    (``output_layer(num_of_filters=128)``). The reference has no dropout; ``dropout = 0.3`` is
    the paper under study's value (Sec. V-B), as for every backbone of this package, applied
    after each STSGCL (``dropout=0.0`` gives the reference network).

    Attributes:
        embedding_channels: ``C`` of the input layer (a fully connected layer + ReLU applied
            to every node and frame).
        hidden_channels: Filters of every graph convolution (all of a module's layers share
            one size, since the aggregation takes an element-wise max over them).
        num_layers: Number of STSGCLs; each shortens the sequence by ``WINDOW - 1 = 2``
            frames, so the input needs at least ``2 * num_layers + 1`` frames.
        gcn_layers: Graph convolutions per STSGCM (their outputs are max-aggregated).
        output_hidden: Hidden units of each horizon step's two-layer output network.
        activation: ``"glu"`` (the paper's ``(A'hW1 + b1) * sigmoid(A'hW2 + b2)``) or
            ``"relu"`` (its ablation ``relu(A'hW + b)``).
        individual_modules: One STSGCM per window position (the paper's model); ``False``
            shares one STSGCM over all positions of a layer (its "sharing" ablation).
        learnable_mask: Multiply the localized adjacency element-wise by a learnable
            ``(3N, 3N)`` mask initialised to ``1`` on its non-zero entries (reference code).
        temporal_embedding: Add a learnable ``(T, C)`` temporal embedding to each STSGCL input.
        spatial_embedding: Add a learnable ``(N, C)`` spatial embedding to each STSGCL input.
        dropout: Dropout probability after each STSGCL, in ``[0, 1)``.
    """

    embedding_channels: int = 64
    hidden_channels: int = 64
    num_layers: int = 4
    gcn_layers: int = 3
    output_hidden: int = 128
    activation: str = "glu"
    individual_modules: bool = True
    learnable_mask: bool = True
    temporal_embedding: bool = True
    spatial_embedding: bool = True
    dropout: float = 0.3

    def __post_init__(self) -> None:
        """Validates every field.

        Raises:
            ValueError: Naming the first invalid field.
        """
        for name in (
            "embedding_channels",
            "hidden_channels",
            "num_layers",
            "gcn_layers",
            "output_hidden",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        for name in (
            "individual_modules",
            "learnable_mask",
            "temporal_embedding",
            "spatial_embedding",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if (
            isinstance(self.dropout, bool)
            or not isinstance(self.dropout, (int, float))
            or not 0.0 <= self.dropout < 1.0
        ):
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout!r}")

    def min_input_frames(self) -> int:
        """The shortest input that leaves one frame after the STSGCLs.

        Returns:
            ``num_layers * (WINDOW - 1) + 1`` (9 for the defaults; the paper uses 12).
        """
        return self.num_layers * (WINDOW - 1) + 1

    def output_frames(self, input_frames: int) -> int:
        """Frames left after the STSGCLs (4 for the defaults and 12 input frames).

        Args:
            input_frames: Length of the input window.

        Returns:
            ``input_frames - num_layers * (WINDOW - 1)`` (may be < 1 for a too-short input).
        """
        return input_frames - self.num_layers * (WINDOW - 1)


@dataclass(frozen=True)
class STSGCNEmbedConfig(EmbedKernelsField, STSGCNConfig):
    """STSGCN behind the Gaussian-kernel embedding (the paper's Eq. 3 plug-in, Sec. V-B).

    Its fields are the backbone's, then ``embed_kernels``
    (:class:`~predictors.config_checks.EmbedKernelsField`).
    """
