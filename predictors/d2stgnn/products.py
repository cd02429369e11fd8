"""Products of D2STGNN's graphs with signals, as batched matrix products.

:func:`product` multiplies each graph by its own signal, :func:`shared_product` each row's
graphs by the one signal they share, stacked into one ``(g N, N) @ (N, c)`` product per row.
Plain autograd forms the graphs' gradient (``sum_u G_u X_u^T`` over the products of a pass).
"""

from __future__ import annotations

import torch

__all__ = ["product", "shared_product"]


def _flat(graphs: torch.Tensor, rows: int) -> torch.Tensor:
    """``(..., N, N)`` as ``(rows, (...) N / rows, N)``: the graphs of a row stacked."""
    n = graphs.shape[-1]
    return graphs.reshape(rows, -1, n)


def product(graphs: torch.Tensor, signal: torch.Tensor) -> torch.Tensor:
    """``P_i X_i`` for each of the ``G`` graphs.

    Args:
        graphs: ``G`` graphs in all. # (..., N, N)
        signal: One signal per graph, in their order. # (G, N, c)

    Returns:
        # (G, N, c)
    """
    return torch.bmm(_flat(graphs, signal.shape[0]), signal)


def shared_product(graphs: torch.Tensor, signal: torch.Tensor) -> torch.Tensor:
    """``P_i X_r`` for the ``g`` graphs of each of ``r`` rows, one ``(g N, N)`` product a row.

    Args:
        graphs: ``r g`` graphs, row-major. # (..., N, N)
        signal: One signal per row, shared by its graphs. # (r, N, c)

    Returns:
        One result per graph, in their order. # (r g, N, c)
    """
    r, n, c = signal.shape
    return torch.bmm(_flat(graphs, r), signal).view(-1, n, c)
