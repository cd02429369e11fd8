"""STSGCN's graph convolutions on the localized graph, block by block (see
:mod:`predictors.stsgcn.model`).

The localized adjacency ``A~`` is ``(3N, 3N)``, but only its ``3 x 3`` blocks of ``N x N``
carry the structure: the diagonal blocks are the (sparse) spatial graph with self-loops, the
blocks beside them are diagonal (each node linked to itself at the neighbouring frame) and the
corner blocks are zero. :class:`GraphPattern` splits the support of ``A~`` that way once;
:class:`BoundGraph` holds one forward pass's values of its non-zero entries (mask times
normalised adjacency) as CSR matrices; :func:`graph_convolution` then computes every
window's ``act(A~ z W_w + b_w)``, where::

    (A~ z)_k = sum_l A~_kl z_l          z_l: the window's frame l, (N, batch * channels)

with one sparse ``(N, N)`` product per diagonal block and window (``torch.sparse.addmm``,
about ``9 N`` non-zero entries instead of ``N^2``) and an element-wise product per diagonal
block. The gradient of the values (hence of the learnable mask) is the sampled product
``G_k z_l^T`` at the non-zero entries only (``torch.sparse.sampled_addmm``): the same sums as
the dense ``(3N, 3N)`` product, so outputs and gradients agree up to float round-off.

The windows are computed one at a time in reused scratch buffers (:class:`Workspace`), and
only the input is saved for the backward pass, which recomputes each window's ``A~ z`` and
``A~ z W_w + b_w``. The tensors are node-major, ``(windows, blocks, nodes, batch, channels)``,
so that a window's block is one contiguous ``(N, batch * channels)`` matrix for the sparse
products and ``(N batch, channels)`` rows for the fully connected layer.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.autograd.function import once_differentiable

__all__ = [
    "BoundGraph",
    "GraphPattern",
    "Workspace",
    "graph_convolution",
]


@dataclass(frozen=True)
class _Block:
    """One non-zero ``(N, N)`` block ``(row, col)`` of the pattern.

    Attributes:
        row: Output block ``k`` (frame of the window the rows belong to).
        col: Input block ``l``.
        start: First of the block's entries in the values vector.
        stop: One past its last entry.
        sparse: CSR block (else the full diagonal, one value per node, in node order).
        crow: CSR row pointers (sparse blocks), ``(N + 1,)`` int32.
        col_index: CSR column indices, ``(nnz,)`` int32.
        crow_t: Row pointers of the transposed block, ``(N + 1,)`` int32.
        col_index_t: Column indices of the transposed block, ``(nnz,)`` int32.
        perm_t: The block's values in the transposed block's order, ``(nnz,)`` int64.
    """

    row: int
    col: int
    start: int
    stop: int
    sparse: bool
    crow: torch.Tensor | None = None
    col_index: torch.Tensor | None = None
    crow_t: torch.Tensor | None = None
    col_index_t: torch.Tensor | None = None
    perm_t: torch.Tensor | None = None


def _csr(crow: torch.Tensor, col: torch.Tensor, values: torch.Tensor, n: int) -> torch.Tensor:
    """An ``(n, n)`` CSR matrix from trusted indices (no invariant checks, no beta warning)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta")
        return torch.sparse_csr_tensor(crow, col, values, (n, n), check_invariants=False)


class GraphPattern:
    """The support of a ``(S N, S N)`` matrix split into its ``S x S`` blocks of ``N x N``.

    A block is left out when it is zero, kept as a vector when its support is exactly the
    diagonal (the identity links between frames) and as CSR otherwise (any pattern).

    Args:
        support: ``(S N, S N)`` boolean support.
        num_nodes: ``N``.

    Raises:
        ValueError: If the support is not square or not a multiple of ``N``.
    """

    def __init__(self, support: torch.Tensor, num_nodes: int) -> None:
        size = support.shape[0]
        if support.dim() != 2 or support.shape[1] != size or size % num_nodes:
            raise ValueError(
                f"support must be (S N, S N) with N = {num_nodes}, got {tuple(support.shape)}"
            )
        n = num_nodes
        self.num_nodes = n
        self.steps = size // n
        self.device = support.device
        mask = support.detach().cpu().numpy().astype(bool)
        eye = np.eye(n, dtype=bool)
        blocks: list[_Block] = []
        flat: list[np.ndarray] = []
        start = 0

        def tensor(a: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
            return torch.from_numpy(np.ascontiguousarray(a)).to(self.device, dtype)

        # The CSR blocks first: each output (and, in the backward pass, each input) block is
        # then written by its sparse product and added to by the diagonal ones.
        pairs = [(k, j) for k in range(self.steps) for j in range(self.steps)]
        subs = {(k, j): mask[k * n : (k + 1) * n, j * n : (j + 1) * n] for k, j in pairs}
        diagonal = {pair: np.array_equal(sub, eye) for pair, sub in subs.items()}
        for k, j in sorted((pair for pair in pairs if subs[pair].any()), key=lambda p: diagonal[p]):
            sub = subs[k, j]
            if diagonal[k, j]:
                rows = cols = np.arange(n)
                blocks.append(_Block(k, j, start, start + n, sparse=False))
            else:
                rows, cols = np.nonzero(sub)  # row-major: the CSR order
                order = np.lexsort((rows, cols))  # by column, then row: the transpose
                blocks.append(
                    _Block(
                        k,
                        j,
                        start,
                        start + len(rows),
                        sparse=True,
                        crow=tensor(np.r_[0, np.cumsum(sub.sum(1))], torch.int32),
                        col_index=tensor(cols, torch.int32),
                        crow_t=tensor(np.r_[0, np.cumsum(sub.sum(0))], torch.int32),
                        col_index_t=tensor(rows[order], torch.int32),
                        perm_t=tensor(order, torch.int64),
                    )
                )
            flat.append((k * n + rows) * size + j * n + cols)
            start += len(rows)
        self.blocks = tuple(blocks)
        self.workspace = Workspace()
        self.index = tensor(np.concatenate(flat) if flat else np.zeros(0, np.int64), torch.int64)

    def bind(self, values: torch.Tensor) -> BoundGraph:
        """This pattern with one forward pass's values.

        Args:
            values: ``(nnz,)`` the matrix's entries at :attr:`index` (flat positions).

        Returns:
            The bound graph.
        """
        return BoundGraph(self, values)

    def bind_dense(self, matrix: torch.Tensor) -> BoundGraph:
        """This pattern with the entries of a dense ``(S N, S N)`` matrix (differentiable).

        Args:
            matrix: ``(S N, S N)``; entries off the pattern are ignored.

        Returns:
            The bound graph.
        """
        return self.bind(matrix.reshape(-1)[self.index])


class BoundGraph:
    """A :class:`GraphPattern` with values: the CSR blocks of one forward pass.

    Args:
        pattern: The blocks.
        values: ``(nnz,)`` values of the non-zero entries, block by block (may need a gradient).
    """

    def __init__(self, pattern: GraphPattern, values: torch.Tensor) -> None:
        self.pattern = pattern
        self.values = values
        n = pattern.num_nodes
        self.data = data = values.detach()
        self.csr: dict[int, torch.Tensor] = {}
        self.csr_t: dict[int, torch.Tensor] = {}
        self.support: dict[int, torch.Tensor] = {}
        for i, block in enumerate(pattern.blocks):
            if not block.sparse:
                continue
            assert block.crow is not None and block.col_index is not None
            assert block.crow_t is not None and block.col_index_t is not None
            assert block.perm_t is not None
            own = data[block.start : block.stop]
            self.csr[i] = _csr(block.crow, block.col_index, own, n)
            self.csr_t[i] = _csr(block.crow_t, block.col_index_t, own[block.perm_t], n)
            self.support[i] = _csr(block.crow, block.col_index, torch.zeros_like(own), n)

    @classmethod
    def from_dense(cls, matrix: torch.Tensor, num_nodes: int) -> BoundGraph:
        """A bound graph of any dense ``(S N, S N)`` matrix, on its non-zero entries.

        Args:
            matrix: ``(S N, S N)``.
            num_nodes: ``N``.

        Returns:
            The bound graph; gradients flow to ``matrix``'s non-zero entries.
        """
        return GraphPattern(matrix.detach() != 0, num_nodes).bind_dense(matrix)


class Workspace:
    """Scratch buffers reused by the window loops of :func:`graph_convolution`.

    Only one window's intermediates live here, and only within one forward or backward call
    (nothing in them is saved for the backward pass), so one workspace serves every layer of
    a model as long as the calls run one at a time. Reusing them spares the allocation of
    fresh pages for every layer's intermediates. Copies of a model start with an empty one.
    """

    def __init__(self) -> None:
        self._buffers: dict[str, torch.Tensor] = {}

    def __deepcopy__(self, memo: dict[int, Any]) -> Workspace:
        return Workspace()

    def __getstate__(self) -> dict[str, Any]:
        return {"_buffers": {}}

    def get(self, name: str, shape: tuple[int, ...], like: torch.Tensor) -> torch.Tensor:
        """A buffer ``name`` of ``shape`` (uninitialised) with the dtype and device of ``like``."""
        numel = math.prod(shape)
        buffer = self._buffers.get(name)
        if (
            buffer is None
            or buffer.numel() < numel
            or buffer.dtype != like.dtype
            or buffer.device != like.device
        ):
            buffer = torch.empty(numel, dtype=like.dtype, device=like.device)
            self._buffers[name] = buffer
        return buffer[:numel].view(shape)


def _window_blocks(z: torch.Tensor, w: int, steps: int, frames: bool) -> list[torch.Tensor]:
    """Window ``w``'s blocks of ``z``, each ``(N, batch * channels)`` (a view)."""
    n = z.shape[-3]
    if frames:  # (frames, N, batch, c): block k is frame w + k
        return [z[w + k].view(n, -1) for k in range(steps)]
    return [z[w, k].view(n, -1) for k in range(steps)]  # (windows, S, N, batch, c)


def _product(
    graph: BoundGraph, src: list[torch.Tensor], rows: tuple[int, ...], out: torch.Tensor
) -> None:
    """``out[r] = sum_l A~_{rows[r], l} src[l]`` for one window (no autograd).

    Args:
        graph: ``A~``.
        src: The window's blocks, ``(N, K)`` each.
        rows: Output blocks.
        out: ``(len(rows), N, K)``, overwritten.
    """
    started = [False] * len(rows)
    for i, block in enumerate(graph.pattern.blocks):
        if block.row not in rows:
            continue
        r = rows.index(block.row)
        dst = out[r]  # (N, K)
        if block.sparse:
            if started[r]:
                torch.addmm(dst, graph.csr[i], src[block.col], out=dst)
            else:  # beta 0: dst is not read (torch.mm(out=) would zero it, then copy it)
                torch.addmm(dst, graph.csr[i], src[block.col], beta=0.0, out=dst)
        else:
            diagonal = graph.data[block.start : block.stop, None]  # (N, 1)
            if started[r]:
                dst.addcmul_(src[block.col], diagonal)
            else:
                torch.mul(src[block.col], diagonal, out=dst)
        started[r] = True
    for r, done in enumerate(started):
        if not done:
            out[r].zero_()


def _product_backward(
    graph: BoundGraph,
    rows: tuple[int, ...],
    grad: torch.Tensor,
    src: list[torch.Tensor],
    grad_src: list[torch.Tensor] | None,
    fresh: list[bool],
    grad_values: torch.Tensor | None,
    scratch: torch.Tensor,
) -> None:
    """The gradients of :func:`_product` for one window (no autograd).

    Args:
        graph: ``A~``.
        rows: Output blocks of the forward call.
        grad: ``(len(rows), N, K)`` gradient of its output.
        src: The window's input blocks, ``(N, K)`` each.
        grad_src: Their gradients, ``(N, K)`` each, accumulated into (None: not needed).
        fresh: Per input block, whether its gradient is still unwritten (it is then written,
            not added to); updated.
        grad_values: ``(nnz,)`` gradient of ``A~``'s entries, accumulated into (None: not
            needed).
        scratch: ``(N, K)`` scratch space.
    """
    for i, block in enumerate(graph.pattern.blocks):
        if block.row not in rows:
            continue
        g = grad[rows.index(block.row)]  # (N, K)
        col = block.col
        entries = slice(block.start, block.stop)
        if block.sparse:
            if grad_src is not None:  # d src_l += A~_kl^T g_k
                if fresh[col]:
                    torch.addmm(grad_src[col], graph.csr_t[i], g, beta=0.0, out=grad_src[col])
                else:
                    torch.addmm(grad_src[col], graph.csr_t[i], g, out=grad_src[col])
            if grad_values is not None:  # (g_k src_l^T) at the block's entries only
                sampled = torch.sparse.sampled_addmm(graph.support[i], g, src[col].mT, beta=0.0)
                grad_values[entries] += sampled.values()
        else:
            diagonal = graph.data[entries, None]  # (N, 1)
            if grad_src is not None:
                if fresh[col]:
                    torch.mul(g, diagonal, out=grad_src[col])
                else:
                    grad_src[col].addcmul_(g, diagonal)
            if grad_values is not None:
                torch.mul(g, src[col], out=scratch)
                grad_values[entries] += scratch.sum(dim=-1)
        fresh[col] = False


class _GraphConvolution(torch.autograd.Function):
    """``act(A~ z W + b)`` of every window, one window at a time, and a copy of its middle block.

    Only the input is saved: the backward pass recomputes each window's ``A~ z`` and
    ``A~ z W + b`` (the same operations on the same operands, so the same numbers) instead of
    keeping them, which takes three of the four ``(windows, 3N, batch, channels)``-sized
    tensors per graph convolution out of the activation memory. The middle block (the
    STSGCM's crop) is a second output, so that its gradient is added here to that block's
    rows instead of being spread by autograd over a zero tensor of the full output's size.
    """

    @staticmethod
    def forward(
        ctx: Any,
        values: torch.Tensor,
        z: torch.Tensor,
        weight: torch.Tensor,
        bias: torch.Tensor,
        graph: BoundGraph,
        frames: bool,
        rows: tuple[int, ...],
        glu: bool,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        ctx.set_materialize_grads(False)
        steps = graph.pattern.steps
        count = z.shape[0] - steps + 1 if frames else z.shape[0]
        n, b, c = z.shape[-3:]
        width = weight.shape[-1]
        c_out = width // 2 if glu else width
        crop = rows.index(1) if len(rows) > 1 and 1 in rows else None
        workspace = graph.pattern.workspace
        y = workspace.get("y", (len(rows), n, b * c), z)  # A~ z of one window
        pre = workspace.get("pre", (len(rows) * n * b, width), z)  # A~ z W + b
        gate = workspace.get("gate", (len(rows) * n * b, c_out), z) if glu else pre
        out = z.new_empty(count, len(rows), n, b, c_out)
        middle = z.new_empty(count if crop is not None else 0, n, b, c_out)
        for w in range(count):
            g = w if weight.shape[0] > 1 else 0
            _product(graph, _window_blocks(z, w, steps, frames), rows, y)
            torch.addmm(bias[g], y.view(-1, c), weight[g], out=pre)
            if glu:  # (A~zW1 + b1) * sigmoid(A~zW2 + b2), as nn.functional.glu computes it
                torch.sigmoid(pre[:, c_out:], out=gate)
                torch.mul(pre[:, :c_out], gate, out=out[w].view(-1, c_out))
            else:
                torch.clamp(pre, min=0.0, out=out[w].view(-1, c_out))
            if crop is not None:
                middle[w].copy_(out[w, crop])
        ctx.save_for_backward(values, z, weight, bias)
        ctx.graph, ctx.frames, ctx.rows, ctx.glu, ctx.crop = graph, frames, rows, glu, crop
        if crop is None:
            ctx.mark_non_differentiable(middle)
        return out, middle

    @staticmethod
    @once_differentiable
    def backward(
        ctx: Any, grad: torch.Tensor | None, grad_middle: torch.Tensor | None
    ) -> tuple[torch.Tensor | None, ...]:
        values, z, weight, bias = ctx.saved_tensors
        graph: BoundGraph = ctx.graph
        rows: tuple[int, ...] = ctx.rows
        frames: bool = ctx.frames
        crop: int | None = ctx.crop
        steps = graph.pattern.steps
        count = z.shape[0] - steps + 1 if frames else z.shape[0]
        n, b, c = z.shape[-3:]
        width = weight.shape[-1]
        c_out = width // 2 if ctx.glu else width
        need_values, need_z, need_weight, need_bias = ctx.needs_input_grad[:4]
        grad_values = torch.zeros_like(values) if need_values else None
        grad_z = torch.empty_like(z) if need_z else None  # every block is written, then added to
        grad_weight = torch.zeros_like(weight) if need_weight else None
        grad_bias = torch.zeros_like(bias) if need_bias else None
        if grad is not None:
            grad = grad.contiguous()  # (windows, rows, N, batch, c_out)
        if crop is None:
            grad_middle = None
        workspace = graph.pattern.workspace
        y = workspace.get("y", (len(rows), n, b * c), z)
        pre = workspace.get("pre", (len(rows) * n * b, width), z)
        grad_pre = workspace.get("grad_pre", (len(rows) * n * b, width), z)
        grad_y = workspace.get("grad_y", (len(rows), n, b * c), z)
        scratch = workspace.get("scratch", (n, b * c), z)
        combined = workspace.get("grad_out", (len(rows), n, b, c_out), z)
        written: set[tuple[int, int]] = set()  # the blocks of grad_z written so far
        for w in range(count):
            g = w if weight.shape[0] > 1 else 0
            if grad is not None and grad_middle is None:
                grad_out = grad[w]  # (rows, N, batch, c_out)
            else:  # the gradient of the output plus that of the middle block's copy
                if grad is None:
                    combined.zero_()
                else:
                    combined.copy_(grad[w])
                if grad_middle is not None:
                    combined[crop].add_(grad_middle[w])
                grad_out = combined
            src = _window_blocks(z, w, steps, frames)
            _product(graph, src, rows, y)  # recomputed, as in the forward pass
            torch.addmm(bias[g], y.view(-1, c), weight[g], out=pre)
            if ctx.glu:
                torch.ops.aten.glu_backward.grad_input(
                    grad_out.view(-1, c_out), pre, -1, grad_input=grad_pre
                )
            else:
                torch.ops.aten.threshold_backward.grad_input(
                    grad_out.view(-1, c_out), pre, 0, grad_input=grad_pre
                )
            if grad_weight is not None:
                torch.addmm(grad_weight[g], y.view(-1, c).T, grad_pre, out=grad_weight[g])
            if grad_bias is not None:
                grad_bias[g] += grad_pre.sum(dim=0)
            if grad_values is None and grad_z is None:
                continue
            torch.mm(grad_pre, weight[g].T, out=grad_y.view(-1, c))
            slots = [(w + k, 0) if frames else (w, k) for k in range(steps)]
            fresh = [slot not in written for slot in slots]
            grad_src = None if grad_z is None else _window_blocks(grad_z, w, steps, frames)
            _product_backward(graph, rows, grad_y, src, grad_src, fresh, grad_values, scratch)
            written.update(slot for slot, new in zip(slots, fresh, strict=True) if not new)
        if grad_z is not None:  # blocks no output depends on (none for the localized graph)
            for w in range(count):
                for k in range(steps):
                    if ((w + k, 0) if frames else (w, k)) not in written:
                        _window_blocks(grad_z, w, steps, frames)[k].zero_()
        return grad_values, grad_z, grad_weight, grad_bias, None, None, None, None


def graph_convolution(
    graph: BoundGraph,
    z: torch.Tensor,
    weight: torch.Tensor,
    bias: torch.Tensor,
    frames: bool,
    rows: tuple[int, ...],
    glu: bool,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """One graph convolution of an STSGCM on every window, ``act(A~ z W_w + b_w)``.

    Args:
        graph: ``A~`` (its pattern and this pass's values; their gradient is computed).
        z: Frames ``(frames, N, batch, c)`` (``frames=True``: window ``w``'s block ``l`` is
            frame ``w + l``) or windows ``(windows, S, N, batch, c)`` (block ``l`` of window
            ``w`` is ``z[w, l]``).
        weight: ``(groups, c, width)``, one matrix per window (or one shared, ``groups = 1``).
        bias: ``(groups, width)``.
        frames: Which of the two layouts ``z`` has.
        rows: Output blocks to compute, in order (``(0, 1, 2)``, or ``(1,)`` for the middle).
        glu: GLU activation (``width = 2 c_out``), else ReLU (``width = c_out``).

    Returns:
        ``(windows, len(rows), N, batch, c_out)``, and its middle block (block 1, the
        STSGCM's crop) ``(windows, N, batch, c_out)`` (None when ``rows`` leaves it out).
    """
    out, middle = _GraphConvolution.apply(
        graph.values, z.contiguous(), weight, bias, graph, frames, rows, glu
    )
    if len(rows) == 1 and rows[0] == 1:
        return out, out.squeeze(1)  # the output is the middle block (a view: no copy)
    return out, (middle if 1 in rows else None)
