"""Fixed diffusion operators as CSR on large sparse graphs: the same products, and when not."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
import torch

from predictors import graph_ops
from predictors.graph_ops import (
    SPARSE_MAX_DENSITY,
    SPARSE_MIN_NODES,
    SparseOperators,
    diffuse,
    transition_matrix,
)
from predictors.graph_wavenet import GraphWaveNet, GraphWaveNetConfig
from predictors.tdtgcn import TDTGCN, TDTGCNConfig


def sparse_transition(n: int, links: int, seed: int = 0) -> torch.Tensor:
    """A random ``(n, n)`` transition matrix with about ``links`` links per node."""
    rng = np.random.default_rng(seed)
    linked = rng.random((n, n)) < links / n
    np.fill_diagonal(linked, False)
    return torch.from_numpy(transition_matrix(np.where(linked, rng.random((n, n)), 0.0)))


def test_sparse_operators__csr_only_for_large_sparse_fixed_matrices() -> None:
    ops = SparseOperators()
    big = sparse_transition(SPARSE_MIN_NODES, 4)
    assert ops.get(big).layout == torch.sparse_csr
    small = sparse_transition(SPARSE_MIN_NODES - 1, 4)
    assert ops.get(small) is small  # too few nodes
    dense = torch.rand(SPARSE_MIN_NODES, SPARSE_MIN_NODES)
    assert ops.get(dense) is dense  # too many non-zeros
    at_line = torch.zeros(200, 200)
    at_line.view(-1)[: int(SPARSE_MAX_DENSITY * 200 * 200)] = 1.0
    assert ops.get(at_line).layout == torch.sparse_csr
    learned = big.clone().requires_grad_(True)
    assert ops.get(learned) is learned  # a learned support keeps its gradient


def test_sparse_operators__a_changed_buffer_gets_a_new_copy() -> None:
    ops = SparseOperators()
    matrix = sparse_transition(150, 4, seed=1)
    first = ops.get(matrix)
    assert ops.get(matrix) is first  # cached
    matrix.copy_(sparse_transition(150, 4, seed=2))  # what load_state_dict does
    second = ops.get(matrix)
    assert second is not first
    torch.testing.assert_close(second.to_dense(), matrix, rtol=0, atol=0)


def test_sparse_operators__a_model_using_them_deep_copies_and_pickles() -> None:
    n = 160
    adjacency = (sparse_transition(n, 6, seed=4).numpy() > 0) * 0.5
    model = GraphWaveNet(GraphWaveNetConfig(), n, 3, 12, 15, adjacency).eval()
    x = torch.randn(2, 12, n, 3)
    out = model(x)  # fills the CSR cache
    assert model.sparse_operators._cache
    for clone in (copy.deepcopy(model), pickle.loads(pickle.dumps(model))):
        assert not clone.sparse_operators._cache
        torch.testing.assert_close(clone(x), out, rtol=0, atol=0)


def test_diffuse__csr_equals_dense_in_value_and_gradient_along_a_chain() -> None:
    torch.manual_seed(0)
    p = sparse_transition(160, 6)
    csr = SparseOperators().get(p)
    assert csr.layout == torch.sparse_csr
    x = torch.randn(3, 4, 160, 5, requires_grad=True)
    dense_out = diffuse(p, diffuse(p, x))
    sparse_out = diffuse(csr, diffuse(csr, x))
    assert sparse_out.shape == (3, 4, 160, 5)
    torch.testing.assert_close(sparse_out, dense_out, rtol=1e-5, atol=1e-6)
    weight = torch.randn_like(dense_out)
    (g_dense,) = torch.autograd.grad((dense_out * weight).sum(), x)
    (g_sparse,) = torch.autograd.grad((sparse_out * weight).sum(), x)
    torch.testing.assert_close(g_sparse, g_dense, rtol=1e-5, atol=1e-6)


def test_models__sparse_fixed_supports_give_the_dense_forward(monkeypatch) -> None:
    n = 160
    adjacency = (sparse_transition(n, 6, seed=3).numpy() > 0) * 0.5
    x = torch.randn(2, 12, n, 3)
    for model_cls, config in ((GraphWaveNet, GraphWaveNetConfig()), (TDTGCN, TDTGCNConfig())):
        torch.manual_seed(0)
        model = model_cls(config, n, 3, 12, 15, adjacency).eval()
        out = model(x)
        sparse_out = out if torch.is_tensor(out) else out.mean
        with monkeypatch.context() as patch:
            patch.setattr(graph_ops, "SPARSE_MIN_NODES", 10**9)
            model.sparse_operators = SparseOperators()
            out = model(x)
        dense_out = out if torch.is_tensor(out) else out.mean
        assert not torch.equal(sparse_out, dense_out)  # the CSR path did run
        torch.testing.assert_close(sparse_out, dense_out, rtol=1e-5, atol=1e-5)


def test_fit__large_sparse_graph_with_micro_batches_trains() -> None:
    # The fit's output check fills the CSR cache before the micro-batch probe copies the model.
    import predictors
    from benchmarks.perf.predictors import random_dataset

    dataset = random_dataset(160, 300, 3600.0, 6, 0)
    predictor = predictors.make(
        "graph-wavenet", epochs=1, max_windows=8, max_val_windows=4, batch_size=8,
        activation_budget_mb=2.0, device="cpu", progress=False, mc_samples=0,
    )  # fmt: skip
    report = predictor.fit(dataset)
    assert 1 <= report.micro_batch_size < 8
    assert np.isfinite(report.train_loss).all()
    assert predictor.predict(dataset).mean.shape == (160, 15)


def test_sparse_mm__a_matrix_without_nonzeros_gives_zeros_and_zero_gradients(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``addmm`` leaves its uninitialised output as it was for an empty sparse matrix: the
    product must not be whatever the memory held (here made NaN on purpose)."""
    from predictors.sparse_products import SparseMatrix, sparse_mm

    def nan_empty(self: torch.Tensor, *size: int, **kwargs: object) -> torch.Tensor:
        return torch.full(size, float("nan"), dtype=self.dtype)

    monkeypatch.setattr(torch.Tensor, "new_empty", nan_empty)
    none = torch.zeros(0, dtype=torch.long)
    values = torch.zeros(0, dtype=torch.float64, requires_grad=True)
    matrix = SparseMatrix.from_pairs(none, none, values, (2, 3))
    x = torch.randn(3, 4, dtype=torch.float64, requires_grad=True)
    out = sparse_mm(matrix, x)
    assert torch.equal(out, torch.zeros(2, 4, dtype=torch.float64))
    out.sum().backward()
    assert x.grad is not None and torch.equal(x.grad, torch.zeros_like(x))
