"""The fast TDTGCN (and Graph WaveNet) paths equal the formulations they replaced, on fixed weights.

Each reference below is the code the model ran before the CPU speed-ups (dense ``(N, E)``
products over the hyperedges, edge-level features, operators by dense matrix products), kept
here verbatim so that the new forward can be compared with it: same weights, same seed, same
outputs and gradients up to float round-off.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from torch import nn

from predictors.graph_ops import diffuse
from predictors.graph_wavenet import GraphWaveNet, GraphWaveNetConfig
from predictors.graph_wavenet import model as graph_wavenet_model
from predictors.graph_wavenet.model import DiffusionGraphConv
from predictors.tdtgcn import TDTGCN, TDTGCNConfig
from predictors.tdtgcn import blocks as tdtgcn_blocks
from predictors.tdtgcn.blocks import GraphTensors, HeteroGCN
from predictors.tdtgcn.hypergraph import DualHypergraphGCN, HypergraphConv, incidence_pairs
from predictors.tdtgcn.temporal import FFTPeriodBlock
from tests.predictors.helpers import kernel_adjacency

ATOL = 1e-6
RTOL = 1e-5
# Whole models: the round-off of a reordered sum grows through four blocks, batch norm on a
# batch of 6 and dropout's 1 / (1 - p); still float32 round-off.
MODEL_ATOL = 1e-5
MODEL_RTOL = 1e-4


# ------------------------------------------------------------------------------- references
def reference_operators(conv: HypergraphConv, incidence: torch.Tensor) -> torch.Tensor:
    """The former ``HypergraphConv.operators``: dense ``(N, E) @ (E, N)`` products."""
    dv = incidence.sum(1)
    de = incidence.sum(0)
    dv_is = torch.where(dv > 0, dv.clamp_min(1e-12).rsqrt(), torch.zeros_like(dv))
    de_is = torch.where(de > 0, de.clamp_min(1e-12).rsqrt(), torch.zeros_like(de))
    left = dv_is[:, None] * incidence
    right = de_is[:, None] * incidence.T * dv_is[None, :]
    return torch.stack([(left * conv.psi**i) @ right for i in range(conv.order + 1)])


def reference_hypergraph_conv(
    conv: HypergraphConv, x: torch.Tensor, incidence: torch.Tensor
) -> torch.Tensor:
    """The former ``HypergraphConv.forward``."""
    ops = reference_operators(conv, incidence)
    terms = torch.einsum("kij,bcjt->bkcit", ops, x)
    b, k, c, n, t = terms.shape
    return conv.theta(terms.reshape(b, k * c, n, t))


def reference_dual(module: DualHypergraphGCN, x: torch.Tensor, graph: GraphTensors) -> torch.Tensor:
    """The former ``DualHypergraphGCN.forward``: edge features ``(B, C, E, T)`` in between."""

    def dense(values: torch.Tensor) -> torch.Tensor:
        out = torch.zeros_like(graph.incidence)
        return out.index_put((graph.edge_rows, graph.edge_cols), values)

    if module.num_edges == 0:
        back = torch.zeros_like(x)
    else:
        xe = torch.einsum("ve,bcvt->bcet", dense(module.w_in), x)
        b, _, e, t = xe.shape
        dist = graph.edge_distance.view(1, 1, e, 1).expand(b, 1, e, t)
        xe = module.edge_mlp(torch.cat([xe, dist], dim=1))
        back = torch.einsum("ve,bcet->bcvt", dense(module.w_out), xe)
    return module.dropout(reference_hypergraph_conv(module.conv, back, graph.incidence))


def reference_diffuse(support: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """The former ``_diffuse``: an ``einsum`` over the node axis."""
    return torch.einsum("ij,bcjt->bcit", support, x)


def reference_diffusion_conv(
    module: DiffusionGraphConv, x: torch.Tensor, supports: list[torch.Tensor]
) -> torch.Tensor:
    """The former ``DiffusionGraphConv.forward``: the 1x1 ``mlp`` of the concatenated terms."""
    terms = [x]
    for support in supports:
        h = x
        for _ in range(module.order):
            h = reference_diffuse(support, h)
            terms.append(h)
    return module.dropout(module.mlp(torch.cat(terms, dim=1)))


def reference_hetero(module: HeteroGCN, x: torch.Tensor, transitions: torch.Tensor) -> torch.Tensor:
    """The former ``HeteroGCN.forward``: ``alpha_r`` times each term, then the concatenation."""
    alpha = torch.softmax(module.relation_logits, 0) * transitions.shape[0]
    terms = [x]
    for r in range(transitions.shape[0]):
        h = x
        for _ in range(module.order):
            h = reference_diffuse(transitions[r], h)
            terms.append(alpha[r] * h)
    return module.dropout(module.reduce(torch.cat(terms, dim=1)))


# ------------------------------------------------------------------------------- helpers
def _use_references(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every replaced code path back to its former formulation."""
    monkeypatch.setattr(DualHypergraphGCN, "forward", reference_dual)
    monkeypatch.setattr(FFTPeriodBlock, "forward", reference_fft_block)
    monkeypatch.setattr(graph_wavenet_model, "_diffuse", reference_diffuse)
    monkeypatch.setattr(tdtgcn_blocks, "diffuse", reference_diffuse)
    monkeypatch.setattr(DiffusionGraphConv, "forward", reference_diffusion_conv)
    monkeypatch.setattr(HeteroGCN, "forward", reference_hetero)


def _perturb(model: nn.Module, seed: int = 3) -> None:
    """Moves every parameter off its initial value (psi, w_in, w_out are 1 or 1/d at start)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=g))


def _run(
    model: TDTGCN, x: torch.Tensor, seed: int
) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    model.zero_grad(set_to_none=True)
    torch.manual_seed(seed)
    out = model(x)
    assert out.std is not None and out.aux_loss is not None
    (out.mean.square().mean() + out.std.mean() + out.aux_loss).backward()
    grads = [p.grad.clone() for p in model.parameters() if p.grad is not None]
    return [out.mean.detach(), out.std.detach(), out.aux_loss.detach()], grads


# ------------------------------------------------------------------------------- tests
def test_incidence_pairs__sum_a_b_transposed_over_the_hyperedges() -> None:
    rng = np.random.default_rng(0)
    incidence = (rng.random((7, 9)) < 0.35).astype(np.float32)  # hyperedges of any size
    incidence[:, 4] = 0.0  # an empty hyperedge
    rows, cols = np.nonzero(incidence)
    a_vals, b_vals = rng.normal(size=rows.size), rng.normal(size=rows.size)
    a = np.zeros_like(incidence, dtype=np.float64)
    b = np.zeros_like(a)
    a[rows, cols], b[rows, cols] = a_vals, b_vals
    pairs = incidence_pairs(incidence)
    out = np.zeros((7, 7))
    products = a_vals[pairs.nz_rows] * b_vals[pairs.nz_cols]
    np.add.at(out, (pairs.rows.numpy(), pairs.cols.numpy()), products)
    np.testing.assert_allclose(out, a @ b.T, atol=1e-12)
    np.testing.assert_array_equal(cols[pairs.nz_rows], pairs.edges.numpy())
    np.testing.assert_array_equal(cols[pairs.nz_cols], pairs.edges.numpy())


def test_hypergraph_operators__equal_the_dense_products() -> None:
    model = TDTGCN(TDTGCNConfig(), 9, 3, 12, 4, kernel_adjacency(9))
    _perturb(model)
    graph = model.graph_tensors()
    conv = model.blocks[0].hgcn.conv
    torch.testing.assert_close(
        conv.operators(graph.incidence, graph.pairs),
        reference_operators(conv, graph.incidence),
        atol=ATOL,
        rtol=RTOL,
    )
    torch.testing.assert_close(
        conv.operators(graph.incidence), reference_operators(conv, graph.incidence)
    )


@pytest.mark.parametrize("n", [1, 2, 9])
def test_dual_hypergraph__node_side_equals_edge_features(n: int) -> None:
    torch.manual_seed(0)
    model = TDTGCN(TDTGCNConfig(dropout=0.0), n, 3, 12, 4, kernel_adjacency(n))
    _perturb(model)
    graph = model.graph_tensors()
    x = torch.randn(5, 32, n, 11)
    for block in model.blocks:
        want = reference_dual(block.hgcn, x, graph)
        torch.testing.assert_close(block.hgcn(x, graph), want, atol=ATOL, rtol=RTOL)
        unpaired = graph._replace(pairs=None)  # the pairs rebuilt from the incidence
        torch.testing.assert_close(block.hgcn(x, unpaired), want, atol=ATOL, rtol=RTOL)


@pytest.mark.parametrize("train", [False, True])
def test_tdtgcn__forward_and_gradients_equal_the_former_implementation(
    train: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    torch.manual_seed(0)
    model = TDTGCN(TDTGCNConfig(), 11, 3, 12, 15, kernel_adjacency(11, seed=2))
    _perturb(model)
    model.train(train)
    x = torch.randn(6, 12, 11, 3, generator=torch.Generator().manual_seed(5))
    new_out, new_grads = _run(model, x, seed=7)
    _use_references(monkeypatch)
    old_out, old_grads = _run(model, x, seed=7)
    for new, old in zip(new_out + new_grads, old_out + old_grads, strict=True):
        torch.testing.assert_close(new, old, atol=MODEL_ATOL, rtol=MODEL_RTOL)


def reference_fft_block(block: FFTPeriodBlock, x: torch.Tensor) -> torch.Tensor:
    """The former ``FFTPeriodBlock.forward``: the CNN of every period on every series."""
    b, c, n, t = x.shape
    weights = block.period_weights(x)
    flat = x.permute(0, 2, 1, 3).reshape(b * n, c, t)
    out = torch.zeros_like(x)
    for slot, p in enumerate(block.periods):
        rows = -(-t // p)
        padded = nn.functional.pad(flat, (0, rows * p - t))
        grid = padded.reshape(b * n, c, rows, p)
        y = block.conv(grid).reshape(b * n, c, rows * p)[..., :t]
        y = y.reshape(b, n, c, t).permute(0, 2, 1, 3)
        out = out + weights[:, None, :, slot, None] * y
    return out


@pytest.mark.parametrize("frames", [2, 7, 12])
def test_fft_block__chosen_periods_only_equals_every_period(frames: int) -> None:
    torch.manual_seed(0)
    block = FFTPeriodBlock(8, frames, k_top=3, kernel=3)
    x = torch.randn(4, 8, 5, frames, requires_grad=True)
    new = block(x)
    (new_grad,) = torch.autograd.grad(new.square().sum(), x)
    old = reference_fft_block(block, x)
    (old_grad,) = torch.autograd.grad(old.square().sum(), x)
    torch.testing.assert_close(new, old, atol=ATOL, rtol=RTOL)
    torch.testing.assert_close(new_grad, old_grad, atol=ATOL, rtol=RTOL)


@pytest.mark.parametrize("train", [False, True])
def test_graph_wavenet__forward_and_gradients_equal_the_former_implementation(
    train: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    torch.manual_seed(0)
    model = GraphWaveNet(GraphWaveNetConfig(), 11, 3, 12, 15, kernel_adjacency(11, seed=2))
    model.train(train)
    x = torch.randn(6, 12, 11, 3, generator=torch.Generator().manual_seed(5))
    results = []
    for reference in (False, True):
        if reference:
            monkeypatch.setattr(graph_wavenet_model, "_diffuse", reference_diffuse)
            monkeypatch.setattr(DiffusionGraphConv, "forward", reference_diffusion_conv)
        model.zero_grad(set_to_none=True)
        torch.manual_seed(7)
        out = model(x)
        out.square().mean().backward()
        results.append([out.detach()] + [p.grad.clone() for p in model.parameters()])
    for new, old in zip(*results, strict=True):
        torch.testing.assert_close(new, old, atol=MODEL_ATOL, rtol=MODEL_RTOL)


def test_diffuse__equals_the_einsum() -> None:
    support, x = torch.rand(7, 7), torch.randn(2, 3, 7, 5)
    torch.testing.assert_close(diffuse(support, x), reference_diffuse(support, x))


# ------------------------------------------------------------------- large sparse graphs
def sparse_graph(n: int, links: int, seed: int) -> np.ndarray:
    """A random ``(n, n)`` adjacency with about ``links`` links a sector (weights in (0, 1])."""
    rng = np.random.default_rng(seed)
    linked = rng.random((n, n)) < links / n
    np.fill_diagonal(linked, False)
    return np.where(linked, rng.uniform(0.1, 1.0, (n, n)), 0.0).astype(np.float32)


def _dense_twin(model: TDTGCN) -> TDTGCN:
    """A copy of ``model`` that takes the dense products everywhere (the former path)."""
    twin = copy.deepcopy(model)
    twin.pair_pattern = None
    twin.sparse_operators.get = lambda matrix: matrix  # type: ignore[method-assign]
    return twin


@pytest.mark.parametrize("train", [False, True])
def test_tdtgcn__sparse_hypergraph_and_relations_equal_the_dense_products(train: bool) -> None:
    # 200 sectors, about 3 links each (7 a sector once symmetrised, 3.5 % of the pairs): the
    # hypergraph operators by their nonzeros and the strong and weak relations as CSR (the
    # two-hop one, 18 %, stays dense); float64, so only round-off separates the two paths.
    # Gradients of every parameter, dropout and batch norm included.
    n = 200
    torch.manual_seed(0)
    model = TDTGCN(TDTGCNConfig(), n, 3, 12, 15, sparse_graph(n, 3, seed=1)).double()
    _perturb(model)
    model.train(train)
    graph = model.graph_tensors()
    assert model.pair_pattern is not None and isinstance(graph.relation_transitions, list)
    layouts = [op.layout for op in graph.relation_transitions]
    assert layouts.count(torch.sparse_csr) == 2 and layouts.count(torch.strided) == 1
    twin = _dense_twin(model)
    x = torch.randn(4, 12, n, 3, generator=torch.Generator().manual_seed(5), dtype=torch.float64)
    sparse_out, sparse_grads = _run(model, x, seed=7)
    dense_out, dense_grads = _run(twin, x, seed=7)
    assert not torch.equal(sparse_out[0], dense_out[0])  # the sparse path did run
    assert len(sparse_grads) == len(dense_grads)
    for new, old in zip(sparse_out + sparse_grads, dense_out + dense_grads, strict=True):
        torch.testing.assert_close(new, old, atol=1e-9, rtol=1e-7)


@pytest.mark.parametrize("n", [11, 200])
def test_tdtgcn__loaded_weights_of_another_graph_use_that_graphs_hyperedges(n: int) -> None:
    # The end pairs (and, on 200 sectors, their sparse pattern) are derived from the incidence,
    # not saved: after load_state_dict they must follow the loaded incidence. A model built on
    # one graph and loaded with the weights of a model on the same graph with its sectors
    # permuted must forecast exactly as that model does.
    adjacency = sparse_graph(n, 3, seed=2) if n > 100 else kernel_adjacency(n, seed=2)
    perm = np.random.default_rng(3).permutation(n)
    torch.manual_seed(0)
    permuted = TDTGCN(TDTGCNConfig(), n, 3, 12, 15, adjacency[np.ix_(perm, perm)]).eval()
    _perturb(permuted)
    model = TDTGCN(TDTGCNConfig(), n, 3, 12, 15, adjacency).eval()
    assert (model.pair_pattern is None) == (n < 100)
    model.load_state_dict(permuted.state_dict())
    x = torch.randn(2, 12, n, 3, generator=torch.Generator().manual_seed(4))
    with torch.no_grad():
        torch.testing.assert_close(model(x).mean, permuted(x).mean, rtol=0, atol=0)


def test_hypergraph_conv__a_pattern_without_its_pairs_is_refused() -> None:
    # The sparse path reads the pairs' values; without them it would silently take the dense one.
    n = 200
    model = TDTGCN(TDTGCNConfig(), n, 3, 12, 15, sparse_graph(n, 3, seed=1))
    graph = model.graph_tensors()
    conv = HypergraphConv(4, 4, graph.incidence.shape[1], 2)
    x = torch.randn(1, 4, n, 2)
    assert graph.pair_pattern is not None
    with pytest.raises(ValueError, match="a sparse pattern needs its pairs"):
        conv(x, graph.incidence, None, graph.pair_pattern)
    dense = conv(x, graph.incidence, graph.pairs)
    torch.testing.assert_close(conv(x, graph.incidence, graph.pairs, graph.pair_pattern), dense)
