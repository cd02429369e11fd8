"""Graphs and data sets shared by the predictor tests."""

from __future__ import annotations

import numpy as np

from warehouse_env.flow.formats import TaskFlowDataset

__all__ = ["gaussian_adjacency", "kernel_adjacency", "random_dataset"]


def gaussian_adjacency(n: int, seed: int = 0) -> np.ndarray:
    """An asymmetric Eq. 1-like Gaussian-kernel adjacency with a zero diagonal and a zero row."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 10.0, size=(n, 2))
    d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1)
    a = np.exp(-d2 / 9.0) * rng.uniform(0.5, 1.5, size=(n, n))
    a[a < 0.1] = 0.0
    np.fill_diagonal(a, 0.0)
    if n > 2:
        a[n - 1] = 0.0
    return a


def kernel_adjacency(n: int, seed: int = 0) -> np.ndarray:
    """An asymmetric Eq. 1-like Gaussian-kernel adjacency with a zero diagonal (every row
    linked: the TDTGCN tests' graph)."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 10.0, size=(n, 2))
    d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1)
    a = np.exp(-d2 / 9.0) * rng.uniform(0.5, 1.0, size=(n, n))
    a[a < 0.1] = 0.0
    np.fill_diagonal(a, 0.0)
    return a


def random_dataset(sectors: int, frames: int = 400, seed: int = 0) -> TaskFlowDataset:
    """Poisson(0.6) counts per sector and 10-minute frame: a small data set to fit on."""
    counts = np.random.default_rng(seed).poisson(0.6, size=(frames, sectors)).astype(np.float32)
    return TaskFlowDataset(name=f"random-{sectors}", counts=counts, interval_s=600.0)
