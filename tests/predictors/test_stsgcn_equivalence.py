"""STSGCN's sparse localized graph convolutions equal the dense form, on fixed weights.

The references are the former ``STSGCL.forward``, ``HorizonOutputs.forward`` and
``STSGCN.forward``, kept verbatim: every window's ``3N`` nodes stacked (``unfold``) and
multiplied by the dense localized adjacency ``A~ = M * P``, and the output networks' second
layers as element-wise products. The new forward applies ``A~`` as sparse CSR bands (its
non-zero entries only, node-major layout, window by window, with the products recomputed in
the backward pass) and the second layers as one block-diagonal matrix product; outputs and
gradients (of the input, every weight and the learnable mask) agree up to float round-off.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torch import nn

from predictors.stsgcn import STSGCN, EmbeddedSTSGCN, STSGCNConfig, STSGCNEmbedConfig
from predictors.stsgcn.blocks import HorizonOutputs
from predictors.stsgcn.config import WINDOW
from predictors.stsgcn.localized import BoundGraph, GraphPattern, _runs, graph_convolution
from predictors.stsgcn.model import STSGCL
from tests.predictors.helpers import gaussian_adjacency

RTOL = 1e-5
ATOL = 1e-5
# Whole models: four STSGCLs of three graph convolutions each, then the output networks.
MODEL_RTOL = 1e-4
MODEL_ATOL = 1e-4

SMALL = STSGCNConfig(embedding_channels=8, hidden_channels=8, output_hidden=16, dropout=0.0)


# ------------------------------------------------------------------------------- references
def reference_stsgcl(layer: STSGCL, x: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
    """The former ``STSGCL.forward`` (dense ``(3N, 3N)`` product on the stacked windows)."""
    self = layer
    if self.temporal_emb is not None:
        x = x + self.temporal_emb[:, None, None, :]  # (frames, batch, nodes, c_in)
    if self.spatial_emb is not None:
        x = x + self.spatial_emb
    _, b, n, c = x.shape
    # Window w holds frames w, w+1, w+2; its node k N + i is node i of frame w + k.
    z = x.unfold(0, WINDOW, 1)  # (windows, batch, nodes, c_in, 3)
    z = z.permute(0, 1, 4, 2, 3).reshape(self.windows, b, WINDOW * n, c)  # (W, b, 3N, C)
    out: torch.Tensor | None = None
    last = len(self.gcns) - 1
    for layer, gcn in enumerate(self.gcns):
        # Only the middle frame of the last layer is kept (cropped), so only its N rows of
        # A~ z are computed there: the same result for a third of that layer's work.
        rows = adjacency[n : 2 * n] if layer == last else adjacency
        z = rows @ z  # (windows, batch, 3N or N, c)
        z = gcn(z)  # (windows, batch, 3N or N, width)
        # GLU: first half * sigmoid(second half), i.e. (A~zW1 + b1) * sigmoid(A~zW2 + b2).
        z = nn.functional.glu(z, dim=-1) if self.glu else torch.relu(z)
        middle = z if layer == last else z[:, :, n : 2 * n]  # (windows, batch, N, c_out)
        out = middle if out is None else torch.maximum(out, middle)
    assert out is not None  # gcn_layers >= 1
    return out  # (frames - 2, batch, nodes, c_out)


def reference_horizon_outputs(module: HorizonOutputs, x: torch.Tensor) -> torch.Tensor:
    """The former ``HorizonOutputs.forward`` (element-wise second layers)."""
    self = module
    t, b, n, c = x.shape
    horizon, k, hidden = self.weight1.shape
    h = x.permute(1, 2, 0, 3).reshape(b, n, t * c)  # (batch, nodes, frames * channels)
    # All first layers in one matrix product: (k, horizon * hidden) holds W_h1 side by side.
    w1 = self.weight1.permute(1, 0, 2).reshape(k, horizon * hidden)
    h = (h @ w1).reshape(b, n, horizon, hidden)  # (batch, nodes, horizon, hidden)
    h = torch.relu(h + self.bias1)
    y = (h * self.weight2).sum(dim=-1) + self.bias2  # (batch, nodes, horizon)
    return y.transpose(1, 2)  # (batch, horizon, nodes)


def reference_stsgcn(model: STSGCN, x: torch.Tensor) -> torch.Tensor:
    """The former ``STSGCN.forward`` (the dense ``A~ = M * P``, frame-major layout)."""
    self = model
    adjacency = self.adjacency()  # (3N, 3N)
    h = x.transpose(0, 1)  # (frames, batch, nodes, features)
    h = torch.relu(self.input_layer(h))  # (frames, batch, nodes, embedding_channels)
    for layer in self.layers:
        h = self.dropout(reference_stsgcl(layer, h, adjacency))  # (frames - 2, batch, N, hidden)
    return reference_horizon_outputs(self.output, h)  # (batch, horizon, nodes)


# ------------------------------------------------------------------------------- helpers
def _perturbed(model: STSGCN, seed: int) -> STSGCN:
    """``model`` with a mask away from its initial 0/1 (a trained mask re-weights edges)."""
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        if model.mask is not None:
            model.mask.mul_(torch.rand(model.mask.shape, generator=generator) + 0.5)
    return model


def _assert_grads_close(
    new: tuple[torch.Tensor, ...], old: tuple[torch.Tensor, ...], rtol: float, atol: float
) -> None:
    for g_new, g_old in zip(new, old, strict=True):
        scale = max(g_old.abs().max().item(), 1e-30)
        torch.testing.assert_close(g_new, g_old, rtol=rtol, atol=atol * scale)


def _adjacency(n: int, seed: int = 0) -> np.ndarray:
    return gaussian_adjacency(n, seed)  # asymmetric, zero diagonal, one all-zero row


# ------------------------------------------------------------------------------- components
def test_graph_pattern__holds_the_localized_graph_as_sparse_bands() -> None:
    n = 7
    model = _perturbed(STSGCN(SMALL, n, 2, 12, 3, _adjacency(n)), 0)
    pattern = model._pattern()
    support = model.localized != 0
    assert pattern.index.numel() == int(support.sum())
    rebuilt = torch.zeros(support.numel(), dtype=torch.bool)
    rebuilt[pattern.index] = True
    assert torch.equal(rebuilt.reshape(support.shape), support)
    graph = model.graph()
    dense = model.adjacency().detach()
    torch.testing.assert_close(graph.values, model.adjacency().reshape(-1)[pattern.index])
    # The whole matrix, the middle block row and the last one as CSR (and transposed).
    for lo, hi in [(0, 3), (1, 2), (2, 3)]:
        band, transposed, support_csr = graph.csr(lo, hi)
        rows = dense[lo * n : hi * n]
        assert torch.equal(band.to_dense(), rows)
        assert torch.equal(transposed.to_dense(), rows.T)
        assert torch.equal(support_csr.to_dense(), torch.zeros_like(rows))
    # No corner blocks (frames 0 and 2 are not linked); identity links between neighbours.
    assert not dense[:n, 2 * n :].any() and not dense[2 * n :, :n].any()
    assert torch.equal(dense[:n, n : 2 * n] != 0, torch.eye(n, dtype=torch.bool))


def test_runs__split_the_rows_into_consecutive_bands() -> None:
    assert _runs((0, 1, 2)) == [(0, 3, 0)]
    assert _runs((1,)) == [(1, 2, 0)]
    assert _runs((2, 0, 1)) == [(2, 3, 0), (0, 2, 1)]


@pytest.mark.parametrize("glu", [True, False])
@pytest.mark.parametrize("groups", [4, 1])
@pytest.mark.parametrize("frames", [True, False])
@pytest.mark.parametrize("rows", [(0, 1, 2), (1,), (2, 0)])
def test_graph_convolution__equals_the_dense_product_with_gradients(
    rows, frames, groups, glu
) -> None:
    # Any (3N, 3N) matrix: random sparse blocks (corners included), a diagonal one, a zero one.
    torch.manual_seed(0)
    n, b, c, c_out, windows = 6, 2, 5, 3, 4
    dense = torch.randn(3 * n, 3 * n) * (torch.rand(3 * n, 3 * n) < 0.4)
    dense[:n, n : 2 * n] = torch.diag(torch.rand(n) + 0.5)  # a diagonal block
    dense[2 * n :, :n] = 0.0  # an empty block
    dense.requires_grad_(True)
    width = 2 * c_out if glu else c_out
    weight = torch.randn(groups, c, width, requires_grad=True)
    bias = torch.randn(groups, width, requires_grad=True)
    shape = (windows + 2, n, b, c) if frames else (windows, 3, n, b, c)
    z = torch.randn(*shape, requires_grad=True)
    graph = BoundGraph.from_dense(dense, n)
    new, middle = graph_convolution(graph, z, weight, bias, frames=frames, rows=rows, glu=glu)
    # The dense form: stacked windows (windows, 3n, b c), the selected rows of the matrix.
    stacked = z.unfold(0, 3, 1).permute(0, 4, 1, 2, 3) if frames else z  # (W, 3, n, b, c)
    selected = torch.cat([dense[r * n : (r + 1) * n] for r in rows])  # (R n, 3n)
    y = selected @ stacked.reshape(windows, 3 * n, b * c)  # (W, R n, b c)
    pre = torch.baddbmm(  # groups 4 (one per window) or 1 (shared)
        bias[:, None].expand(windows, 1, width),
        y.reshape(windows, -1, c),
        weight.expand(windows, c, width),
    )
    act = nn.functional.glu(pre, dim=-1) if glu else torch.relu(pre)
    old = act.reshape(windows, len(rows), n, b, c_out)
    torch.testing.assert_close(new, old, rtol=RTOL, atol=ATOL)
    upstream = torch.randn_like(old)
    loss_new, loss_old = (new * upstream).sum(), (old * upstream).sum()
    if 1 in rows:  # the middle block's copy, with a gradient of its own
        crop = rows.index(1)
        assert middle is not None
        assert torch.equal(middle, new[:, crop])
        loss_new = loss_new + middle.square().sum()
        loss_old = loss_old + old[:, crop].square().sum()
    else:
        assert middle is None
    params = [z, dense, weight, bias]
    grads_new = torch.autograd.grad(loss_new, params)
    grads_old = torch.autograd.grad(loss_old, params)
    on = dense.detach() != 0  # the new product sees (and differentiates) the non-zero entries
    _assert_grads_close(
        (grads_new[0], grads_new[1][on], *grads_new[2:]),
        (grads_old[0], grads_old[1][on], *grads_old[2:]),
        RTOL,
        ATOL,
    )
    assert grads_new[1][~on].abs().max() == 0.0


def test_graph_pattern__rejects_a_support_that_is_not_blocks_of_n() -> None:
    with pytest.raises(ValueError, match="support must be"):
        GraphPattern(torch.ones(7, 7, dtype=torch.bool), 3)


@pytest.mark.parametrize(
    ("activation", "individual", "gcn_layers", "num_nodes"),
    [
        ("glu", True, 3, 11),
        ("relu", True, 3, 11),
        ("glu", False, 3, 11),
        ("glu", True, 1, 11),
        ("glu", True, 2, 5),
        ("glu", True, 3, 1),
        ("relu", False, 2, 2),
    ],
)
def test_stsgcl__equals_the_dense_form_with_gradients(
    activation, individual, gcn_layers, num_nodes
) -> None:
    torch.manual_seed(0)
    config = dataclasses.replace(
        SMALL, activation=activation, individual_modules=individual, gcn_layers=gcn_layers
    )
    model = _perturbed(STSGCN(config, num_nodes, 2, 12, 3, _adjacency(num_nodes)), 1)
    layer = model.layers[0]
    assert isinstance(layer, STSGCL)
    with torch.no_grad():  # embeddings away from their near-zero initialisation
        for p in (layer.temporal_emb, layer.spatial_emb):
            assert p is not None
            p.normal_()
    x = torch.randn(12, 3, num_nodes, 8, requires_grad=True)  # (frames, batch, nodes, c_in)
    new = layer(x, model.graph())
    old = reference_stsgcl(layer, x, model.adjacency())
    assert new.shape == old.shape == (10, 3, num_nodes, 8)
    torch.testing.assert_close(new, old, rtol=RTOL, atol=ATOL)
    params = [x, *layer.parameters(), model.mask]
    weight = torch.randn_like(old)
    grads_new = torch.autograd.grad((new * weight).sum(), params)
    grads_old = torch.autograd.grad((old * weight).sum(), params)
    _assert_grads_close(grads_new, grads_old, RTOL, ATOL)
    # A dense (3N, 3N) adjacency passed directly takes the same path, on its non-zero entries.
    torch.testing.assert_close(layer(x, model.adjacency()), old, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize(
    ("frames", "channels", "hidden", "horizon"), [(4, 64, 128, 15), (1, 3, 5, 1)]
)
def test_horizon_outputs__equal_the_element_wise_form_with_gradients(
    frames, channels, hidden, horizon
) -> None:
    torch.manual_seed(0)
    module = HorizonOutputs(frames, channels, hidden, horizon)
    x = torch.randn(frames, 3, 7, channels, requires_grad=True)  # (frames, batch, nodes, c)
    new, old = module(x), reference_horizon_outputs(module, x)
    assert new.shape == old.shape == (3, horizon, 7)
    torch.testing.assert_close(new, old, rtol=RTOL, atol=ATOL)
    upstream = torch.randn_like(old)
    params = [x, *module.parameters()]
    grads_new = torch.autograd.grad((new * upstream).sum(), params)
    grads_old = torch.autograd.grad((old * upstream).sum(), params)
    _assert_grads_close(grads_new, grads_old, RTOL, ATOL)


# ------------------------------------------------------------------------------- whole models
def _whole_model_case(model: nn.Module, reference, x: torch.Tensor, train: bool) -> None:
    model.train(train)
    params = [p for p in model.parameters() if p.requires_grad]
    torch.manual_seed(7)  # the same dropout masks in both passes
    new = model(x)
    grads_new = torch.autograd.grad(new.square().sum(), params)
    torch.manual_seed(7)
    old = reference(x)
    grads_old = torch.autograd.grad(old.square().sum(), params)
    assert not np.allclose(old.detach().numpy(), 0.0)
    torch.testing.assert_close(new, old, rtol=MODEL_RTOL, atol=MODEL_ATOL)
    _assert_grads_close(grads_new, grads_old, MODEL_RTOL, MODEL_ATOL)


@pytest.mark.parametrize("train", [False, True])
@pytest.mark.parametrize(
    "config",
    [
        STSGCNConfig(),  # the published sizes, dropout 0.3
        dataclasses.replace(SMALL, learnable_mask=False, individual_modules=False),
        dataclasses.replace(SMALL, activation="relu", temporal_embedding=False),
        dataclasses.replace(SMALL, spatial_embedding=False, num_layers=2),
    ],
    ids=["published", "no-mask-shared", "relu-no-temporal", "no-spatial-2-layers"],
)
def test_stsgcn__whole_model_equals_the_dense_form(config, train) -> None:
    torch.manual_seed(1)
    n = 13
    model = _perturbed(STSGCN(config, n, 3, 12, 5, _adjacency(n, seed=2)), 3)
    x = torch.randn(4, 12, n, 3)
    _whole_model_case(model, lambda v: reference_stsgcn(model, v), x, train)


def test_embedded_stsgcn__whole_model_equals_the_dense_form(monkeypatch) -> None:
    torch.manual_seed(2)
    n = 9
    model = EmbeddedSTSGCN(STSGCNEmbedConfig(embed_kernels=4), n, 3, 12, 4, _adjacency(n))
    _perturbed(model.backbone, 4)
    x = torch.randn(3, 12, n, 3)
    new = model.eval()(x).mean.detach()
    monkeypatch.setattr(STSGCN, "forward", reference_stsgcn)
    old = model(x).mean.detach()
    torch.testing.assert_close(new, old, rtol=MODEL_RTOL, atol=MODEL_ATOL)


def test_stsgcn__state_dict_keys_are_unchanged_and_a_loaded_graph_is_used() -> None:
    # The keys of the dense-product model: no new persistent buffer or parameter.
    torch.manual_seed(0)
    model = STSGCN(SMALL, 5, 2, 12, 3, _adjacency(5))
    expected = ["mask", "localized", "input_layer.weight", "input_layer.bias"]
    for i in range(4):
        expected += [f"layers.{i}.temporal_emb", f"layers.{i}.spatial_emb"]
        expected += [f"layers.{i}.gcns.{j}.{name}" for j in range(3) for name in ("weight", "bias")]
    expected += ["output.weight1", "output.bias1", "output.weight2", "output.bias2"]
    assert list(model.state_dict()) == expected
    # Loading another graph's weights (in place) rebuilds the block pattern from the buffer.
    other = _perturbed(STSGCN(SMALL, 5, 2, 12, 3, _adjacency(5, seed=3)), 5).eval()
    x = torch.randn(2, 12, 5, 2)
    model.eval()(x)  # builds the pattern of the first graph
    model.load_state_dict(other.state_dict())
    with torch.no_grad():
        torch.testing.assert_close(model(x), other(x), rtol=0, atol=0)
        torch.testing.assert_close(model(x), reference_stsgcn(other, x), rtol=RTOL, atol=ATOL)
