"""The Gaussian-kernel embedding of sparse task flow (paper Sec. IV-A, Eq. 3), shared by TDTGCN
and the ``+embed`` variants of STGCN and Graph WaveNet (the paper's "for fairness" plug-in).

Eq. 3 (an RBF network over each sector's input window)::

    X~ = sum_j exp(-||X - C_j||^2 / (2 sigma^2)) W_j^T + b

``X`` is one sector's window of scaled counts (``input_frames`` values), ``C_j`` the ``k``
learnable temporal centres, ``sigma`` one adaptive width (learned as ``log sigma``), ``W_j`` the
per-kernel output weights (a window each) and ``b`` a bias window. The reconstruction term
``mean((X~ - X)^2)`` is returned as the auxiliary loss, so the embedding keeps what the sparse
input holds (the trainer adds it, weighted by ``TrainConfig.aux_weight``).

What the backbone sees: the original features plus ``1 + k`` channels per frame, the
reconstruction ``X~`` (a smooth, continuous version of the sparse count window, frame-aligned)
and the ``k`` kernel activations ``phi_j = exp(-||X - C_j||^2 / (2 sigma^2))`` (the latent
representation of the window, repeated on every frame). The plug-in wraps any backbone of the
model contract (:class:`EmbeddedBackbone`), building it with ``in_features + 1 + k`` inputs.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, NamedTuple

import numpy as np
import torch
from torch import nn

from predictors.train import ModelOutput, as_output

__all__ = ["EmbeddedBackbone", "EmbeddingOutput", "GaussianKernelEmbedding", "check_kernels"]


def check_kernels(value: Any, name: str = "embed_kernels") -> None:
    """Raises ValueError unless ``value`` is an int >= 1."""
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ValueError(f"{name} must be an int >= 1, got {value!r}")


class EmbeddingOutput(NamedTuple):
    """Result of :class:`GaussianKernelEmbedding`.

    Attributes:
        features: The input with ``1 + k`` channels appended. # (batch, frames, nodes, F + 1 + k)
        reconstruction: ``X~`` of Eq. 3. # (batch, nodes, frames)
        activations: The kernel activations ``phi``. # (batch, nodes, k)
        loss: ``mean((X~ - X)^2)``, the reconstruction term (a scalar).
    """

    features: torch.Tensor
    reconstruction: torch.Tensor
    activations: torch.Tensor
    loss: torch.Tensor


class GaussianKernelEmbedding(nn.Module):
    """Eq. 3: the Gaussian-kernel (RBF) embedding of each sector's sparse count window.

    Args:
        window: Frames of the input window (the length of ``X``, ``C_j`` and ``W_j``).
        kernels: ``k``, the number of centres.
        channel: The input feature holding the scaled counts (0 in this package).

    Attributes:
        centres: ``C_j``. # (k, window)
        log_sigma: ``log sigma`` (a scalar), initialised to ``log sqrt(window)`` so that the
            kernels start wide on z-scored windows.
        weight: ``W_j``. # (k, window)
        bias: ``b``. # (window,)
    """

    extra_features: int

    def __init__(self, window: int, kernels: int, channel: int = 0) -> None:
        super().__init__()
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        check_kernels(kernels, "kernels")
        self.window = window
        self.kernels = kernels
        self.channel = channel
        self.extra_features = 1 + kernels
        gen = torch.Generator().manual_seed(0)  # deterministic, independent of the global RNG
        self.centres = nn.Parameter(0.5 * torch.randn(kernels, window, generator=gen))
        self.log_sigma = nn.Parameter(torch.tensor(0.5 * math.log(window)))
        self.weight = nn.Parameter(torch.randn(kernels, window, generator=gen) / kernels)
        self.bias = nn.Parameter(torch.zeros(window))

    @property
    def sigma(self) -> torch.Tensor:
        """The adaptive width ``sigma`` (a scalar > 0)."""
        return self.log_sigma.exp()

    def activations(self, series: torch.Tensor) -> torch.Tensor:
        """``phi_j = exp(-||X - C_j||^2 / (2 sigma^2))``.

        Args:
            series: ``X``. # (batch, nodes, window)

        Returns:
            # (batch, nodes, k)
        """
        diff = series[:, :, None, :] - self.centres  # (batch, nodes, k, window)
        d2 = diff.square().sum(-1)  # (batch, nodes, k)
        return torch.exp(-d2 / (2.0 * self.sigma.square()))

    def forward(self, x: torch.Tensor) -> EmbeddingOutput:
        """Embeds ``x``.

        Args:
            x: ``(batch, window, nodes, F)`` z-scored model input.

        Returns:
            The features with ``1 + k`` channels appended, ``X~``, ``phi`` and the
            reconstruction loss.
        """
        if x.shape[1] != self.window:
            raise ValueError(f"expected {self.window} input frames, got {x.shape[1]}")
        series = x[..., self.channel].transpose(1, 2)  # (batch, nodes, window)
        phi = self.activations(series)  # (batch, nodes, k)
        recon = phi @ self.weight + self.bias  # (batch, nodes, window): sum_j phi_j W_j + b
        loss = (recon - series).square().mean()
        b, t, n, _ = x.shape
        extra = torch.cat(
            [
                recon.transpose(1, 2)[..., None],  # (batch, window, nodes, 1)
                phi[:, None].expand(b, t, n, self.kernels),  # (batch, window, nodes, k)
            ],
            dim=-1,
        )
        return EmbeddingOutput(torch.cat([x, extra], dim=-1), recon, phi, loss)


class EmbeddedBackbone(nn.Module):
    """A backbone of the model contract behind the Gaussian-kernel embedding (Eq. 3).

    Subclasses set ``backbone_cls``; their config is the backbone's config extended by an
    ``embed_kernels`` field (see ``predictors.stgcn.config.STGCNEmbedConfig``). The backbone
    is built for ``in_features + 1 + embed_kernels`` inputs; the forward returns a
    :class:`~predictors.train.ModelOutput` whose ``aux_loss`` is the reconstruction term.

    Args:
        config: The extended config.
        num_nodes: Number of sectors.
        in_features: Input features per sector and frame.
        input_frames: Window length.
        horizon: Frames forecast.
        adjacency: ``(N, N)`` adjacency, passed on to the backbone.
    """

    backbone_cls: ClassVar[type[nn.Module]]

    def __init__(
        self,
        config: Any,
        num_nodes: int,
        in_features: int,
        input_frames: int,
        horizon: int,
        adjacency: np.ndarray,
    ) -> None:
        super().__init__()
        self.embedding = GaussianKernelEmbedding(input_frames, config.embed_kernels)
        self.backbone = self.backbone_cls(
            config,
            num_nodes,
            in_features + self.embedding.extra_features,
            input_frames,
            horizon,
            adjacency,
        )

    def forward(self, x: torch.Tensor) -> ModelOutput:
        """``x`` ``(batch, I, N, F)`` -> mean ``(batch, H, N)`` and the reconstruction loss."""
        emb = self.embedding(x)
        out = as_output(self.backbone(emb.features))
        return ModelOutput(out.mean, out.std, emb.loss)
