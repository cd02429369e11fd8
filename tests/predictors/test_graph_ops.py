"""Graph helpers on hand-computed 3-node examples."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from predictors.graph_ops import (
    chebyshev_polynomials,
    derive_now_and_after_load,
    num_parameters,
    scaled_laplacian,
    symmetrize,
    transition_matrices,
    transition_matrix,
    validate_adjacency,
)

PATH = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])  # 0 - 1 - 2
TRIANGLE = np.ones((3, 3)) - np.eye(3)
R = 1.0 / math.sqrt(2.0)


def test_graph_ops__scaled_laplacian_of_a_path():
    # Degrees (1, 2, 1): L = I - D^-1/2 A D^-1/2 has eigenvalues 0, 1, 2, so lambda_max = 2
    # and L~ = L - I = -D^-1/2 A D^-1/2.
    expected = np.array([[0.0, -R, 0.0], [-R, 0.0, -R], [0.0, -R, 0.0]])
    got = scaled_laplacian(PATH)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, expected, atol=1e-6)


def test_graph_ops__scaled_laplacian_of_a_triangle_uses_lambda_max_one_and_a_half():
    # L = I - A / 2 has eigenvalues 0, 1.5, 1.5, so L~ = (4/3) L - I: 1/3 on the diagonal,
    # -2/3 elsewhere.
    expected = np.full((3, 3), -2.0 / 3.0) + np.eye(3)
    np.testing.assert_allclose(scaled_laplacian(TRIANGLE), expected, atol=1e-6)


def test_graph_ops__scaled_laplacian_symmetrises_and_keeps_isolated_nodes_finite():
    # (A + A^T) / 2 links 0 and 1 with weight 1; node 2 has degree 0 (zero row in L).
    a = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    expected = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    np.testing.assert_allclose(scaled_laplacian(a), expected, atol=1e-6)
    np.testing.assert_allclose(symmetrize(a), [[0, 1, 0], [1, 0, 0], [0, 0, 0]])


@pytest.mark.parametrize("adjacency", [np.zeros((3, 3)), np.eye(3)], ids=["zeros", "identity"])
def test_graph_ops__degenerate_graph_falls_back_to_lambda_max_two(adjacency):
    # No edges between distinct nodes: L = 0, lambda_max taken as 2, so L~ = -I.
    np.testing.assert_allclose(scaled_laplacian(adjacency), -np.eye(3), atol=1e-6)


def test_graph_ops__chebyshev_polynomials_of_a_path():
    cheb = chebyshev_polynomials(scaled_laplacian(PATH), 3)
    assert cheb.shape == (3, 3, 3)
    assert cheb.dtype == np.float32
    np.testing.assert_allclose(cheb[0], np.eye(3), atol=1e-6)
    np.testing.assert_allclose(cheb[1], [[0, -R, 0], [-R, 0, -R], [0, -R, 0]], atol=1e-6)
    # T2 = 2 L~^2 - I with L~^2 = [[.5, 0, .5], [0, 1, 0], [.5, 0, .5]].
    np.testing.assert_allclose(cheb[2], [[0, 0, 1], [0, 1, 0], [1, 0, 0]], atol=1e-6)


def test_graph_ops__chebyshev_polynomials_of_a_triangle():
    cheb = chebyshev_polynomials(scaled_laplacian(TRIANGLE), 4)
    # L~^2 = I here, so T2 = I and T3 = 2 L~ T2 - T1 = L~.
    np.testing.assert_allclose(cheb[2], np.eye(3), atol=1e-6)
    np.testing.assert_allclose(cheb[3], cheb[1], atol=1e-6)


def test_graph_ops__chebyshev_order_one_is_the_identity_and_zero_is_refused():
    np.testing.assert_allclose(chebyshev_polynomials(np.zeros((2, 2)), 1), np.eye(2)[None])
    with pytest.raises(ValueError, match="order"):
        chebyshev_polynomials(np.zeros((2, 2)), 0)


def test_graph_ops__forward_and_backward_transition_matrices():
    a = np.array([[0.0, 1.0, 3.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    forward, backward = transition_matrices(a)
    # Rows of A sum to 4, 0, 2; row 1 has no out-edges and stays zero.
    np.testing.assert_allclose(
        forward, [[0.0, 0.25, 0.75], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], atol=1e-7
    )
    # Rows of A^T = [[0, 0, 2], [1, 0, 0], [3, 0, 0]] sum to 2, 1, 3.
    np.testing.assert_allclose(backward, [[0, 0, 1], [1, 0, 0], [1, 0, 0]], atol=1e-7)
    assert forward.dtype == backward.dtype == np.float32
    np.testing.assert_allclose(forward.sum(axis=1), [1, 0, 1], atol=1e-7)
    np.testing.assert_allclose(backward.sum(axis=1), [1, 1, 1], atol=1e-7)


def test_graph_ops__transition_matrix_of_zeros_stays_zero_not_nan():
    p = transition_matrix(np.zeros((3, 3)))
    assert np.all(np.isfinite(p))
    np.testing.assert_array_equal(p, np.zeros((3, 3)))
    np.testing.assert_allclose(transition_matrix(np.ones((3, 3))), np.full((3, 3), 1.0 / 3.0))


@pytest.mark.parametrize(
    ("adjacency", "message"),
    [
        (np.zeros((2, 3)), "square"),
        (np.zeros(3), "square"),
        (np.zeros((0, 0)), "at least one"),
        (np.array([[0.0, -1.0], [1.0, 0.0]]), "non-negative"),
        (np.array([[0.0, np.nan], [1.0, 0.0]]), "finite"),
        (np.array([[0.0, np.inf], [1.0, 0.0]]), "finite"),
    ],
)
def test_graph_ops__invalid_adjacency_is_refused(adjacency, message):
    with pytest.raises(ValueError, match=message):
        validate_adjacency(adjacency)
    with pytest.raises(ValueError, match=message):
        scaled_laplacian(adjacency)
    with pytest.raises(ValueError, match=message):
        transition_matrices(adjacency)


def test_graph_ops__num_parameters_counts_only_trainable_parameters():
    torch.manual_seed(0)
    model = nn.Sequential(nn.Linear(3, 2), nn.Linear(2, 1))  # 3*2+2 + 2*1+1 = 11
    assert num_parameters(model) == 11
    model[1].weight.requires_grad_(False)
    assert num_parameters(model) == 9


class _Derived(nn.Module):
    """A module whose ``double`` is derived from its saved ``base`` buffer, as the models do."""

    def __init__(self, base: float) -> None:
        super().__init__()
        self.register_buffer("base", torch.tensor([base]))
        self.derived_calls = 0
        derive_now_and_after_load(self)

    def derive_from_buffers(self) -> None:
        self.double = 2 * self.base.clone()
        self.derived_calls += 1


def test_derive_now_and_after_load__follows_loaded_buffers_in_copies_and_parents() -> None:
    import copy
    import pickle

    module = _Derived(1.0)
    assert module.double.item() == 2.0 and module.derived_calls == 1
    module.load_state_dict(_Derived(5.0).state_dict())
    assert module.double.item() == 10.0 and module.derived_calls == 2
    # A copy's and a pickle's hook derive their own state, not the original's.
    for other in (copy.deepcopy(module), pickle.loads(pickle.dumps(module))):
        other.load_state_dict(_Derived(3.0).state_dict())
        assert other.double.item() == 6.0
    assert module.double.item() == 10.0
    # Loaded through a parent module, the child derives again too.
    parent = nn.Sequential(module)
    parent.load_state_dict(nn.Sequential(_Derived(4.0)).state_dict())
    assert module.double.item() == 8.0
