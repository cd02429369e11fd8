"""The model's input features of a data set: the scaler, the calendar and the feature stack.

What a model sees of each sector and frame, the same at training and at forecast time: feature 0
is the count z-scored per sector (:class:`Scaler`, fitted on the training frames only; a constant
series, standard deviation below ``1e-6``, gets a scale of 1 so it never divides by zero), then
the data set's extra features, z-scored alike, then (optional, :class:`FeatureSpec`) the time of
day in ``[0, 1)`` and the day of week / 7 (:func:`calendar`, the formulas of
:meth:`TaskFlowDataset.time_of_day` / :meth:`~TaskFlowDataset.day_of_week`; not scaled).
:func:`frame_features` stacks them for any frame range. It is separate from
:mod:`predictors.data` (split and windows of a data set for training) because the forecast path
(:mod:`predictors.inference`, ``NeuralPredictor.predict``) and the checkpoints (the scaler's
state) need the features and the scaler without the training pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from warehouse_env.flow.formats import TaskFlowDataset

__all__ = ["FeatureSpec", "Scaler", "calendar", "frame_features"]

_SECONDS_PER_DAY = 86_400
_MIN_STD = 1e-6


def calendar(dataset: TaskFlowDataset, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Time of day and day of week of the given frames of ``dataset`` (any integers, also past
    its end), with the formulas of :class:`TaskFlowDataset`.

    Returns:
        ``(time_of_day, day_of_week)``: float32 in ``[0, 1)`` and int64 with Monday = 0.
    """
    start = float(dataset.start_time.astype(np.int64))
    seconds = start + np.asarray(frames, dtype=np.float64) * dataset.interval_s
    tod = (np.mod(seconds, _SECONDS_PER_DAY) / _SECONDS_PER_DAY).astype(np.float32)
    tod = np.minimum(tod, np.nextafter(np.float32(1.0), np.float32(0.0)))
    days = np.floor(seconds / _SECONDS_PER_DAY).astype(np.int64)
    return tod, np.mod(days + 3, 7)


@dataclass(frozen=True)
class FeatureSpec:
    """Which input features a model sees.

    Attributes:
        num_extra: Extra per-frame features of the data set (after the counts).
        time_of_day: Append the time of day in ``[0, 1)``.
        day_of_week: Append the day of week / 7.
    """

    num_extra: int = 0
    time_of_day: bool = True
    day_of_week: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.num_extra, bool) or self.num_extra < 0:
            raise ValueError(f"num_extra must be an integer >= 0, got {self.num_extra!r}")

    @property
    def num_scaled(self) -> int:
        """Channels z-scored by the scaler (counts and extra features)."""
        return 1 + self.num_extra

    @property
    def in_features(self) -> int:
        """Features per sector and frame that the model receives."""
        return self.num_scaled + int(self.time_of_day) + int(self.day_of_week)


@dataclass(frozen=True, eq=False)
class Scaler:
    """Per-sector z-score of the counts (and extra features), fitted on training frames only.

    Attributes:
        mean: Per sector and scaled channel. # (num_sectors, num_scaled)
        std: Per sector and channel, ``> 0`` (a constant series gets 1). # (num_sectors, num_scaled)
    """

    mean: np.ndarray
    std: np.ndarray

    def __post_init__(self) -> None:
        mean = np.asarray(self.mean, dtype=np.float32)
        std = np.asarray(self.std, dtype=np.float32)
        if mean.ndim != 2 or std.shape != mean.shape:
            raise ValueError(
                f"Scaler mean {mean.shape} and std {std.shape} must be equal 2-D shapes "
                "(num_sectors, num_scaled)"
            )
        if not (np.isfinite(mean).all() and np.isfinite(std).all() and (std > 0).all()):
            raise ValueError("Scaler mean must be finite and std finite and > 0")
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "std", std)

    @classmethod
    def fit(cls, values: np.ndarray) -> Scaler:
        """Fit on ``values`` # (num_frames, num_sectors, num_scaled), the training frames only."""
        values = np.asarray(values, dtype=np.float64)
        if values.ndim != 3 or values.shape[0] == 0:
            raise ValueError(
                f"Scaler.fit needs (frames >= 1, sectors, channels); got {values.shape}"
            )
        mean = values.mean(axis=0)
        std = values.std(axis=0)
        std = np.where(std < _MIN_STD, 1.0, std)
        return cls(mean=mean, std=std)

    @property
    def num_sectors(self) -> int:
        return int(self.mean.shape[0])

    def transform(self, values: np.ndarray) -> np.ndarray:
        """Scale ``values`` # (..., num_sectors, num_scaled) -> same shape, float32."""
        return ((np.asarray(values, dtype=np.float32) - self.mean) / self.std).astype(np.float32)

    def inverse_counts(self, scaled: np.ndarray) -> np.ndarray:
        """Counts on the original scale from scaled counts # (..., num_sectors)."""
        return np.asarray(scaled, dtype=np.float32) * self.std[:, 0] + self.mean[:, 0]

    def to_state(self) -> dict[str, torch.Tensor]:
        return {
            "mean": torch.from_numpy(self.mean.copy()),
            "std": torch.from_numpy(self.std.copy()),
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> Scaler:
        return cls(mean=np.asarray(state["mean"]), std=np.asarray(state["std"]))


def frame_features(
    dataset: TaskFlowDataset, start: int, stop: int, spec: FeatureSpec, scaler: Scaler
) -> np.ndarray:
    """Model input features of frames ``start .. stop-1``.

    Returns:
        ``(stop - start, num_sectors, spec.in_features)`` float32: scaled counts, scaled extra
        features, then time of day and day of week / 7 if enabled (equal across sectors).
    """
    n = stop - start
    N = dataset.num_sectors
    raw = dataset.counts[start:stop, :, None]
    if spec.num_extra:
        assert dataset.extra_features is not None
        raw = np.concatenate([raw, dataset.extra_features[start:stop]], axis=2)
    parts = [scaler.transform(raw)]
    if spec.time_of_day or spec.day_of_week:
        tod, dow = calendar(dataset, np.arange(start, stop))
        if spec.time_of_day:
            parts.append(np.broadcast_to(tod[:, None, None], (n, N, 1)))
        if spec.day_of_week:
            week = (dow.astype(np.float32) / np.float32(7.0))[:, None, None]
            parts.append(np.broadcast_to(week, (n, N, 1)))
    return np.ascontiguousarray(np.concatenate(parts, axis=2), dtype=np.float32)
