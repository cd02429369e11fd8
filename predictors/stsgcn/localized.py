"""STSGCN's graph convolutions on the localized graph, as sparse products (see
:mod:`predictors.stsgcn.model`).

The localized adjacency ``A~`` is ``(3N, 3N)``, but sparse: its diagonal ``N x N`` blocks are
the spatial graph with self-loops (~9 entries per row at 700 sectors), the blocks beside them
are diagonal (each node linked to itself at the neighbouring frame) and the corner blocks are
zero, about ``10 N`` entries per block row instead of ``3 N^2``. :class:`GraphPattern` keeps
its support once, and CSR structure for the bands of block rows a product needs (all three,
or the middle one alone); :class:`BoundGraph` holds one forward pass's values of the non-zero
entries (mask times normalised adjacency) as CSR matrices; :func:`graph_convolution` then
computes every window's ``act(A~ z W_w + b_w)``, where ``A~ z`` is one sparse product
(``torch.sparse.addmm``) of the window's ``(3N, batch * channels)`` matrix.

The gradient of the values (hence of the learnable mask) is the sampled product ``G z^T`` at
the non-zero entries only (``torch.sparse.sampled_addmm``): the same sums as the dense
``(3N, 3N)`` product, so outputs and gradients agree up to float round-off.

The windows are computed one at a time in reused scratch buffers (:class:`Workspace`), and
only the input is saved for the backward pass, which recomputes each window's ``A~ z`` and
``A~ z W_w + b_w``. The tensors are node-major, ``(windows, 3, nodes, batch, channels)`` (or
``(frames, nodes, batch, channels)`` for a layer's input, whose window ``w`` is frames
``w .. w + 2``), so that a window is one contiguous ``(3N, batch * channels)`` matrix for the
sparse products and ``(3N batch, channels)`` rows for the fully connected layer.
"""

from __future__ import annotations

import math
import threading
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
class _Band:
    """The rows of block rows ``lo .. hi - 1`` of the pattern, as CSR structure.

    Attributes:
        lo: First block row.
        hi: One past the last block row.
        start: First of the band's entries in the values vector (row-major, so contiguous).
        stop: One past its last entry.
        crow: CSR row pointers, ``((hi - lo) N + 1,)`` int32.
        col_index: CSR column indices, ``(nnz,)`` int32.
        crow_t: Row pointers of the transposed band, ``(S N + 1,)`` int32.
        col_index_t: Column indices of the transposed band, ``(nnz,)`` int32.
        perm_t: The band's values in the transposed band's order, ``(nnz,)`` int64.
    """

    lo: int
    hi: int
    start: int
    stop: int
    crow: torch.Tensor
    col_index: torch.Tensor
    crow_t: torch.Tensor
    col_index_t: torch.Tensor
    perm_t: torch.Tensor


def _csr(
    crow: torch.Tensor, col: torch.Tensor, values: torch.Tensor, shape: tuple[int, int]
) -> torch.Tensor:
    """A CSR matrix from trusted indices (no invariant checks, no beta warning)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta")
        return torch.sparse_csr_tensor(crow, col, values, shape, check_invariants=False)


def _runs(rows: tuple[int, ...]) -> list[tuple[int, int, int]]:
    """``rows`` as runs of consecutive block rows: ``(lo, hi, first output row)`` each."""
    runs: list[tuple[int, int, int]] = []
    for r, row in enumerate(rows):
        if runs and runs[-1][1] == row:
            lo, _, first = runs[-1]
            runs[-1] = (lo, row + 1, first)
        else:
            runs.append((row, row + 1, r))
    return runs


class GraphPattern:
    """The support of a ``(S N, S N)`` matrix (``S`` frames of ``N`` nodes) as sparse bands.

    The entries are kept row-major (:attr:`index`, flat positions); a band of block rows
    ``lo .. hi - 1`` (all ``S`` of them, or the middle one alone) is one CSR matrix
    ``((hi - lo) N, S N)``, built once per band. For the localized graph a block row holds the
    spatial graph of its frame and the identity links to the neighbouring frames, about
    ``10 N`` entries instead of ``S N^2``; any other support works the same way.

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
        self.num_nodes = num_nodes
        self.size = size
        self.steps = size // num_nodes
        self.device = support.device
        rows, cols = np.nonzero(support.detach().cpu().numpy())  # row-major
        self._rows, self._cols = rows, cols
        self._row_starts = np.searchsorted(rows, np.arange(size + 1))  # entries of each row
        self._bands: dict[tuple[int, int], _Band] = {}
        self.workspace = Workspace()
        self.index = self._tensor(rows * size + cols, torch.int64)

    def _tensor(self, a: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a)).to(self.device, dtype)

    def band(self, lo: int, hi: int) -> _Band:
        """The CSR structure of block rows ``lo .. hi - 1`` (cached)."""
        band = self._bands.get((lo, hi))
        if band is None:
            n = self.num_nodes
            start, stop = int(self._row_starts[lo * n]), int(self._row_starts[hi * n])
            rows = self._rows[start:stop] - lo * n
            cols = self._cols[start:stop]
            order = np.lexsort((rows, cols))  # by column, then row: the transpose
            pointers = np.cumsum(np.bincount(rows, minlength=(hi - lo) * n))
            pointers_t = np.cumsum(np.bincount(cols, minlength=self.size))
            band = _Band(
                lo,
                hi,
                start,
                stop,
                crow=self._tensor(np.r_[0, pointers], torch.int32),
                col_index=self._tensor(cols, torch.int32),
                crow_t=self._tensor(np.r_[0, pointers_t], torch.int32),
                col_index_t=self._tensor(rows[order], torch.int32),
                perm_t=self._tensor(order, torch.int64),
            )
            self._bands[lo, hi] = band
        return band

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
    """A :class:`GraphPattern` with values: its CSR bands for one forward pass (built lazily).

    Args:
        pattern: The support.
        values: ``(nnz,)`` values of the non-zero entries, row-major (may need a gradient).
    """

    def __init__(self, pattern: GraphPattern, values: torch.Tensor) -> None:
        self.pattern = pattern
        self.values = values
        self.data = values.detach()
        self._csr: dict[tuple[int, int], tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}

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

    def csr(self, lo: int, hi: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Block rows ``lo .. hi - 1``: the band, its transpose and its support (zeros).

        Returns:
            ``((hi - lo) N, S N)`` CSR, ``(S N, (hi - lo) N)`` CSR and ``((hi - lo) N, S N)``
            CSR of zeros (the pattern of :func:`torch.sparse.sampled_addmm`).
        """
        out = self._csr.get((lo, hi))
        if out is None:
            band = self.pattern.band(lo, hi)
            shape = ((hi - lo) * self.pattern.num_nodes, self.pattern.size)
            own = self.data[band.start : band.stop]
            out = (
                _csr(band.crow, band.col_index, own, shape),
                _csr(band.crow_t, band.col_index_t, own[band.perm_t], (shape[1], shape[0])),
                _csr(band.crow, band.col_index, torch.zeros_like(own), shape),
            )
            self._csr[lo, hi] = out
        return out


class Workspace:
    """Scratch buffers reused by the window loops of :func:`graph_convolution`.

    Only one window's intermediates live here, and only within one forward or backward call
    (nothing in them is saved for the backward pass), so one workspace serves every layer of
    a model. Reusing them spares the allocation of fresh pages for every layer's intermediates.
    The buffers are per thread, so that a model called from several threads at once (a thread
    pool serving forecasts, say) never has two calls write into the same buffer. Copies of a
    model start with an empty one.
    """

    def __init__(self) -> None:
        self._local = threading.local()

    def __deepcopy__(self, memo: dict[int, Any]) -> Workspace:
        return Workspace()

    def __getstate__(self) -> dict[str, Any]:
        return {}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._local = threading.local()

    @property
    def _buffers(self) -> dict[str, torch.Tensor]:
        """This thread's buffers."""
        buffers: dict[str, torch.Tensor] | None = getattr(self._local, "buffers", None)
        if buffers is None:
            buffers = self._local.buffers = {}
        return buffers

    def get(self, name: str, shape: tuple[int, ...], like: torch.Tensor) -> torch.Tensor:
        """A buffer ``name`` of ``shape`` (uninitialised) with the dtype and device of ``like``."""
        buffers = self._buffers
        numel = math.prod(shape)
        buffer = buffers.get(name)
        if (
            buffer is None
            or buffer.numel() < numel
            or buffer.dtype != like.dtype
            or buffer.device != like.device
        ):
            buffer = torch.empty(numel, dtype=like.dtype, device=like.device)
            buffers[name] = buffer
        return buffer[:numel].view(shape)


def _window(z: torch.Tensor, w: int, steps: int, frames: bool) -> torch.Tensor:
    """Window ``w`` of ``z`` as one ``(S N, batch * channels)`` matrix (a view).

    Frames ``(frames, N, batch, c)``: the window is frames ``w .. w + S - 1``; windows
    ``(windows, S, N, batch, c)``: it is ``z[w]``.
    """
    k = z.shape[-2] * z.shape[-1]
    return (z[w : w + steps] if frames else z[w]).view(-1, k)


def _product(
    graph: BoundGraph, src: torch.Tensor, rows: tuple[int, ...], out: torch.Tensor
) -> None:
    """``out = A~[rows] src`` for one window (no autograd).

    Args:
        graph: ``A~``.
        src: The window, ``(S N, K)``.
        rows: Output block rows.
        out: ``(len(rows) N, K)``, overwritten.
    """
    n = graph.pattern.num_nodes
    for lo, hi, first in _runs(rows):
        band = graph.csr(lo, hi)[0]
        dst = out[first * n : (first + hi - lo) * n]
        # beta 0: dst is not read (torch.mm(out=) would zero it, then copy it).
        torch.addmm(dst, band, src, beta=0.0, out=dst)


def _product_backward(
    graph: BoundGraph,
    rows: tuple[int, ...],
    grad: torch.Tensor,
    src: torch.Tensor,
    grad_src: torch.Tensor | None,
    fresh: bool,
    grad_values: torch.Tensor | None,
) -> None:
    """The gradients of :func:`_product` for one window (no autograd).

    Args:
        graph: ``A~``.
        rows: Output block rows of the forward call.
        grad: ``(len(rows) N, K)`` gradient of its output.
        src: The window, ``(S N, K)``.
        grad_src: Its gradient ``(S N, K)``, written when ``fresh`` else added to (None: not
            needed).
        fresh: Whether ``grad_src`` is still unwritten.
        grad_values: ``(nnz,)`` gradient of ``A~``'s entries, added to (None: not needed).
    """
    n = graph.pattern.num_nodes
    for lo, hi, first in _runs(rows):
        _, transposed, support = graph.csr(lo, hi)
        g = grad[first * n : (first + hi - lo) * n]  # (band rows, K)
        if grad_src is not None:  # d src += A~[band]^T g
            torch.addmm(grad_src, transposed, g, beta=0.0 if fresh else 1.0, out=grad_src)
            fresh = False
        if grad_values is not None:  # (g src^T) at the band's entries only
            band = graph.pattern.band(lo, hi)
            sampled = torch.sparse.sampled_addmm(support, g, src.mT, beta=0.0)
            grad_values[band.start : band.stop] += sampled.values()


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
        y = workspace.get("y", (len(rows) * n, b * c), z)  # A~ z of one window
        pre = workspace.get("pre", (len(rows) * n * b, width), z)  # A~ z W + b
        gate = workspace.get("gate", (len(rows) * n * b, c_out), z) if glu else pre
        out = z.new_empty(count, len(rows), n, b, c_out)
        middle = z.new_empty(count if crop is not None else 0, n, b, c_out)
        for w in range(count):
            g = w if weight.shape[0] > 1 else 0
            _product(graph, _window(z, w, steps, frames), rows, y)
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
        grad_z = None
        if need_z:  # overlapping windows of frames add up; each window's blocks are written
            grad_z = torch.zeros_like(z) if frames else torch.empty_like(z)
        grad_weight = torch.zeros_like(weight) if need_weight else None
        grad_bias = torch.zeros_like(bias) if need_bias else None
        if grad is not None:
            grad = grad.contiguous()  # (windows, rows, N, batch, c_out)
        if crop is None:
            grad_middle = None
        workspace = graph.pattern.workspace
        y = workspace.get("y", (len(rows) * n, b * c), z)
        pre = workspace.get("pre", (len(rows) * n * b, width), z)
        grad_pre = workspace.get("grad_pre", (len(rows) * n * b, width), z)
        grad_y = workspace.get("grad_y", (len(rows) * n, b * c), z)
        combined = workspace.get("grad_out", (len(rows), n, b, c_out), z)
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
            src = _window(z, w, steps, frames)  # (S N, batch c)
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
            grad_src = None if grad_z is None else _window(grad_z, w, steps, frames)
            _product_backward(graph, rows, grad_y, src, grad_src, not frames, grad_values)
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
