"""Products of D2STGNN's graphs with many signals, the graphs' gradient formed once.

Every localized convolution of a forward pass (each layer's, and each auto-regressive
forecast step's, whose signal is a single frame: ``32`` columns) multiplies the same graphs
``P`` with a new signal ``X_u``. Plain autograd forms ``dL/dP`` as ``sum_u G_u X_u^T`` one
product at a time: one ``(N x c_u) @ (c_u x N)`` product per use, each writing (and adding)
an ``N x N`` matrix per graph, memory-bound for the narrow ones. Here the products are
custom autograd functions whose backward only computes ``dL/dX_u = P^T G_u`` and keeps
``(G_u, X_u)``; the graphs pass through an identity function (:func:`track`) whose backward,
which the autograd engine runs after every product's (they all consume its output), adds
``sum_u G_u X_u^T``: the narrow pairs side by side in products of ``_CHUNK_COLUMNS``
columns, the wide ones (``>= _WIDE_COLUMNS``) one by one into the same sum. The same
gradient up to float round-off (the sum's order), with one ``N x N`` write per chunk instead
of two per use.

Pairs recorded in one backward pass (graph task) are only ever used by that pass: a pass that
runs some products but not the identity (``torch.autograd.grad`` with respect to inputs
upstream of the signals only) leaves nothing for the next. Double backward is not supported
(``once_differentiable``).
"""

from __future__ import annotations

from typing import Any

import torch
from torch.autograd.function import once_differentiable

__all__ = ["GraphGradient", "product", "shared_product", "track"]

# Columns of the narrow (G_u, X_u) pairs gathered before they are multiplied out; pairs of at
# least _WIDE_COLUMNS are multiplied out at once (no copy).
_CHUNK_COLUMNS = 1024
_WIDE_COLUMNS = 256


def _task() -> int:
    """The id of the running backward pass (graph task)."""
    return int(torch._C._current_graph_task_id())


class GraphGradient:
    """The deferred ``sum_u G_u X_u^T`` of one set of graphs ``(G, N, N)``, for one pass.

    A pair is recorded in one of two layouts of the gradient: per graph (``r = G`` blocks of
    ``N`` rows) or per row of graphs sharing a signal (``r`` blocks of ``G / r`` stacked
    graphs); the narrow pairs of a layout are multiplied out together.
    """

    def __init__(self) -> None:
        self._task = -1
        self._pending: dict[tuple[int, int], tuple[list[torch.Tensor], list[torch.Tensor]]] = {}
        self._total: torch.Tensor | None = None  # (G, N, N)

    def add(self, grad: torch.Tensor, signal: torch.Tensor) -> None:
        """Records ``G X^T`` of one product, the gradient viewed ``(r, m, N)``.

        Args:
            grad: ``G``. # (r, m, c)
            signal: ``X``. # (r, N, c)
        """
        task = _task()
        if task != self._task:  # another pass's leftovers
            self._reset(task)
        if grad.shape[-1] >= _WIDE_COLUMNS:  # wide enough for one efficient product
            self._accumulate(grad, signal)
            return
        grads, signals = self._pending.setdefault((grad.shape[0], grad.shape[1]), ([], []))
        grads.append(grad)
        signals.append(signal)
        if sum(g.shape[-1] for g in grads) >= _CHUNK_COLUMNS:
            self._flush()

    def take(self) -> torch.Tensor | None:
        """``sum_u G_u X_u^T`` of this pass's products, ``(G, N, N)``, or None; then forgets."""
        total = None
        if self._task == _task():
            self._flush()
            total = self._total
        self._reset(-1)
        return total

    def _reset(self, task: int) -> None:
        self._task = task
        self._pending, self._total = {}, None

    def _flush(self) -> None:
        for grads, signals in self._pending.values():
            if grads:
                self._accumulate(torch.cat(grads, dim=-1), torch.cat(signals, dim=-1))
        self._pending = {}

    def _accumulate(self, grad: torch.Tensor, signal: torch.Tensor) -> None:
        """``total += G X^T``, ``G`` ``(r, m, c)``, ``X`` ``(r, N, c)``."""
        r, m, _ = grad.shape
        n = signal.shape[1]
        product = signal.transpose(1, 2)  # (r, c, N)
        if self._total is None:
            self._total = torch.bmm(grad, product).view(-1, n, n)
        else:
            total = self._total.view(r, m, n)
            self._total = torch.baddbmm(total, grad, product).view(-1, n, n)


class _Track(torch.autograd.Function):
    """Identity on the graphs; its backward adds the deferred gradient of their products."""

    @staticmethod
    def forward(ctx: Any, graphs: torch.Tensor, store: GraphGradient) -> torch.Tensor:
        ctx.store = store
        ctx.shape = graphs.shape
        ctx.set_materialize_grads(False)
        return graphs.view_as(graphs)

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad: torch.Tensor | None) -> tuple[torch.Tensor | None, None]:
        deferred = ctx.store.take()
        if deferred is None:
            return grad, None
        deferred = deferred.view(ctx.shape)
        return (deferred if grad is None else grad + deferred), None


def _flat(graphs: torch.Tensor, rows: int) -> torch.Tensor:
    """``(..., N, N)`` as ``(rows, (...) N / rows, N)``: the graphs of a row stacked."""
    n = graphs.shape[-1]
    return graphs.reshape(rows, -1, n)


class _Product(torch.autograd.Function):
    """``P_i X_i`` for every graph ``i``; the gradient for ``P`` goes to the store."""

    @staticmethod
    def forward(
        ctx: Any, graphs: torch.Tensor, signal: torch.Tensor, store: GraphGradient
    ) -> torch.Tensor:
        ctx.save_for_backward(graphs, signal)
        ctx.store = store
        return torch.bmm(_flat(graphs, signal.shape[0]), signal)

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[None, torch.Tensor | None, None]:
        graphs, signal = ctx.saved_tensors
        if ctx.needs_input_grad[0]:
            ctx.store.add(grad, signal)
        grad_signal = None
        if ctx.needs_input_grad[1]:
            grad_signal = torch.bmm(_flat(graphs, signal.shape[0]).transpose(1, 2), grad)
        return None, grad_signal, None


class _SharedProduct(torch.autograd.Function):
    """``[P_1; ..; P_g] X`` for every row's ``g`` graphs and signal; ``P``'s gradient deferred."""

    @staticmethod
    def forward(
        ctx: Any, graphs: torch.Tensor, signal: torch.Tensor, store: GraphGradient
    ) -> torch.Tensor:
        ctx.save_for_backward(graphs, signal)
        ctx.store = store
        r, n, c = signal.shape
        return torch.bmm(_flat(graphs, r), signal).view(-1, n, c)  # (r g, N, c)

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[None, torch.Tensor | None, None]:
        graphs, signal = ctx.saved_tensors
        r, n, c = signal.shape
        g = grad.shape[0] // r
        grad = grad.reshape(r, g * n, c)  # the graphs of a row stacked
        if ctx.needs_input_grad[0]:
            ctx.store.add(grad, signal)
        grad_signal = None
        if ctx.needs_input_grad[1]:
            grad_signal = torch.bmm(_flat(graphs, r).transpose(1, 2), grad)  # (r, N, c)
        return None, grad_signal, None


def track(graphs: torch.Tensor, store: GraphGradient) -> torch.Tensor:
    """The graphs, to be multiplied by :func:`product` / :func:`shared_product` with ``store``.

    Args:
        graphs: ``(..., N, N)``, contiguous: ``G`` graphs in all.
        store: A fresh :class:`GraphGradient` for these graphs (one per forward pass).

    Returns:
        The same values. # (..., N, N)
    """
    if not graphs.requires_grad:
        return graphs
    out = _Track.apply(graphs, store)
    assert isinstance(out, torch.Tensor)
    return out


def product(graphs: torch.Tensor, signal: torch.Tensor, store: GraphGradient) -> torch.Tensor:
    """``P_i X_i`` for each of the ``G`` graphs, the gradient for them deferred (see the module).

    Args:
        graphs: The output of :func:`track`. # (..., N, N)
        signal: One signal per graph, in their order. # (G, N, c)
        store: The store given to :func:`track`.

    Returns:
        # (G, N, c)
    """
    if not graphs.requires_grad:
        return torch.bmm(_flat(graphs, signal.shape[0]), signal)
    out = _Product.apply(graphs, signal, store)
    assert isinstance(out, torch.Tensor)
    return out


def shared_product(
    graphs: torch.Tensor, signal: torch.Tensor, store: GraphGradient
) -> torch.Tensor:
    """``P_i X_r`` for the ``g`` graphs of each of ``r`` rows, one ``(g N, N)`` product a row.

    Args:
        graphs: The output of :func:`track`, ``r g`` graphs, row-major. # (..., N, N)
        signal: One signal per row, shared by its graphs. # (r, N, c)
        store: The store given to :func:`track`.

    Returns:
        One result per graph, in their order. # (r g, N, c)
    """
    r, n, c = signal.shape
    if not graphs.requires_grad:
        return torch.bmm(_flat(graphs, r), signal).view(-1, n, c)
    out = _SharedProduct.apply(graphs, signal, store)
    assert isinstance(out, torch.Tensor)
    return out
