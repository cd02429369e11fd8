"""Hyper-parameters of D2STGNN (Shao, Zhang, Wang, Wei and Xu, VLDB 2022)."""

from __future__ import annotations

from dataclasses import dataclass

from predictors.config_checks import EmbedKernelsField

_POSITIVE_INTS = (
    "hidden_dim",
    "node_dim",
    "time_dim",
    "num_layers",
    "spatial_order",
    "temporal_kernel",
    "gap",
    "forecast_dim",
    "output_hidden",
    "gate_hidden",
    "num_heads",
    "time_of_day_slots",
)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class D2STGNNConfig:
    """Configuration of :class:`predictors.d2stgnn.model.D2STGNN`.

    The defaults are the published METR-LA ones of the reference code (``configs/METR-LA.yaml``
    of github.com/zezhishao/D2STGNN, identical in BasicTS ``baselines/D2STGNN/METR-LA.py``):
    hidden size 32, node embeddings of size 10, time-of-day / day-of-week embeddings of size 10
    (288 time-of-day slots), spatial order ``k_s = 2``, temporal kernel ``k_t = 3``, dropout
    0.1, 5 decoupled layers (hard-coded ``num_layers = 5`` in the reference model), ``gap = 3``
    output frames per forecast hidden state, forecast branches of 256 channels, an output
    layer of 512 hidden units, an estimation-gate MLP of 64 hidden units and 4 attention heads
    in the inherent block. As in the reference (``use_pre=False, dy_graph=True,
    sta_graph=True``) the diffusion convolution uses the dynamic graphs (masked by the forward
    and backward transition matrices) and the self-adaptive graph, not the pre-defined
    transition matrices themselves (``predefined_graph=True`` adds them).

    Attributes:
        hidden_dim: Channels of the hidden signal of every layer (``d``).
        node_dim: Size of the source and target node embeddings ``E_u``, ``E_d``.
        time_dim: Size of the time-of-day and day-of-week embeddings ``T^D``, ``T^W``.
        num_layers: Decoupled spatial-temporal layers; each shortens the sequence by
            ``temporal_kernel - 1`` frames.
        spatial_order: ``k_s``, the powers ``P^1 .. P^{k_s}`` of every transition matrix.
        temporal_kernel: ``k_t``, the frames of one localized spatial-temporal convolution.
        gap: Output frames that each forecast hidden state is mapped to (the reference's way to
            limit error accumulation of the auto-regressive forecast branches).
        forecast_dim: Channels of the forecast branches (summed over layers and blocks).
        output_hidden: Hidden units of the two-layer output MLP.
        gate_hidden: Hidden units of the estimation gate's MLP.
        num_heads: Heads of the inherent block's self-attention (must divide ``hidden_dim``).
        dropout: Dropout probability, in ``[0, 1)``.
        time_of_day_slots: Rows of the time-of-day embedding table; the time of day in
            ``[0, 1)`` picks row ``floor(t * slots)``.
        time_of_day_feature: Input feature holding the time of day in ``[0, 1)`` (1 in this
            package's pipeline), or None. Ignored when ``>= in_features``.
        day_of_week_feature: Input feature holding the day of week / 7 (2 in this package's
            pipeline), or None. Ignored when ``>= in_features``.
        dynamic_graph: Learn the per-sample dynamic transition matrices (dynamic graph learning).
        adaptive_graph: Use the self-adaptive ``softmax(relu(E_u E_d^T))``.
        predefined_graph: Also diffuse along the pre-defined forward / backward transition
            matrices themselves (the reference's ``use_pre``, off in its published runs).
    """

    hidden_dim: int = 32
    node_dim: int = 10
    time_dim: int = 10
    num_layers: int = 5
    spatial_order: int = 2
    temporal_kernel: int = 3
    gap: int = 3
    forecast_dim: int = 256
    output_hidden: int = 512
    gate_hidden: int = 64
    num_heads: int = 4
    dropout: float = 0.1
    time_of_day_slots: int = 288
    time_of_day_feature: int | None = 1
    day_of_week_feature: int | None = 2
    dynamic_graph: bool = True
    adaptive_graph: bool = True
    predefined_graph: bool = False

    def __post_init__(self) -> None:
        """Validates every field.

        Raises:
            ValueError: Naming the first invalid field.
        """
        for name in _POSITIVE_INTS:
            value = getattr(self, name)
            if not _is_int(value) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if self.hidden_dim % self.num_heads:
            raise ValueError(
                f"num_heads must divide hidden_dim, got num_heads={self.num_heads}, "
                f"hidden_dim={self.hidden_dim}"
            )
        if (
            isinstance(self.dropout, bool)
            or not isinstance(self.dropout, (int, float))
            or not 0.0 <= self.dropout < 1.0
        ):
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout!r}")
        for name in ("time_of_day_feature", "day_of_week_feature"):
            value = getattr(self, name)
            if value is not None and (not _is_int(value) or value < 1):
                raise ValueError(
                    f"{name} must be None or an int >= 1 (feature 0 is the count), got {value!r}"
                )
        if (
            self.time_of_day_feature is not None
            and self.time_of_day_feature == self.day_of_week_feature
        ):
            raise ValueError(
                "time_of_day_feature and day_of_week_feature must differ, both are "
                f"{self.time_of_day_feature}"
            )
        for name in ("dynamic_graph", "adaptive_graph", "predefined_graph"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")

    def receptive_field(self) -> int:
        """The fewest input frames the layers need (shorter inputs are zero-padded on the left).

        Returns:
            ``num_layers * (temporal_kernel - 1) + 1`` (11 for the defaults): the last layer
            still has one frame.
        """
        return self.num_layers * (self.temporal_kernel - 1) + 1

    def num_supports(self) -> int:
        """Transition matrices of one localized spatial-temporal convolution.

        Returns:
            ``k_s`` powers of each of: the two dynamic graphs, the adaptive graph and the two
            pre-defined transition matrices, as enabled (6 for the defaults).
        """
        graphs = 2 * int(self.dynamic_graph) + int(self.adaptive_graph)
        graphs += 2 * int(self.predefined_graph)
        return graphs * self.spatial_order


@dataclass(frozen=True)
class D2STGNNEmbedConfig(EmbedKernelsField, D2STGNNConfig):
    """D2STGNN behind the Gaussian-kernel embedding (the Eq. 3 plug-in of the paper under study).

    Its fields are the backbone's, then ``embed_kernels``
    (:class:`~predictors.config_checks.EmbedKernelsField`).
    """
