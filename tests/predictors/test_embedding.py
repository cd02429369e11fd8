"""The Gaussian-kernel embedding (Eq. 3) and its plug-in for STGCN / Graph WaveNet."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictors.embedding import EmbeddedBackbone, GaussianKernelEmbedding
from predictors.graph_wavenet import EmbeddedGraphWaveNet, GraphWaveNetEmbedConfig
from predictors.neural import default_adjacency
from predictors.stgcn import EmbeddedSTGCN, STGCNEmbedConfig
from predictors.train import ModelOutput, TrainConfig, as_output


def _sparse(batch: int = 16, n: int = 5, frames: int = 12) -> torch.Tensor:
    """Z-scored-like sparse counts: mostly one low value, a few spikes # (B, I, N, 2)."""
    g = torch.Generator().manual_seed(0)
    counts = (torch.rand(batch, frames, n, generator=g) < 0.15).float() * 3.0 - 0.4
    return torch.stack([counts, torch.zeros_like(counts)], dim=-1)


def test_embedding__eq2_by_hand_and_shapes() -> None:
    emb = GaussianKernelEmbedding(window=4, kernels=2)
    with torch.no_grad():
        emb.centres.copy_(torch.tensor([[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]]))
        emb.log_sigma.fill_(0.0)  # sigma = 1
        emb.weight.copy_(torch.tensor([[1.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0]]))
        emb.bias.copy_(torch.tensor([0.0, 0.0, 0.5, 0.0]))
    x = torch.tensor([1.0, 0.0, 1.0, 0.0]).view(1, 4, 1, 1)  # one sector's window
    out = emb(x)
    phi = np.exp(-np.array([2.0, 2.0]) / 2.0)  # ||x - C_1||^2 = ||x - C_2||^2 = 2
    np.testing.assert_allclose(out.activations.detach().view(2).numpy(), phi, rtol=1e-6)
    expected = phi[0] * np.array([1, 0, 0, 0]) + phi[1] * np.array([0, 2, 0, 0]) + [0, 0, 0.5, 0]
    np.testing.assert_allclose(out.reconstruction.detach().view(4).numpy(), expected, rtol=1e-6)
    assert out.features.shape == (1, 4, 1, 1 + 1 + 2)
    np.testing.assert_allclose(out.features[0, :, 0, 1].detach().numpy(), expected, rtol=1e-6)
    np.testing.assert_allclose(
        float(out.loss.detach()), np.mean((expected - [1, 0, 1, 0]) ** 2), rtol=1e-5
    )


def test_embedding__centres_and_sigma_get_gradients_and_reconstruction_improves() -> None:
    torch.manual_seed(0)
    emb = GaussianKernelEmbedding(window=12, kernels=8)
    x = _sparse()
    first = emb(x).loss
    first.backward()
    assert emb.centres.grad is not None and float(emb.centres.grad.abs().sum()) > 0
    assert emb.log_sigma.grad is not None and float(emb.log_sigma.grad.abs()) > 0
    optimizer = torch.optim.Adam(emb.parameters(), lr=5e-2)
    for _ in range(200):
        optimizer.zero_grad()
        loss = emb(x).loss
        loss.backward()
        optimizer.step()
    assert float(loss.detach()) < 0.5 * float(first.detach())


@pytest.mark.parametrize(
    ("cls", "config"),
    [
        (EmbeddedSTGCN, STGCNEmbedConfig(channels=(8, 4, 8), embed_kernels=4)),
        (
            EmbeddedGraphWaveNet,
            GraphWaveNetEmbedConfig(
                residual_channels=8, dilation_channels=8, skip_channels=8, end_channels=8
            ),
        ),
    ],
)
def test_plugin__baselines_behind_the_embedding(cls: type[EmbeddedBackbone], config) -> None:
    torch.manual_seed(0)
    model = cls(config, 5, 2, 12, 3, default_adjacency(5))
    out = model(_sparse(batch=2))
    assert isinstance(out, ModelOutput) and out.mean.shape == (2, 3, 5)
    assert out.aux_loss is not None and out.std is None
    (out.mean.square().mean() + out.aux_loss).backward()
    assert model.embedding.centres.grad is not None
    assert float(model.embedding.centres.grad.abs().sum()) > 0


def test_embed_configs__validate_the_new_field() -> None:
    with pytest.raises(ValueError, match="embed_kernels"):
        STGCNEmbedConfig(embed_kernels=0)
    with pytest.raises(ValueError, match="embed_kernels"):
        GraphWaveNetEmbedConfig(embed_kernels=True)
    with pytest.raises(ValueError, match="dropout"):
        STGCNEmbedConfig(dropout=2.0)  # the backbone's own checks still run


@pytest.mark.parametrize(
    ("package", "backbone"),
    [
        ("stgcn", "STGCN"),
        ("graph_wavenet", "GraphWaveNet"),
        ("ddstgcn", "DDSTGCN"),
        ("stsgcn", "STSGCN"),
        ("d2stgnn", "D2STGNN"),
    ],
)
def test_embed_configs__are_the_backbones_fields_then_embed_kernels(
    package: str, backbone: str
) -> None:
    """Every ``+embed`` config: the backbone's config, its fields in their order, then
    ``embed_kernels`` (16 by default); both fields' checks run, the backbone's first."""
    import dataclasses
    import importlib

    module = importlib.import_module(f"predictors.{package}.config")
    backbone_cls = getattr(module, f"{backbone}Config")
    embed_cls = getattr(module, f"{backbone}EmbedConfig")
    names = [f.name for f in dataclasses.fields(embed_cls)]
    assert names == [f.name for f in dataclasses.fields(backbone_cls)] + ["embed_kernels"]
    config = embed_cls()
    assert config.embed_kernels == 16 and isinstance(config, backbone_cls)
    assert dataclasses.replace(config, embed_kernels=4).embed_kernels == 4
    with pytest.raises(ValueError, match="embed_kernels"):
        embed_cls(embed_kernels=0)
    with pytest.raises(ValueError, match="dropout"):  # both wrong: the backbone's check first
        embed_cls(dropout=-1.0, embed_kernels=0)


def test_model_output__tensor_dict_and_tuple_forms() -> None:
    t = torch.zeros(1, 2, 3)
    assert as_output(t).mean is t and as_output(t).std is None
    d = as_output({"mean": t, "aux_loss": torch.tensor(1.0)})
    assert d.mean is t and d.aux_loss is not None and d.std is None
    with pytest.raises(TypeError):
        as_output([t])
    with pytest.raises(ValueError, match="aux_weight"):
        TrainConfig(aux_weight=-1.0)
    with pytest.raises(ValueError, match="std_weight"):
        TrainConfig(std_weight=float("inf"))
