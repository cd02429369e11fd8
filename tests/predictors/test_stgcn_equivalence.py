"""STGCN's faster layers equal the forms they replaced, on fixed weights.

The references are the former forwards, kept verbatim: ``ChebGraphConv``'s (every ``T_k(L~) x``
on the input channels, stacked, then ``Theta``; the new one mixes the channels first and skips
``T_0 = I``) and ``TemporalConv``'s (one ``self.conv(x)`` split into the GLU's halves; the new
one runs a channels-last weight and one convolution per half). Outputs and gradients agree up
to float round-off.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictors.graph_ops import chebyshev_polynomials, scaled_laplacian
from predictors.stgcn import STGCN, STGCNConfig
from predictors.stgcn.model import ChebGraphConv, TemporalConv
from tests.predictors.helpers import gaussian_adjacency

RTOL = 1e-5
ATOL = 1e-5


def reference_cheb_conv(layer: ChebGraphConv, x: torch.Tensor, cheb: torch.Tensor) -> torch.Tensor:
    """The former ``ChebGraphConv.forward``."""
    b, c, n, t = x.shape
    filtered = torch.einsum("kij,bcjt->bkcit", cheb, x)  # (batch, Ks, c_in, nodes, frames)
    filtered = filtered.reshape(b, layer.order * c, n, t)  # (batch, Ks * c_in, nodes, frames)
    return torch.relu(layer.theta(filtered) + layer.align(x))


def reference_temporal_conv(layer: TemporalConv, x: torch.Tensor) -> torch.Tensor:
    """The former ``TemporalConv.forward``."""
    out = layer.conv(x)  # (batch, width, nodes, frames - Kt + 1)
    if layer.align is None:
        return torch.sigmoid(out) if layer.activation == "sigmoid" else out
    residual = layer.align(x)[:, :, :, layer.kernel - 1 :]  # (batch, c_out, nodes, frames')
    if layer.activation == "glu":
        p, q = torch.split(out, layer.c_out, dim=1)  # one copy back, not two zero-filled
        return (p + residual) * torch.sigmoid(q)
    return torch.relu(out + residual)


@pytest.mark.parametrize("activation", ["glu", "relu", "sigmoid", "linear"])
@pytest.mark.parametrize(
    ("c_in", "c_out", "kernel"), [(3, 64, 3), (64, 16, 3), (8, 8, 4), (5, 2, 1)]
)
def test_temporal_conv__equals_the_one_convolution_form_with_gradients(
    activation, c_in, c_out, kernel
) -> None:
    torch.manual_seed(2)
    layer = TemporalConv(c_in, c_out, kernel, activation)
    x = torch.randn(3, c_in, 11, 7, requires_grad=True)
    new, old = layer(x), reference_temporal_conv(layer, x)
    assert new.shape == old.shape == (3, c_out, 11, 7 - kernel + 1)
    torch.testing.assert_close(new, old, rtol=RTOL, atol=ATOL)
    params = [x, *layer.parameters()]
    grads_new = torch.autograd.grad(new.square().sum(), params)
    grads_old = torch.autograd.grad(old.square().sum(), params)
    for g_new, g_old in zip(grads_new, grads_old, strict=True):
        torch.testing.assert_close(g_new, g_old, rtol=1e-4, atol=1e-4 * g_old.abs().max().item())


@pytest.mark.parametrize(("order", "c_in", "c_out"), [(3, 64, 16), (1, 8, 4), (2, 4, 8)])
def test_cheb_graph_conv__equals_the_stacked_form_with_gradients(order, c_in, c_out) -> None:
    torch.manual_seed(0)
    n = 17
    cheb = torch.from_numpy(chebyshev_polynomials(scaled_laplacian(gaussian_adjacency(n)), order))
    layer = ChebGraphConv(c_in, c_out, order)
    x = torch.randn(3, c_in, n, 5, requires_grad=True)
    new, old = layer(x, cheb), reference_cheb_conv(layer, x, cheb)
    torch.testing.assert_close(new, old, rtol=RTOL, atol=ATOL)
    params = [x, layer.theta.weight, layer.theta.bias]
    grads_new = torch.autograd.grad(new.square().sum(), params)
    grads_old = torch.autograd.grad(old.square().sum(), params)
    for g_new, g_old in zip(grads_new, grads_old, strict=True):
        torch.testing.assert_close(g_new, g_old, rtol=1e-4, atol=1e-4 * g_old.abs().max().item())


def test_stgcn__whole_model_equals_the_former_layers(monkeypatch) -> None:
    torch.manual_seed(1)
    n = 9
    model = STGCN(STGCNConfig(), n, 3, 12, 15, gaussian_adjacency(n)).eval()
    x = torch.randn(4, 12, n, 3)
    new = model(x)
    monkeypatch.setattr(ChebGraphConv, "forward", reference_cheb_conv)
    monkeypatch.setattr(TemporalConv, "forward", reference_temporal_conv)
    old = model(x)
    assert not np.allclose(new.detach().numpy(), 0.0)
    torch.testing.assert_close(new, old, rtol=RTOL, atol=ATOL)
