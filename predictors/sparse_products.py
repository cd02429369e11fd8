"""Sparse products along the node / edge axis of ``(batch, channels, V, frames)`` tensors.

Learned graph operators are often sparse: DDSTGCN's endpoint selectors ``H_src'``, ``H_dst'``
(one nonzero per edge), its hypergraph factors and edge-to-node fusion (the 1-2 nonzeros of the
incidence per edge) and dynamic supports ``P_f * S_f`` (the graph's edges); TDTGCN's hypergraph
operators (nonzero only between the ends of a hyperedge). As dense ``(E, N)`` or ``(N, N)``
matrix products they cost ``O(E N)`` or ``O(N^2)`` per channel and frame; here they cost
``O(nnz)``, with gradients for the values:

* :class:`SparseMatrix`: a matrix by its nonzeros in row-major order, with values shared by the
  batch ``(P,)`` or one set per sample ``(batch, P)`` (the same pattern);
* :class:`SparsePattern`: a fixed pattern, kept in non-persistent buffers (it adds no
  ``state_dict`` keys and moves with the module);
* :func:`matmul_nodes`: ``M X`` along the third axis of ``(batch, channels, V, frames)``, for a
  dense ``M`` (the former ``einsum``) or a :class:`SparseMatrix`.

The sparse product is one ``torch.sparse.mm`` of a COO matrix with the node-major features
``(V, batch channels frames)`` (block-diagonal ``(batch V, channels frames)`` for per-sample
values); its backward is the transposed product for the features and a sampled product
(``torch.sparse.sampled_addmm``: only the entries of the pattern) for the values, i.e. the
gradient of the dense product read at the nonzeros, which is what the dense form gives the
values there. The same sums as the dense products up to float round-off (tests compare them).
"""

from __future__ import annotations

import warnings
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

__all__ = ["SparseMatrix", "SparsePattern", "hstack", "matmul_nodes", "sparse_mm"]


class SparseMatrix(NamedTuple):
    """A ``shape`` matrix by its nonzeros, sorted by row then column, without duplicates.

    Attributes:
        rows: Row of every nonzero. # (P,) int64
        cols: Column of every nonzero. # (P,) int64
        values: The values, shared by the batch ``(P,)`` or one matrix per sample ``(batch, P)``.
        shape: ``(rows, columns)`` of one matrix.
        by_column: The permutation that sorts the nonzeros by column then row (the row-major
            order of the transpose). # (P,) int64
    """

    rows: torch.Tensor
    cols: torch.Tensor
    values: torch.Tensor
    shape: tuple[int, int]
    by_column: torch.Tensor

    @staticmethod
    def from_pairs(
        rows: torch.Tensor, cols: torch.Tensor, values: torch.Tensor, shape: tuple[int, int]
    ) -> SparseMatrix:
        """The matrix with ``values[..., p]`` at ``(rows[p], cols[p])``, pairs in any order."""
        order = torch.argsort(rows * shape[1] + cols)  # (P,) row-major
        rows, cols = rows[order], cols[order]
        by_column = torch.argsort(cols * shape[0] + rows)  # (P,)
        return SparseMatrix(rows, cols, values[..., order], shape, by_column)

    def to_dense(self) -> torch.Tensor:
        """The dense matrix, ``shape`` or ``(batch, *shape)`` for per-sample values."""
        out = self.values.new_zeros(*self.values.shape[:-1], *self.shape)
        out[..., self.rows, self.cols] = self.values
        return out


def hstack(left: SparseMatrix, right: SparseMatrix) -> SparseMatrix:
    """``[left right]``: two matrices with the same rows side by side, ``(R, C_l + C_r)``."""
    shape = (left.shape[0], left.shape[1] + right.shape[1])
    rows = torch.cat([left.rows, right.rows])
    cols = torch.cat([left.cols, right.cols + left.shape[1]])
    values = torch.cat([left.values, right.values], dim=-1)
    return SparseMatrix.from_pairs(rows, cols, values, shape)


class SparsePattern(nn.Module):
    """A fixed sparsity pattern, in non-persistent buffers (no ``state_dict`` keys).

    Args:
        rows: Row of every nonzero, any order, no duplicate ``(row, column)``.
        cols: Column of every nonzero.
        shape: ``(rows, columns)`` of the matrix.

    Attributes:
        rows, cols: The nonzeros sorted by row then column. # (P,) int64
        order: ``order[p]`` is the position in the given pairs of sorted nonzero ``p``, so
            values given per pair become ``values[..., order]``. # (P,) int64
        by_column: As :attr:`SparseMatrix.by_column`. # (P,) int64
    """

    rows: torch.Tensor
    cols: torch.Tensor
    order: torch.Tensor
    by_column: torch.Tensor

    def __init__(self, rows: npt.ArrayLike, cols: npt.ArrayLike, shape: tuple[int, int]) -> None:
        super().__init__()
        r = np.asarray(rows, dtype=np.int64).reshape(-1)
        c = np.asarray(cols, dtype=np.int64).reshape(-1)
        order = np.argsort(r * shape[1] + c, kind="stable")
        r, c = r[order], c[order]
        by_column = np.argsort(c * shape[0] + r, kind="stable")
        self.shape = (int(shape[0]), int(shape[1]))
        for name, array in (("rows", r), ("cols", c), ("order", order), ("by_column", by_column)):
            self.register_buffer(name, torch.from_numpy(array.astype(np.int64)), persistent=False)

    def matrix(self, values: torch.Tensor) -> SparseMatrix:
        """The matrix with these values, in the sorted order, ``(P,)`` or ``(batch, P)``."""
        return SparseMatrix(self.rows, self.cols, values, self.shape, self.by_column)

    def gather(self, dense: torch.Tensor) -> SparseMatrix:
        """The matrix with the entries of ``dense`` ``(..., *shape)`` at the pattern."""
        return self.matrix(dense[..., self.rows, self.cols])

    def extra_repr(self) -> str:
        """The shape and the number of nonzeros."""
        return f"shape={self.shape}, nnz={self.rows.numel()}"


def _coo(rows: torch.Tensor, cols: torch.Tensor, values: torch.Tensor, shape: Any) -> Any:
    """The coalesced COO tensor of sorted, unique ``(rows, cols)``."""
    return torch.sparse_coo_tensor(
        torch.stack([rows, cols]), values, shape, is_coalesced=True, check_invariants=False
    )


def _mm(sparse: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``sparse @ x`` into uninitialised memory: ``torch.sparse.mm`` zeroes its output twice,
    and on CPU zeroing fresh memory costs as much as the product itself.

    A matrix without a nonzero gives zeros: ``addmm`` then leaves its (uninitialised) input as
    it was, so the product would be whatever the memory held (NaN at times).
    """
    if sparse._nnz() == 0:
        return x.new_zeros(sparse.shape[0], x.shape[1])
    return torch.addmm(x.new_empty(sparse.shape[0], x.shape[1]), sparse, x, beta=0.0)


class _SparseMM(torch.autograd.Function):
    """``S X`` for ``S`` given by sorted unique nonzeros, differentiable in values and ``X``."""

    @staticmethod
    def forward(
        ctx: Any,
        values: torch.Tensor,
        x: torch.Tensor,
        rows: torch.Tensor,
        cols: torch.Tensor,
        by_column: torch.Tensor,
        shape: tuple[int, int],
    ) -> torch.Tensor:
        ctx.save_for_backward(values, x, rows, cols, by_column)
        ctx.shape = shape
        return _mm(_coo(rows, cols, values, shape), x)  # (R, W)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        values, x, rows, cols, by_column = ctx.saved_tensors
        grad_values = grad_x = None
        if ctx.needs_input_grad[0]:  # dL/dS at the nonzeros: (grad X^T)[rows, cols]
            counts = torch.bincount(rows, minlength=ctx.shape[0])
            crow = torch.cat([counts.new_zeros(1), counts.cumsum(0)])
            with warnings.catch_warnings():  # torch calls its CSR support "beta"
                warnings.filterwarnings("ignore", "Sparse CSR tensor support is in beta")
                mask = torch.sparse_csr_tensor(
                    crow, cols, torch.ones_like(values), ctx.shape, check_invariants=False
                )
                sampled = torch.sparse.sampled_addmm(mask, grad, x.T, beta=0.0)
            grad_values = sampled.values()  # (P,), row-major like ``values``
        if ctx.needs_input_grad[1]:  # S^T grad
            transpose = _coo(
                cols[by_column], rows[by_column], values[by_column], (ctx.shape[1], ctx.shape[0])
            )
            grad_x = _mm(transpose, grad.contiguous())  # (C, W)
        return grad_values, grad_x, None, None, None, None


def sparse_mm(matrix: SparseMatrix, x: torch.Tensor) -> torch.Tensor:
    """``S X`` for a matrix with shared values ``(P,)``; ``x`` ``(C, W)``. # (R, W)"""
    return _SparseMM.apply(
        matrix.values, x, matrix.rows, matrix.cols, matrix.by_column, matrix.shape
    )


def matmul_nodes(matrix: torch.Tensor | SparseMatrix, x: torch.Tensor) -> torch.Tensor:
    """``M X`` along the node (or edge) axis: ``out[b, c, i, t] = sum_j M[i, j] x[b, c, j, t]``.

    Args:
        matrix: ``(R, V)`` or per sample ``(batch, R, V)``: dense, or a :class:`SparseMatrix`
            with values ``(P,)`` or ``(batch, P)``.
        x: ``(batch, channels, V, frames)``.

    Returns:
        ``(batch, channels, R, frames)``; a sparse product returns a view of a node-major
        tensor, which the next sparse product reads without a copy.
    """
    if isinstance(matrix, torch.Tensor):
        if matrix.dim() == 2:
            return torch.einsum("ij,bcjt->bcit", matrix, x)
        return torch.einsum("bij,bcjt->bcit", matrix, x)
    b, c, v, t = x.shape
    r = matrix.shape[0]
    if matrix.values.dim() == 1:  # one matrix: (V, batch channels frames) rows
        rows = x.permute(2, 0, 1, 3).reshape(v, b * c * t)
        out = sparse_mm(matrix, rows)  # (R, batch channels frames)
        return out.view(r, b, c, t).permute(1, 2, 0, 3)
    # One matrix per sample: the block-diagonal (batch R, batch V) matrix, (batch V, c t) rows.
    p = matrix.rows.numel()
    blocks = torch.arange(b, device=x.device)[:, None]  # (batch, 1)
    block = SparseMatrix(
        (matrix.rows[None, :] + blocks * r).reshape(-1),
        (matrix.cols[None, :] + blocks * v).reshape(-1),
        matrix.values.reshape(-1),
        (b * r, b * v),
        (matrix.by_column[None, :] + blocks * p).reshape(-1),
    )
    out = sparse_mm(block, x.permute(0, 2, 1, 3).reshape(b * v, c * t))  # (batch R, c t)
    return out.view(b, r, c, t).permute(0, 2, 1, 3)
