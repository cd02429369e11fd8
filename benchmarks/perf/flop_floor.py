"""The arithmetic floor of a training epoch: its matrix products and convolutions at peak speed.

A model's seconds per epoch can only be brought down so far by removing overheads (copies,
Python loops, operators rebuilt every batch): the multiply-adds of its matrix products and
convolutions remain. :class:`ProductFlopCounter` counts the products a step runs (2 FLOPs per
multiply-add; a sparse tensor by its non-zeros), :func:`step_flops` counts one training step
(forward, loss and backward) or one forecast, and :func:`gemm_peak_gflops` measures what this
core reaches on a large square single-precision product. Their quotient is the **floor of the
code**: its products alone cannot run faster on this core.

It is a lower bound for the code as written: element-wise work (activations, normalisation,
dropout, softmax) is not counted, and the tall, thin products these models run reach below the
square product's speed (57-85 GFLOP/s against about 87 on the 700-sector shapes). It is not a
lower bound for the maths: the counter sees what runs, so a sparse matrix stored dense counts its
zeros (STGCN's Chebyshev polynomials, TDTGCN's two-hop relation graph), so do the padding taps of
a padded convolution, and a backward pass that recomputes forward products to save memory
(STSGCN's graph convolution) counts them twice.
"""

from __future__ import annotations

import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import torch
from torch.utils._python_dispatch import TorchDispatchMode

__all__ = ["ProductFlopCounter", "gemm_peak_gflops", "step_flops"]

_aten = torch.ops.aten
_SPARSE_LAYOUTS = (torch.sparse_coo, torch.sparse_csr, torch.sparse_csc, torch.sparse_bsr)
_PRODUCTS = {
    _aten.mm: (0, 1),
    _aten.addmm: (1, 2),
    _aten.bmm: (0, 1),
    _aten.baddbmm: (1, 2),
    _aten.mv: (0, 1),
    _aten.addmv: (1, 2),
    _aten._sparse_addmm: (1, 2),  # torch.sparse.mm's product
}


def _nnz(tensor: torch.Tensor) -> int | None:
    """The non-zeros of a sparse tensor, ``None`` for a dense one."""
    return int(tensor._nnz()) if tensor.layout in _SPARSE_LAYOUTS else None


def _product_flops(a: torch.Tensor, b: torch.Tensor) -> int:
    """FLOPs of ``a @ b`` for a matrix, a batch of matrices or a matrix-vector product."""
    sparse_a, sparse_b = _nnz(a), _nnz(b)
    columns = b.shape[-1] if b.dim() > 1 else 1
    if sparse_a is not None:
        return 2 * sparse_a * columns
    if sparse_b is not None:
        return 2 * sparse_b * a.shape[-2]
    batch = a.shape[0] if a.dim() == 3 else 1
    return 2 * batch * a.shape[-2] * a.shape[-1] * columns


def _conv_flops(
    x_shape: torch.Size, w_shape: torch.Size, out_shape: torch.Size, transposed: bool
) -> int:
    """FLOPs of a (grouped) convolution: 2 per multiply-add.

    A convolution sums ``c_in / groups * kernel`` products into every output element (weight
    ``(c_out, c_in / groups, *kernel)``); a transposed one spreads every input element over
    ``c_out / groups * kernel`` outputs (weight ``(c_in, c_out / groups, *kernel)``).
    """
    taps = w_shape[1] * int(torch.Size(w_shape[2:]).numel())
    elements = x_shape.numel() if transposed else out_shape.numel()
    return 2 * int(elements) * taps


class ProductFlopCounter(TorchDispatchMode):
    """Counts the FLOPs of matrix products and convolutions run inside it (forward and backward).

    Dense products count ``2 m k n``, sparse ones ``2 nnz n``, sampled products (the gradient
    of a sparse matrix's values) ``2 nnz k``, convolutions ``2`` per multiply-add of every
    output element, and a convolution's backward the same for each gradient it computes (input,
    weight). Nothing else is counted.

    Attributes:
        flops: FLOPs counted so far, per aten operator name.
    """

    def __init__(self) -> None:
        super().__init__()
        self.flops: dict[str, int] = defaultdict(int)

    @property
    def total(self) -> int:
        """All FLOPs counted so far."""
        return sum(self.flops.values())

    def __torch_dispatch__(
        self,
        func: Any,
        types: Any,
        args: tuple[Any, ...] = (),
        kwargs: dict[str, Any] | None = None,
    ) -> Any:
        out = func(*args, **(kwargs or {}))
        packet = func.overloadpacket
        name = str(packet)
        if packet in _PRODUCTS:
            first, second = _PRODUCTS[packet]
            self.flops[name] += _product_flops(args[first], args[second])
        elif packet is _aten.sparse_sampled_addmm:
            sparse = _nnz(args[0])
            self.flops[name] += 2 * (sparse or 0) * args[1].shape[-1]
        elif packet is _aten.convolution:
            transposed = bool(args[6])
            self.flops[name] += _conv_flops(args[0].shape, args[1].shape, out.shape, transposed)
        elif packet is _aten.convolution_backward:
            grad_out, x, weight, transposed, mask = args[0], args[1], args[2], args[7], args[10]
            per_gradient = _conv_flops(x.shape, weight.shape, grad_out.shape, bool(transposed))
            self.flops[name] += per_gradient * (int(mask[0]) + int(mask[1]))
        return out


def step_flops(step: Callable[[], object]) -> int:
    """FLOPs of the products and convolutions that one call of ``step`` runs."""
    with ProductFlopCounter() as counter:
        step()
    return counter.total


def gemm_peak_gflops(size: int = 2048, repeats: int = 5) -> float:
    """GFLOP/s of a ``size`` x ``size`` float32 product on the current torch threads.

    The median of ``repeats`` timed products (process CPU time, after one warm-up), so that
    other tenants of a shared machine disturb it little.
    """
    generator = torch.Generator().manual_seed(0)
    a = torch.randn(size, size, generator=generator)
    b = torch.randn(size, size, generator=generator)
    a @ b
    seconds = []
    for _ in range(repeats):
        start = time.process_time()
        a @ b
        seconds.append(time.process_time() - start)
    return 2.0 * size**3 / max(statistics.median(seconds), 1e-9) / 1e9
