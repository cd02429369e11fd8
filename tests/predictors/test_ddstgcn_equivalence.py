"""The sparse DDSTGCN products equal the dense formulation they replaced, on fixed weights.

Each reference below is the code the model ran before the CPU speed-ups (every operator along
the node / edge axis a dense ``(E, N)``, ``(N, E)`` or ``(batch, N, N)`` matrix multiplied by
``einsum``; the diffusion terms concatenated before their mixing convolution; the edge scorer's
1x1 convolutions), kept here verbatim but for the names of the replaced helpers
(``reference_*``), so that the new forward can be compared with it: same weights, same seed,
same outputs and gradients up to float round-off.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
import torch
from torch import nn

from predictors.ddstgcn import DDSTGCN, DDSTGCNConfig
from predictors.ddstgcn.blocks import (
    DiffusionConv,
    EdgeGatedTCN,
    EdgeScorer,
    HypergraphConv,
    apply_hypergraph,
)
from predictors.graph_ops import check_model_input
from predictors.sparse_products import SparseMatrix, SparsePattern, hstack, matmul_nodes, sparse_mm
from tests.predictors.helpers import gaussian_adjacency

# Absolute tolerances are relative to the largest entry of the reference tensor (when above 1):
# a gradient of the masks sums thousands of products of order 1, so float32 round-off is
# about 1e-6 of its scale, not of 1. In float64 the components agree to about 1e-14.
ATOL = 1e-5
RTOL = 1e-5
ATOL_64 = 1e-10
# Whole models: the round-off of a reordered sum grows through three layers, batch norm on a
# small batch and dropout's 1 / (1 - p); still float32 round-off.
MODEL_ATOL = 1e-4
MODEL_RTOL = 1e-4
DTYPES = pytest.mark.parametrize("dtype", [torch.float32, torch.float64])


# ------------------------------------------------------------------------------- references
def reference_apply_hypergraph(
    x: torch.Tensor, left: torch.Tensor, right: torch.Tensor, weights: torch.Tensor
) -> torch.Tensor:
    """The former ``apply_hypergraph``: dense factors by ``einsum``."""
    z = torch.einsum("ev,bcvt->bcet", right, x)  # (batch, channels, hyperedges, frames)
    w = weights[:, None, :, None] if weights.dim() == 2 else weights[None, None, :, None]
    return torch.einsum("ve,bcet->bcvt", left, z * w)  # (batch, channels, vertices, frames)


def reference_diffuse(support: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """The former ``_diffuse``: a dense ``(N, N)`` or ``(batch, N, N)`` support by ``einsum``."""
    if support.dim() == 2:
        return torch.einsum("ij,bcjt->bcit", support, x)
    return torch.einsum("bij,bcjt->bcit", support, x)


def reference_diffusion_conv(
    self: DiffusionConv, x: torch.Tensor, supports: list[torch.Tensor]
) -> torch.Tensor:
    """The former ``DiffusionConv.forward``."""
    terms = [x]
    for support in supports:
        h = x
        for _ in range(self.order):
            h = reference_diffuse(support, h)  # (batch, c_in, nodes, frames): P^k X
            terms.append(h)
    return self.dropout(self.mlp(torch.cat(terms, dim=1)))


def reference_hypergraph_conv(
    self: HypergraphConv,
    x: torch.Tensor,
    left: torch.Tensor,
    right: torch.Tensor,
    weights: torch.Tensor,
) -> torch.Tensor:
    """The former ``HypergraphConv.forward``."""
    c_out, terms = self.mlp.out_channels, self.order + 1
    # (c_out, terms * c_in, 1, k) -> (terms * c_out, c_in, 1, k): one conv for all Y_k.
    weight = self.mlp.weight.view(c_out, terms, self.c_in, *self.mlp.kernel_size)
    weight = weight.transpose(0, 1).reshape(terms * c_out, self.c_in, *self.mlp.kernel_size)
    y = nn.functional.conv2d(x, weight, dilation=(1, self.dilation))
    ys = y.view(y.shape[0], terms, c_out, *y.shape[2:])  # (batch, terms, c_out, V, t')
    out = ys[:, self.order]
    for k in range(self.order - 1, -1, -1):  # Horner: Y_0 + G (Y_1 + G (Y_2 + ..))
        out = ys[:, k] + reference_apply_hypergraph(out, left, right, weights)
    assert self.mlp.bias is not None
    return self.dropout(out + self.mlp.bias[None, :, None, None])


def reference_edge_tcn(
    self: EdgeGatedTCN,
    x: torch.Tensor,
    to_source: torch.Tensor,
    to_target: torch.Tensor,
    feature: torch.Tensor,
) -> torch.Tensor:
    """The former ``EdgeGatedTCN.forward``: the dense ``(2, E, N)`` selectors by ``einsum``."""
    c, c_out = self.channels, self.filter.out_channels
    f_source, f_target, f_feature = self.filter.weight.split([c, c, 1], dim=1)
    g_source, g_target, g_feature = self.gate.weight.split([c, c, 1], dim=1)
    # One convolution on the nodes for the four state parts, (batch, 4 c_out, N, t').
    weight = torch.cat([f_source, g_source, f_target, g_target], dim=0)
    y = nn.functional.conv2d(x, weight, dilation=(1, self.dilation))
    y = y.view(y.shape[0], 2, 2 * c_out, *y.shape[2:])  # (batch, source/target, 2 c_out, N, t')
    selectors = torch.stack([to_source, to_target])  # (2, E, N)
    out = torch.einsum("sen,bscnt->bcet", selectors, y)  # (batch, 2 c_out, E, t')
    assert self.filter.bias is not None and self.gate.bias is not None
    feature_weight = torch.cat([f_feature, g_feature]).sum(dim=(1, 2, 3))  # (2 c_out,)
    bias = torch.cat([self.filter.bias, self.gate.bias])  # (2 c_out,)
    constant = feature_weight[:, None] * feature[None, :] + bias[:, None]  # (2 c_out, E)
    out = out + constant[None, :, :, None]
    return torch.tanh(out[:, :c_out]) * torch.sigmoid(out[:, c_out:])


def reference_edge_scorer(
    self: EdgeScorer,
    x: torch.Tensor,
    edges: torch.Tensor,
    left: torch.Tensor,
    right: torch.Tensor,
    weights: torch.Tensor,
) -> torch.Tensor:
    """The former ``EdgeScorer.forward``."""
    h = x.permute(0, 2, 1, 3)  # (batch, nodes, channels, frames)
    source = (h @ self.time_source) @ self.channel_source  # (batch, nodes, half)
    target = (h @ self.time_target) @ self.channel_target  # (batch, nodes, half)
    u = torch.cat([source[:, edges[:, 0]], target[:, edges[:, 1]]], dim=2)  # (b, E, 2 half)
    u = self.out_conv(u.transpose(1, 2).unsqueeze(-1))  # (batch, channels, E, 1)
    gu = reference_apply_hypergraph(u, left, right, weights)  # (batch, channels, E, 1)
    s = self.dropout(self.mlp(torch.cat([u, gu], dim=1)))  # (batch, 1, E, 1)
    return torch.sigmoid(s[:, 0, :, 0])  # (batch, E)


def reference_edge_mask(self: DDSTGCN, weights: torch.Tensor, flat: torch.Tensor) -> torch.Tensor:
    """The former ``DDSTGCN._edge_mask``."""
    n = self.num_nodes
    empty = weights.new_zeros(weights.shape[0], n * n)
    return empty.index_copy(1, flat, weights).view(-1, n, n)


def reference_dynamic_supports(self: DDSTGCN, x: torch.Tensor, layer: int) -> list[torch.Tensor]:
    """The former ``DDSTGCN.dynamic_supports``: dense ``(batch, N, N)`` supports."""
    p_forward, p_backward = self.supports[0], self.supports[1]
    adaptive = self.adaptive_adjacency()
    if self.num_graph_edges == 0:  # no edge to weigh: the fixed supports are all zero
        return [p_forward, p_backward, adaptive]
    s_forward = self.scorers_forward[layer](
        x, self.graph_edges, self.graph_left, self.graph_right, self.graph_weight_forward
    )  # (batch, E_all)
    s_backward = self.scorers_backward[layer](
        x, self.graph_edges, self.graph_left, self.graph_right, self.graph_weight_backward
    )  # (batch, E_all)
    forward = p_forward * reference_edge_mask(self, s_forward, self.graph_flat_forward)
    backward = p_backward * reference_edge_mask(self, s_backward, self.graph_flat_backward)
    return [forward, backward, adaptive]


def reference_hyperedge_weights(self: DDSTGCN, x: torch.Tensor, layer: int) -> torch.Tensor:
    """The former ``DDSTGCN.hyperedge_weights``."""
    m = x.mean(dim=-1)  # (batch, residual, nodes)
    terms = [m] + [torch.einsum("ij,bcj->bci", s, m) for s in self.supports]
    w = self.weight_dropout(self.weight_convs[layer](torch.cat(terms, dim=1)))
    return w[:, 0]  # (batch, nodes)


def reference_forward(self: DDSTGCN, x: torch.Tensor) -> torch.Tensor:
    """The former ``DDSTGCN.forward``: dense ``(E, N)`` selectors and ``(N, E)`` fusion."""
    check_model_input(x, self.input_frames, self.num_nodes, self.in_features)
    h = x.permute(0, 3, 2, 1)  # (batch, features, nodes, frames)
    frames = h.shape[-1]
    if frames < self.receptive_field:
        h = nn.functional.pad(h, (self.receptive_field - frames, 0))  # zeros: the past
    elif frames > self.receptive_field:
        h = h[..., -self.receptive_field :]  # (batch, features, nodes, receptive_field)
    h = self.start_conv(self.start_norm(h))  # (batch, residual, nodes, 13)

    node_to_edge = self.node_to_edge_left @ self.node_to_edge_right  # (E, N) mask
    to_source = self.edge_source * node_to_edge  # (E, N): H_src, masked
    to_target = self.edge_target * node_to_edge  # (E, N): H_dst, masked
    to_node = self.edge_to_node * (self.edge_to_node_left @ self.edge_to_node_right)  # (N, E)

    skip: torch.Tensor | None = None
    for i in range(self.config.layers):
        residual = h  # (batch, residual, nodes, frames_i)
        # Hypergraph branch: node states -> edge (= hypergraph vertex) features
        # [a_e x_i, b_e x_j, 1 - a_ij], then the gated TCN.
        e = self.edge_tcns[i](h, to_source, to_target, self.edge_feature)
        # e: (batch, dilation, E, frames_i - (k - 1) d)
        weights = self.hyperedge_weights(residual, i)  # (batch, nodes)
        e = self.hyper_convs[i](e, self.hyper_left, self.hyper_right, weights)
        e = self.hyper_norms[i](e)  # (batch, residual / 2, E, frames_{i+1})

        # Graph branch: gated TCN, then diffusion over the dynamic supports.
        g = self.tcns[i](h)  # (batch, dilation, nodes, frames_i - (k - 1) d)
        g = self.graph_convs[i](g, self.dynamic_supports(residual, i))
        g = self.graph_norms[i](g)  # (batch, residual / 2, nodes, frames_{i+1})

        # Fusion: edge features back to their nodes, concatenated with the graph branch.
        back = torch.einsum("ne,bcet->bcnt", to_node, e)  # (batch, residual / 2, N, f)
        h = torch.cat([g, back], dim=1)  # (batch, residual, nodes, frames_{i+1})
        h = self.norms[i](h + residual[..., -h.shape[-1] :])
        # Only the last frame of the summed skips reaches the output (the reference crops
        # every skip to the next, shorter one), and a 1x1 conv acts frame by frame.
        s = self.skip_convs[i](h[..., -1:])  # (batch, skip, nodes, 1)
        skip = s if skip is None else skip + s
    assert skip is not None  # layers >= 1
    out = nn.functional.leaky_relu(skip)  # (batch, skip, nodes, 1)
    out = nn.functional.leaky_relu(self.end_conv_1(out))  # (batch, end, nodes, 1)
    return self.end_conv_2(out).squeeze(-1)  # (batch, horizon, nodes)


# ------------------------------------------------------------------------------- helpers
def _use_references(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every replaced code path back to its former formulation."""
    monkeypatch.setattr(DDSTGCN, "forward", reference_forward)
    monkeypatch.setattr(DDSTGCN, "dynamic_supports", reference_dynamic_supports)
    monkeypatch.setattr(DDSTGCN, "hyperedge_weights", reference_hyperedge_weights)
    monkeypatch.setattr(DiffusionConv, "forward", reference_diffusion_conv)
    monkeypatch.setattr(HypergraphConv, "forward", reference_hypergraph_conv)
    monkeypatch.setattr(EdgeGatedTCN, "forward", reference_edge_tcn)
    monkeypatch.setattr(EdgeScorer, "forward", reference_edge_scorer)


def _adjacency(n: int, loops: bool = True) -> np.ndarray:
    """A Gaussian-kernel graph with a zero row and, with ``loops``, some positive diagonal."""
    a = gaussian_adjacency(n, seed=2)
    if loops and n > 1:
        a[np.arange(0, n, 3), np.arange(0, n, 3)] = 0.7  # graph self-loops (E_all)
    return a


def _model(
    n: int,
    adjacency: np.ndarray | None = None,
    dtype: torch.dtype = torch.float32,
    **options: Any,
) -> DDSTGCN:
    torch.manual_seed(0)
    config = dataclasses.replace(DDSTGCNConfig(), **options)
    a = _adjacency(n) if adjacency is None else adjacency
    model = DDSTGCN(config, n, 2, 12, 3, a)
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():  # every parameter off its initial value
        for p in model.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=g))
    return model.to(dtype)


def _grads(out: torch.Tensor, *inputs: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The gradients of a fixed random projection of ``out``."""
    g = torch.Generator().manual_seed(11)
    weight = torch.randn(out.shape, generator=g)
    return torch.autograd.grad((out * weight).sum(), inputs, allow_unused=True)


def _close(new: torch.Tensor | None, old: torch.Tensor | None, atol: float, rtol: float) -> None:
    """``new`` equals ``old`` up to ``atol`` times the scale of ``old`` (at least 1)."""
    assert (new is None) == (old is None)
    if new is not None and old is not None:
        scale = max(1.0, float(old.detach().abs().max())) if old.numel() else 1.0
        torch.testing.assert_close(new, old, atol=atol * scale, rtol=rtol)


def _tolerance(dtype: torch.dtype) -> tuple[float, float]:
    """``(atol, rtol)`` of one component in ``dtype``."""
    return (ATOL, RTOL) if dtype == torch.float32 else (ATOL_64, ATOL_64)


def _random_sparse(rows: int, cols: int, density: float, batch: int | None) -> SparseMatrix:
    g = torch.Generator().manual_seed(rows * 31 + cols)
    keep = torch.rand(rows, cols, generator=g) < density
    r, c = keep.nonzero(as_tuple=True)
    perm = torch.randperm(r.numel(), generator=g)  # any order: from_pairs sorts them
    shape = (r.numel(),) if batch is None else (batch, r.numel())
    values = torch.randn(shape, generator=g, dtype=torch.float64)
    return SparseMatrix.from_pairs(r[perm], c[perm], values, (rows, cols))


# ------------------------------------------------------------------------------- the products
@pytest.mark.parametrize("batch", [None, 3])
@pytest.mark.parametrize(("rows", "cols"), [(7, 5), (5, 9), (1, 1)])
def test_matmul_nodes__sparse_equals_dense_with_gradients(
    batch: int | None, rows: int, cols: int
) -> None:
    matrix = _random_sparse(rows, cols, 0.4, batch)
    values = matrix.values.clone().requires_grad_(True)
    matrix = matrix._replace(values=values)
    x = torch.randn(3, 2, cols, 4, dtype=torch.float64, requires_grad=True)
    new = matmul_nodes(matrix, x)
    dense = matrix.to_dense()
    old = reference_diffuse(dense, x)
    torch.testing.assert_close(new, old)
    for a, b in zip(_grads(new, values, x), _grads(old, values, x), strict=True):
        _close(a, b, 1e-12, 1e-10)
    # The pattern module builds the same matrix; the first-order gradients are exact.
    pattern = SparsePattern(matrix.rows.numpy(), matrix.cols.numpy(), (rows, cols))
    assert torch.equal(pattern.rows, matrix.rows) and torch.equal(pattern.cols, matrix.cols)
    assert torch.equal(pattern.by_column, matrix.by_column)
    assert pattern.state_dict() == {}
    if batch is None and values.numel() > 0:
        x2 = torch.randn(cols, 3, dtype=torch.float64)
        torch.autograd.gradcheck(lambda v, z: sparse_mm(matrix._replace(values=v), z), (values, x2))


def test_hstack_and_to_dense() -> None:
    a, b = _random_sparse(6, 4, 0.5, None), _random_sparse(6, 3, 0.5, None)
    torch.testing.assert_close(hstack(a, b).to_dense(), torch.cat([a.to_dense(), b.to_dense()], 1))


@DTYPES
def test_apply_hypergraph__sparse_factors_equal_the_dense_ones(dtype: torch.dtype) -> None:
    atol, rtol = _tolerance(dtype)
    model = _model(17, dtype=dtype)
    for left, right, lp, rp in (
        (model.hyper_left, model.hyper_right, model.hyper_left_pattern, model.hyper_right_pattern),
        (model.graph_left, model.graph_right, model.graph_left_pattern, model.graph_right_pattern),
    ):
        sparse_left = lp.matrix(left[lp.rows, lp.cols])
        sparse_right = rp.matrix(right[rp.rows, rp.cols])
        torch.testing.assert_close(sparse_left.to_dense(), left, atol=0, rtol=0)
        torch.testing.assert_close(sparse_right.to_dense(), right, atol=0, rtol=0)
        x = torch.randn(4, 5, left.shape[0], 3, dtype=dtype, requires_grad=True)
        for shape in ((17,), (4, 17)):
            weights = torch.rand(shape, dtype=dtype, requires_grad=True)
            new = apply_hypergraph(x, sparse_left, sparse_right, weights)
            old = reference_apply_hypergraph(x, left, right, weights)
            _close(new, old, atol, rtol)
            for a, b in zip(_grads(new, x, weights), _grads(old, x, weights), strict=True):
                _close(a, b, atol, rtol)


# ------------------------------------------------------------------------------- the blocks
def _dense_operators(model: DDSTGCN) -> dict[str, torch.Tensor]:
    """The dense operators of the former forward (the einsum operands)."""
    node_to_edge = model.node_to_edge_left @ model.node_to_edge_right
    edge_to_node = model.edge_to_node_left @ model.edge_to_node_right
    return {
        "to_source": model.edge_source * node_to_edge,
        "to_target": model.edge_target * node_to_edge,
        "to_node": model.edge_to_node * edge_to_node,
        "hyper_left": model.hyper_left,
        "hyper_right": model.hyper_right,
    }


def test_forward_operators__are_the_dense_operators_at_their_nonzeros() -> None:
    model = _model(17)
    sparse, dense = model.forward_operators(), _dense_operators(model)
    assert sparse.keys() == dense.keys()
    for name, matrix in sparse.items():
        # Nothing outside the pattern: the sparse matrix is the whole operator.
        _close(matrix.to_dense(), dense[name], ATOL, RTOL)
        assert int(torch.count_nonzero(dense[name])) == matrix.rows.numel(), name


@DTYPES
def test_edge_tcn__sparse_selectors_equal_the_dense_einsum(dtype: torch.dtype) -> None:
    atol, rtol = _tolerance(dtype)
    model = _model(17, dtype=dtype)
    dense, sparse = _dense_operators(model), model.forward_operators()
    x = torch.randn(3, 40, 17, 13, dtype=dtype, requires_grad=True)
    tcn = model.edge_tcns[0]
    assert isinstance(tcn, EdgeGatedTCN)
    inputs = [x, model.node_to_edge_left, model.node_to_edge_right, *tcn.parameters()]
    feature = model.edge_feature
    old = reference_edge_tcn(tcn, x, dense["to_source"], dense["to_target"], feature)
    new = tcn(x, sparse["to_source"], sparse["to_target"], feature)
    _close(new, old, atol, rtol)
    for a, b in zip(_grads(new, *inputs), _grads(old, *inputs), strict=True):
        _close(a, b, atol, rtol)
    # Dense selectors, or one of each, still work (the former einsum).
    _close(tcn(x, dense["to_source"], dense["to_target"], feature), old, atol, rtol)
    _close(tcn(x, sparse["to_source"], dense["to_target"], feature), old, atol, rtol)


@DTYPES
def test_hypergraph_conv_and_fusion__sparse_equal_the_dense_products(dtype: torch.dtype) -> None:
    atol, rtol = _tolerance(dtype)
    model = _model(17, dtype=dtype).eval()
    dense, sparse = _dense_operators(model), model.forward_operators()
    e = torch.randn(3, 40, model.num_hyper_edges, 11, dtype=dtype, requires_grad=True)
    weights = torch.rand(3, 17, dtype=dtype, requires_grad=True)
    conv = model.hyper_convs[0]
    assert isinstance(conv, HypergraphConv)
    new = conv(e, sparse["hyper_left"], sparse["hyper_right"], weights)
    old = reference_hypergraph_conv(conv, e, dense["hyper_left"], dense["hyper_right"], weights)
    _close(new, old, atol, rtol)
    inputs = [e, weights, *conv.parameters()]
    for a, b in zip(_grads(new, *inputs), _grads(old, *inputs), strict=True):
        _close(a, b, atol, rtol)
    # The fusion T' q, with the gradient of its low-rank mask.
    inputs = [e, model.edge_to_node_left, model.edge_to_node_right]
    new = matmul_nodes(sparse["to_node"], e)
    old = torch.einsum("ne,bcet->bcnt", dense["to_node"], e)
    _close(new, old, atol, rtol)
    for a, b in zip(_grads(new, *inputs), _grads(old, *inputs), strict=True):
        _close(a, b, atol, rtol)


@DTYPES
def test_dynamic_supports_and_diffusion__sparse_equal_the_dense_supports(
    dtype: torch.dtype,
) -> None:
    atol, rtol = _tolerance(dtype)
    model = _model(17, dtype=dtype).eval()
    x = torch.randn(3, 40, 17, 9, dtype=dtype, requires_grad=True)  # layer 1: 9 frames
    h = torch.randn(3, 40, 17, 7, dtype=dtype, requires_grad=True)
    scorers = [*model.scorers_forward[1].parameters(), *model.scorers_backward[1].parameters()]
    weights = [model.graph_weight_forward, model.graph_weight_backward]
    graph_conv = model.graph_convs[1]
    assert isinstance(graph_conv, DiffusionConv)
    inputs = [x, h, model.embedding_source, *weights, *scorers, *graph_conv.parameters()]
    new_ops = model.dynamic_operators(x, 1)
    assert isinstance(new_ops[0], SparseMatrix) and isinstance(new_ops[1], SparseMatrix)
    old_supports = reference_dynamic_supports(model, x, 1)
    for new_support, old_support in zip(model.dynamic_supports(x, 1), old_supports, strict=True):
        _close(new_support, old_support, atol, rtol)
    new = graph_conv(h, new_ops)
    old = reference_diffusion_conv(graph_conv, h, old_supports)
    _close(new, old, atol, rtol)
    for a, b in zip(_grads(new, *inputs), _grads(old, *inputs), strict=True):
        _close(a, b, atol, rtol)


# ------------------------------------------------------------------------------- the model
def _run(model: DDSTGCN, x: torch.Tensor, seed: int) -> list[torch.Tensor | None]:
    """The output and every parameter's gradient (None where unused: no graph edges)."""
    model.zero_grad(set_to_none=True)
    torch.manual_seed(seed)
    out = model(x)
    (out * torch.linspace(-1.0, 2.0, out.numel()).view(out.shape)).square().mean().backward()
    grads = [None if p.grad is None else p.grad.clone() for p in model.parameters()]
    return [out.detach(), *grads]


@pytest.mark.parametrize("train", [False, True])
@pytest.mark.parametrize(
    ("n", "adjacency", "options"),
    [
        (23, None, {}),
        (9, None, {"top_k": 1, "hypergraph_order": 3, "diffusion_order": 1}),
        (6, _adjacency(6, loops=False), {"layers": 2, "kernel_size": 3, "dilation": 1}),
        (4, np.ones((4, 4)), {}),
        (4, np.zeros((4, 4)), {}),
        (1, np.ones((1, 1)), {}),
    ],
    ids=["n23", "n9-top1", "n6-layers2", "complete-with-loops", "no-edges", "one-sector"],
)
def test_ddstgcn__forward_and_gradients_equal_the_former_implementation(
    train: bool,
    n: int,
    adjacency: np.ndarray | None,
    options: dict[str, Any],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    model = _model(n, adjacency, **options).train(train)
    x = torch.randn(6, 12, n, 2, generator=torch.Generator().manual_seed(5))
    new = _run(model, x, seed=7)  # train: the same dropout masks (same seed, same order)
    _use_references(monkeypatch)
    old = _run(model, x, seed=7)
    for a, b in zip(new, old, strict=True):
        _close(a, b, MODEL_ATOL, MODEL_RTOL)


def test_ddstgcn__state_dict_keys_are_unchanged() -> None:
    model = _model(9)
    keys = set(model.state_dict())
    assert not any("pattern" in key for key in keys)
    assert {"edge_source", "edge_target", "edge_to_node", "hyper_left", "graph_left"} <= keys
    assert {"graph_flat_forward", "graph_flat_backward", "supports"} <= keys
    fresh = DDSTGCN(model.config, 9, 2, 12, 3, _adjacency(9))
    fresh.load_state_dict(model.state_dict())  # strict: the same keys


def test_ddstgcn__weights_of_another_graph_load_with_their_own_edges() -> None:
    # The sparse patterns are derived from the edge buffers: loading another graph's weights
    # (same sizes) must give that graph's model, not this one's edges with its values.
    n = 9
    adjacency = gaussian_adjacency(n, seed=1)
    order = np.random.default_rng(2).permutation(n)
    permuted = adjacency[np.ix_(order, order)]
    torch.manual_seed(0)
    source = DDSTGCN(DDSTGCNConfig(), n, 3, 12, 15, permuted).eval()
    target = DDSTGCN(DDSTGCNConfig(), n, 3, 12, 15, adjacency).eval()
    target.load_state_dict(source.state_dict())
    x = torch.randn(2, 12, n, 3)
    torch.testing.assert_close(target(x), source(x), rtol=0, atol=0)
