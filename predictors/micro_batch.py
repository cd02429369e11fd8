"""How many windows one forward/backward pass may hold: activation memory, measured.

At a few dozen sectors a whole batch of 64 windows is a few MB of activations; at 700 sectors
the same batch is gigabytes (every layer keeps a ``(batch, channels, nodes, frames)`` tensor per
saved input for the backward pass). The trainer therefore splits a batch into micro-batches and
sums their gradients (gradient accumulation) when the batch's activations would exceed a budget,
so peak memory follows the micro-batch while each optimiser step still takes the whole batch's
gradient. The passes are as even as can be (:func:`micro_batch_sizes`: 64 windows at most 31 a
pass run as 22 + 21 + 21). Two things do differ from an unsplit batch: batch-norm layers (Graph
WaveNet, TDTGCN, DDSTGCN, D2STGNN) normalise each micro-batch by its own statistics and update
their running statistics once per micro-batch, and dropout draws its masks micro-batch by
micro-batch.

The size is **measured, not guessed**: :func:`saved_bytes_per_window` runs a training-mode
forward of a copy of the model on 1 and on 2 real windows (2 and 4 for one sector) with a
``torch.autograd.graph.saved_tensors_hooks`` that adds up the bytes of every distinct storage
autograd saves for the backward pass (parameters and buffers excluded), and takes the
difference per window. The copy and a forked RNG keep the probe from touching the model (batch-norm
running statistics) or the random stream, so a run whose batch fits the budget is the same, bit
for bit, as before this module existed.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import torch
from torch import nn

__all__ = ["choose_micro_batch", "micro_batch_sizes", "saved_bytes", "saved_bytes_per_window"]

# The probe's two batch sizes: 1 and 2 windows (the probe's own memory is then at most two
# windows' activations: 0.4 GB for D2STGNN on 700 sectors); 2 and 4 for a single sector, so
# that batch norm on one frame still has more than one value per channel.
_PROBE_SIZES = (1, 2)
_PROBE_SIZES_ONE_SECTOR = (2, 4)


def saved_bytes(model: nn.Module, x: torch.Tensor) -> int:
    """Bytes of the distinct tensors autograd saves in one training forward of ``model(x)``.

    Parameters and buffers of ``model`` are not counted (they do not grow with the batch);
    views of one storage count once. The model is called as given (train or eval mode is the
    caller's); no backward pass is run.

    Args:
        model: The model.
        x: Its input batch.

    Returns:
        The bytes.
    """
    own = {t.untyped_storage().data_ptr() for t in [*model.parameters(), *model.buffers()]}
    seen: dict[int, int] = {}

    def pack(t: torch.Tensor) -> torch.Tensor:
        try:
            storage = t.untyped_storage()
        except (RuntimeError, NotImplementedError):  # an opaque layout: count its elements
            seen[id(t)] = t.numel() * t.element_size()
            return t
        ptr = storage.data_ptr()
        if ptr not in own:
            seen[ptr] = storage.nbytes()
        return t

    with torch.enable_grad(), torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        model(x)
    return sum(seen.values())


def saved_bytes_per_window(model: nn.Module, windows: Sequence[torch.Tensor]) -> float:
    """Activation bytes one more window adds to a training forward (see the module docstring).

    Args:
        model: The model (left untouched: a copy is probed, under a forked RNG).
        windows: At least one input window ``(I, N, F)``; they are repeated when fewer than 4.

    Returns:
        Bytes per window, > 0.

    Raises:
        ValueError: Without any window.
    """
    if not windows:
        raise ValueError("saved_bytes_per_window needs at least one window")
    sizes = (
        _PROBE_SIZES if windows[0].dim() < 2 or windows[0].shape[1] > 1 else _PROBE_SIZES_ONE_SECTOR
    )
    probe = copy.deepcopy(model)
    probe.train()
    stack = torch.stack([windows[i % len(windows)] for i in range(sizes[-1])])
    device = next((p.device for p in probe.parameters()), torch.device("cpu"))
    stack = stack.to(device)
    devices = [device] if device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):
        small, large = (saved_bytes(probe, stack[:n].clone()) for n in sizes)
    per_window = (large - small) / (sizes[1] - sizes[0])
    if per_window <= 0:  # nothing grows with the batch: charge the whole probe to one window
        per_window = large / sizes[1]
    return max(float(per_window), 1.0)


def choose_micro_batch(batch_size: int, bytes_per_window: float, budget_mb: float | None) -> int:
    """The largest micro-batch whose saved activations fit ``budget_mb`` (at least 1).

    Args:
        batch_size: The training batch.
        bytes_per_window: From :func:`saved_bytes_per_window`.
        budget_mb: MiB of saved activations one pass may hold (None: no bound).

    Returns:
        ``batch_size`` when the whole batch fits (or there is no budget), else the micro-batch,
        in ``[1, batch_size)``: the largest pass. The trainer splits each batch into the fewest
        passes of at most that size, as even as can be (:func:`micro_batch_sizes`).
    """
    if budget_mb is None:
        return batch_size
    fits = math.floor(budget_mb * 2**20 / bytes_per_window)
    return max(1, min(batch_size, fits))


def micro_batch_sizes(batch: int, micro: int) -> list[int]:
    """The sizes of one batch's passes: as few as ``micro`` allows, and as even as can be.

    A batch of 64 windows at a micro-batch of 31 runs as 22 + 21 + 21 rather than 31 + 31 + 2:
    the same three passes, none above ``micro`` (so the peak memory is no higher), and no pass
    of two windows whose batch-norm statistics would be those of two samples.

    Args:
        batch: Windows in the batch (>= 1).
        micro: The largest pass, from :func:`choose_micro_batch` (>= 1).

    Returns:
        ``ceil(batch / micro)`` sizes summing to ``batch``, the larger first, differing by at
        most one; ``[batch]`` when the batch fits one pass.

    Raises:
        ValueError: If ``batch`` or ``micro`` is below 1.
    """
    if batch < 1 or micro < 1:
        raise ValueError(f"batch and micro must be >= 1, got batch={batch}, micro={micro}")
    passes = -(-batch // micro)
    size, larger = divmod(batch, passes)
    return [size + 1] * larger + [size] * (passes - larger)
