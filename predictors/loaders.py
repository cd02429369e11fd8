"""The torch side of the training data: sliding windows as a ``Dataset`` and its ``DataLoader``.

:class:`WindowDataset` serves window ``k`` starting at frame ``s`` as the pair (inputs
``s .. s+I-1``, targets ``s+I .. s+I+H-1``), each a view into one shared feature tensor, so no
window copies the series; :func:`make_loader` batches them in a single process, shuffled from a
generator the caller seeds. It is separate from :mod:`predictors.data` (which frames make the
windows of each part, and the scaled tensors they view) because it is only the plumbing that
hands those windows to the trainer (:mod:`predictors.train`).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

__all__ = ["WindowDataset", "make_loader"]


class WindowDataset(Dataset[tuple[torch.Tensor, torch.Tensor]]):
    """Sliding windows over one shared feature tensor; each item is a pair of views (no copy).

    Args:
        features: Scaled input features. # (num_frames, num_sectors, in_features) float32
        targets: Scaled counts. # (num_frames, num_sectors) float32
        starts: First frame of each window. # (num_windows,) int64
        input_frames: Frames of input ``I``.
        horizon: Frames of target ``H``.
    """

    def __init__(
        self,
        features: torch.Tensor,
        targets: torch.Tensor,
        starts: np.ndarray,
        input_frames: int,
        horizon: int,
    ) -> None:
        if features.shape[:2] != targets.shape:
            raise ValueError(
                f"features {tuple(features.shape)} and targets {tuple(targets.shape)} disagree "
                "on (num_frames, num_sectors)"
            )
        starts = np.asarray(starts, dtype=np.int64)
        if starts.size and (
            starts.min() < 0 or starts.max() + input_frames + horizon > len(targets)
        ):
            raise ValueError(
                f"window starts {int(starts.min())}..{int(starts.max())} run past the "
                f"{len(targets)} frames for windows of {input_frames} + {horizon} frames"
            )
        self.features = features
        self.targets = targets
        self.starts = starts
        self.input_frames = input_frames
        self.horizon = horizon

    def __len__(self) -> int:
        return int(self.starts.shape[0])

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        s = int(self.starts[index])
        i = s + self.input_frames
        x = self.features[s:i]  # (input_frames, num_sectors, in_features), a view
        y = self.targets[i : i + self.horizon]  # (horizon, num_sectors), a view
        return x, y


def make_loader(
    windows: WindowDataset, batch_size: int, *, shuffle: bool, generator: torch.Generator | None
) -> DataLoader[tuple[torch.Tensor, torch.Tensor]]:
    """A single-process DataLoader; shuffling drawn from ``generator`` (seeded by the caller)."""
    return DataLoader(
        windows, batch_size=batch_size, shuffle=shuffle, generator=generator, num_workers=0
    )
