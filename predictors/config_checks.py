"""Validation shared by the model config dataclasses (torch-free, so configs stay light)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["EmbedKernelsField", "check_embed_kernels"]


def check_embed_kernels(k: Any) -> None:
    """Raises ValueError unless ``k`` (the embedding's number of centres) is an int >= 1."""
    if not isinstance(k, int) or isinstance(k, bool) or k < 1:
        raise ValueError(f"embed_kernels must be an int >= 1, got {k!r}")


@dataclass(frozen=True)
class EmbedKernelsField:
    """What a backbone's ``+embed`` config adds to the backbone's: the embedding's size.

    Listed first among the bases, ``class STGCNEmbedConfig(EmbedKernelsField, STGCNConfig)``:
    the field then comes after the backbone's (the order of the configs' fields is the
    backbone's, then ``embed_kernels``), and the backbone's checks run before this one.

    Attributes:
        embed_kernels: ``k``, the centres of :class:`predictors.embedding.GaussianKernelEmbedding`.
    """

    embed_kernels: int = 16

    def __post_init__(self) -> None:
        """Validates every field (the backbone's, then ``embed_kernels``).

        Raises:
            ValueError: Naming the first invalid field.
        """
        backbone_checks = getattr(super(), "__post_init__", None)
        if backbone_checks is not None:
            backbone_checks()
        check_embed_kernels(self.embed_kernels)
