"""Fixed graph matrices shared by the graph neural predictors (numpy in, float32 arrays out).

Everything here is computed once, at model construction, from the sector adjacency ``A`` (the
warehouse's Eq. 1 Gaussian-kernel matrix, or the identity / an all-ones matrix for data sets
without a map):

* :func:`scaled_laplacian` and :func:`chebyshev_polynomials` give the spectral filters of STGCN
  (Yu, Yin and Zhu, IJCAI 2018, Sec. 3.2, Eq. 3: ``Theta *G x = sum_k theta_k T_k(L~) x`` with
  ``L~ = 2 L / lambda_max - I``).
* :func:`transition_matrix` and :func:`transition_matrices` give the forward and backward
  random-walk matrices ``P_f = A / rowsum(A)`` and ``P_b = A^T / rowsum(A^T)`` of Graph WaveNet's
  diffusion convolution (Wu et al., IJCAI 2019, Sec. 3.2; the paper under study, Sec. IV-A).
* :func:`num_parameters` counts trainable parameters (the trainer prints it).
* :func:`diffuse` applies an ``(N, N)`` operator along the node axis of a
  ``(batch, channels, nodes, frames)`` tensor (the one product every diffusion layer uses);
  :class:`SparseOperators` gives a fixed operator as a sparse (CSR) matrix when the graph is
  large and sparse (a warehouse-scale map: hundreds of sectors, a few links each), where the
  dense product spends almost all of its time multiplying zeros.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

__all__ = [
    "SPARSE_MAX_DENSITY",
    "SPARSE_MIN_NODES",
    "SparseOperators",
    "chebyshev_polynomials",
    "default_adjacency",
    "derive_now_and_after_load",
    "diffuse",
    "num_parameters",
    "scaled_laplacian",
    "symmetrize",
    "transition_matrices",
    "transition_matrix",
    "validate_adjacency",
]

FloatArray = npt.NDArray[np.float32]

# A fixed operator is applied as a CSR matrix when it has at least this many nodes and at most
# this share of non-zero entries: a 700-sector map with 8 links per sector (1.1 %) runs its
# diffusions 3x faster, forward and backward, on one CPU thread; at 10 % the two are even, and
# below 128 nodes the dense product is cheap anyway. Every preset and profile (<= 29 sectors)
# therefore keeps the dense product, bit for bit.
SPARSE_MIN_NODES = 128
SPARSE_MAX_DENSITY = 0.05

# Below this the largest Laplacian eigenvalue is taken as degenerate (a graph with no edges).
_LAMBDA_EPS = 1e-8


def validate_adjacency(adjacency: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Checks an adjacency matrix and returns it as a float64 copy.

    Args:
        adjacency: A ``(N, N)`` array of non-negative, finite edge weights, ``N >= 1``. It may be
            asymmetric and may have all-zero rows.

    Returns:
        The matrix as a new ``float64`` array.

    Raises:
        ValueError: If the matrix is not two-dimensional and square, is empty, or has NaN,
            infinite or negative entries.
    """
    a = np.array(adjacency, dtype=np.float64, copy=True)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"adjacency must be a square (N, N) matrix, got shape {a.shape}")
    if a.shape[0] < 1:
        raise ValueError("adjacency must have at least one node")
    if not np.all(np.isfinite(a)):
        raise ValueError("adjacency must be finite (it has NaN or infinite entries)")
    if np.any(a < 0):
        raise ValueError("adjacency must be non-negative (it has negative entries)")
    return a


def check_model_sizes(
    num_nodes: int, in_features: int, input_frames: int, horizon: int, adjacency: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """The constructor checks every model shares: sizes >= 1 and an (N, N) valid adjacency.

    Returns:
        The validated adjacency. # (num_nodes, num_nodes)
    """
    for name, value in (
        ("num_nodes", num_nodes),
        ("in_features", in_features),
        ("input_frames", input_frames),
        ("horizon", horizon),
    ):
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    adj = validate_adjacency(adjacency)
    if adj.shape != (num_nodes, num_nodes):
        raise ValueError(f"adjacency has shape {adj.shape}, expected ({num_nodes}, {num_nodes})")
    return adj


def check_model_input(x: torch.Tensor, input_frames: int, num_nodes: int, in_features: int) -> None:
    """Raises ValueError unless ``x`` is ``(batch, input_frames, num_nodes, in_features)``."""
    expected = (input_frames, num_nodes, in_features)
    if x.dim() != 4 or tuple(x.shape[1:]) != expected:
        raise ValueError(
            f"expected input (batch, {', '.join(map(str, expected))}), got {tuple(x.shape)}"
        )


def symmetrize(adjacency: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Returns ``(A + A^T) / 2``, the undirected graph that a spectral Laplacian needs.

    Args:
        adjacency: A valid ``(N, N)`` adjacency (see :func:`validate_adjacency`).

    Returns:
        The symmetric ``(N, N)`` float64 matrix.
    """
    a = validate_adjacency(adjacency)
    return 0.5 * (a + a.T)


def scaled_laplacian(adjacency: npt.ArrayLike) -> FloatArray:
    """The rescaled normalised Laplacian ``L~ = 2 L / lambda_max - I`` of STGCN (Yu et al., Eq. 3).

    The adjacency is first symmetrised (:func:`symmetrize`), then ``L = I - D^-1/2 W D^-1/2``
    on the nodes with positive degree; a node with degree zero gets an all-zero row and column
    in ``L`` (the reference implementation's convention: ``L = D - W`` normalised only where
    both degrees are positive). ``lambda_max`` is the largest eigenvalue of ``L`` (at most 2);
    when it is degenerate (no edges at all, so ``L = 0``) the upper bound 2 is used, which gives
    ``L~ = L - I``.

    Args:
        adjacency: A valid ``(N, N)`` adjacency, possibly asymmetric.

    Returns:
        The ``(N, N)`` float32 matrix ``L~``, symmetric, with eigenvalues in ``[-1, 1]``.
    """
    w = symmetrize(adjacency)
    n = w.shape[0]
    degree = w.sum(axis=1)
    inv_sqrt = np.zeros(n)
    positive = degree > 0
    inv_sqrt[positive] = 1.0 / np.sqrt(degree[positive])
    laplacian = np.diag(degree) - w  # (N, N) combinatorial Laplacian D - W
    laplacian = inv_sqrt[:, None] * laplacian * inv_sqrt[None, :]  # D^-1/2 (D - W) D^-1/2
    laplacian = 0.5 * (laplacian + laplacian.T)  # exact symmetry for eigvalsh
    lambda_max = float(np.linalg.eigvalsh(laplacian)[-1])
    if not np.isfinite(lambda_max) or lambda_max < _LAMBDA_EPS:
        lambda_max = 2.0
    scaled = (2.0 / lambda_max) * laplacian - np.eye(n)
    return scaled.astype(np.float32)


def chebyshev_polynomials(laplacian: npt.ArrayLike, order: int) -> FloatArray:
    """The Chebyshev polynomials ``T_0(L~) .. T_{order-1}(L~)`` of a scaled Laplacian.

    Uses the recurrence ``T_0 = I``, ``T_1 = L~``, ``T_k = 2 L~ T_{k-1} - T_{k-2}`` (Yu et al.,
    Sec. 3.2, Eq. 3; ``order`` is their kernel size ``Ks``).

    Args:
        laplacian: A ``(N, N)`` scaled Laplacian, e.g. from :func:`scaled_laplacian`.
        order: The number of polynomials ``Ks >= 1``.

    Returns:
        A ``(order, N, N)`` float32 array.

    Raises:
        ValueError: If ``order < 1`` or the Laplacian is not square.
    """
    if order < 1:
        raise ValueError(f"order must be >= 1, got {order}")
    lap = np.asarray(laplacian, dtype=np.float64)
    if lap.ndim != 2 or lap.shape[0] != lap.shape[1]:
        raise ValueError(f"laplacian must be a square (N, N) matrix, got shape {lap.shape}")
    n = lap.shape[0]
    polys = [np.eye(n)]
    if order > 1:
        polys.append(lap.copy())
    for _ in range(2, order):
        polys.append(2.0 * lap @ polys[-1] - polys[-2])
    return np.stack(polys).astype(np.float32)  # (order, N, N)


def transition_matrix(adjacency: npt.ArrayLike) -> FloatArray:
    """The random-walk matrix ``P = A / rowsum(A)`` (Wu et al., Sec. 3.2).

    Each row with a positive sum is divided by that sum, so it sums to 1; an all-zero row (a
    node with no out-edges) stays all zero instead of becoming NaN.

    Args:
        adjacency: A valid ``(N, N)`` adjacency.

    Returns:
        The ``(N, N)`` float32 row-stochastic (or zero-row) matrix.
    """
    a = validate_adjacency(adjacency)
    rowsum = a.sum(axis=1)
    inv = np.zeros_like(rowsum)
    inv[rowsum > 0] = 1.0 / rowsum[rowsum > 0]
    return (inv[:, None] * a).astype(np.float32)


def transition_matrices(adjacency: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The forward and backward diffusion matrices of Graph WaveNet (Wu et al., Sec. 3.2).

    ``P_f = A / rowsum(A)`` and ``P_b = A^T / rowsum(A^T)``; all-zero rows stay zero.

    Args:
        adjacency: A valid ``(N, N)`` adjacency, possibly asymmetric.

    Returns:
        ``(P_f, P_b)``, each a ``(N, N)`` float32 array.
    """
    a = validate_adjacency(adjacency)
    return transition_matrix(a), transition_matrix(a.T)


def default_adjacency(num_sectors: int) -> np.ndarray:
    """The adjacency of a data set without a map: ``(1 - I) / (N - 1)``; ``[[1]]`` for one sector.

    Every sector is equally linked to every other, so the graph layers still learn from all.

    Returns:
        ``(N, N)`` float32.
    """
    if num_sectors == 1:
        return np.ones((1, 1), dtype=np.float32)
    a = np.ones((num_sectors, num_sectors), dtype=np.float32) - np.eye(
        num_sectors, dtype=np.float32
    )
    return a / np.float32(num_sectors - 1)


def num_parameters(module: nn.Module) -> int:
    """The number of trainable (``requires_grad``) scalar parameters of a module.

    Args:
        module: Any ``torch.nn.Module``.

    Returns:
        The total element count of its parameters that require gradients.
    """
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def diffuse(support: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``P X`` along the node axis: ``out[:, :, i] = sum_j P[i, j] x[:, :, j]``.

    One matrix product ``(batch channels frames, nodes) @ P^T`` (``torch.tensordot``); the
    result is a ``(batch, channels, nodes, frames)`` view of a frames-major tensor, so that a
    chain ``P (P X)`` copies ``x`` only once (an ``einsum`` copies input and output every time;
    a broadcast ``torch.matmul`` runs ``batch * channels`` narrow products, slow for few
    frames).

    Args:
        support: ``(nodes, nodes)`` operator ``P``.
        x: ``(batch, channels, nodes, frames)``.

    Returns:
        ``(batch, channels, nodes, frames)``.
    """
    if support.layout == torch.sparse_csr:
        b, c, n, t = x.shape
        # Node-major rows, (nodes, batch channels frames): a free view when x is itself the
        # output of a sparse diffusion, so a chain P (P X) copies x only once here too.
        rows = x.permute(2, 0, 1, 3).reshape(n, b * c * t)
        out = torch.sparse.mm(support, rows)  # (nodes, batch channels frames)
        return out.reshape(n, b, c, t).permute(1, 2, 0, 3)
    return torch.tensordot(x, support, dims=([2], [1])).transpose(2, 3)


class SparseOperators:
    """The CSR form of fixed ``(N, N)`` operators, for :func:`diffuse`, kept per tensor.

    ``get(matrix)`` returns the CSR copy of ``matrix`` when it qualifies
    (:data:`SPARSE_MIN_NODES` nodes or more, at most :data:`SPARSE_MAX_DENSITY` non-zero), else
    ``matrix`` itself. The copy is remembered by the matrix's storage, device and version
    counter, so loading other weights into the buffer (``load_state_dict`` copies in place) or
    moving the model builds a new one instead of using a stale copy. Only for operators that
    need no gradient (fixed buffers, not learned supports).
    """

    def __init__(self) -> None:
        self._cache: dict[tuple[int, int, int, str], torch.Tensor] = {}

    def __deepcopy__(self, memo: dict[int, object]) -> SparseOperators:
        # The copies are derived (and CSR tensors cannot be deep-copied): a copied model
        # (e.g. the micro-batch probe's) builds its own from its own buffers.
        return SparseOperators()

    def __getstate__(self) -> dict[str, object]:
        return {"_cache": {}}

    def get(self, matrix: torch.Tensor) -> torch.Tensor:
        """The operator to pass to :func:`diffuse`: CSR when large and sparse, else ``matrix``."""
        n = matrix.shape[-1]
        if matrix.dim() != 2 or n < SPARSE_MIN_NODES or matrix.requires_grad:
            return matrix
        key = (
            matrix.untyped_storage().data_ptr(),
            int(matrix.storage_offset()),
            matrix._version,
            str(matrix.device),
        )
        cached = self._cache.get(key)
        if cached is None:
            dense = matrix.detach()
            nonzero = int(torch.count_nonzero(dense))
            if nonzero <= SPARSE_MAX_DENSITY * n * n:
                with warnings.catch_warnings():  # torch calls its CSR support "beta"
                    warnings.filterwarnings("ignore", "Sparse CSR tensor support is in beta")
                    cached = dense.to_sparse_csr()
            else:
                cached = dense
            if len(self._cache) > 16:  # stale versions of the same buffers
                self._cache.clear()
            self._cache[key] = cached
        return cached if cached.layout == torch.sparse_csr else matrix


class _DerivesFromBuffers(Protocol):
    def derive_from_buffers(self) -> None: ...

    def register_load_state_dict_post_hook(self, hook: Callable[..., None]) -> Any: ...


def derive_now_and_after_load(module: _DerivesFromBuffers) -> None:
    """Runs ``module.derive_from_buffers()`` now and again after every ``load_state_dict``.

    For state a model derives from its persistent buffers and does not save (the sparse
    patterns of a graph's edges, the end pairs of its hyperedges): the weights of another graph
    of the same sizes bring other buffers, and the derived state must follow them. The hook is
    a module-level function of the module it is called with, so a copy or a pickle of the model
    derives its own.
    """
    module.derive_from_buffers()
    module.register_load_state_dict_post_hook(_derive_again)


def _derive_again(module: nn.Module, incompatible: object) -> None:
    """The ``load_state_dict`` post-hook of :func:`derive_now_and_after_load`."""
    module.derive_from_buffers()  # type: ignore[operator]
