"""The data pipeline of the predictors: loading, splitting, scaling, features and windows.

Choices, in the order the data flows:

* **Loading** (:func:`load_dataset`): a synthetic profile name (``synthetic-tg``, ``synthetic-ja``,
  ``synthetic-bb``, generated for ``days`` days) or an ``.npz`` / long-CSV file of DESIGN 3.3, all
  through :func:`warehouse_env.flow.formats.load`; any failure is re-raised naming the source.
* **Split** (:func:`split_bounds`): chronological, train / validation / test = 7 : 2 : 1 of the
  frames (``round(0.7 T)`` and ``round(0.9 T)`` are the cut points). Windows never cross a cut:
  a window's input and target frames lie inside one part, so nothing of the validation or test
  period reaches training.
* **Scaling** (:class:`~predictors.features.Scaler`): z-score per sector (and per extra
  feature), fitted on the training frames only; a constant series (standard deviation below
  ``1e-6``) gets a scale of 1, so it never divides by zero. The time features are not scaled
  (they already lie in ``[0, 1)``).
* **Features** (:func:`~predictors.features.frame_features`): feature 0 is the scaled count,
  then the scaled extra features of the data set, then (optional) the time of day in ``[0, 1)``
  and the day of week / 7, computed from the data set's ``start_time`` and ``interval_s``
  exactly as :meth:`TaskFlowDataset.time_of_day` / :meth:`~TaskFlowDataset.day_of_week` do.
* **Windows** (:func:`window_starts`, :class:`~predictors.loaders.WindowDataset`): window ``k``
  starting at frame ``s`` has inputs ``s .. s+I-1`` and targets ``s+I .. s+I+H-1`` (``I = 12``
  input frames, ``H = 15`` target frames by default, metrics read horizons 3, 5, 10, 15 from it).
  A window is a pair of views into one shared tensor: no window copies the series.
* **Length needed** (:func:`check_split`): every part must hold one window of ``I + H`` frames,
  so a series needs at least ``(I + H) / 0.1`` frames: 270 for ``H = 15``, 130 for ``H = 1``.
  ``H`` is the predictor's ``horizon``; ``warehouse-bench predict`` sets it to the largest
  horizon asked for, so the length a data set needs follows the horizons.

This module prepares a data set (:func:`prepare`: split, scaler, features, window starts); the
features and the scaler themselves are :mod:`predictors.features` (the forecast path needs them
too), the torch ``Dataset`` / ``DataLoader`` over the windows :mod:`predictors.loaders`.

Errors say what and where: the part, its frame range and the frames a window needs.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from predictors.features import FeatureSpec, Scaler, frame_features
from predictors.loaders import WindowDataset
from warehouse_env.flow.formats import TaskFlowDataset, load

__all__ = [
    "HORIZON",
    "INPUT_FRAMES",
    "PARTS",
    "SPLIT_RATIOS",
    "PreparedData",
    "check_history",
    "check_split",
    "forecast_frames",
    "load_dataset",
    "prepare",
    "split_bounds",
    "subsample_evenly",
    "window_starts",
]

INPUT_FRAMES = 12
HORIZON = 15
SPLIT_RATIOS: tuple[float, float, float] = (0.7, 0.2, 0.1)
PARTS: tuple[str, str, str] = ("train", "val", "test")
_PART_LABEL = {"train": "training", "val": "validation", "test": "test"}


def load_dataset(
    source: str | os.PathLike[str],
    *,
    days: float | None = None,
    seed: int = 0,
    interval_s: float | None = None,
    flow: str = "wave",
) -> TaskFlowDataset:
    """Load a synthetic profile or an external ``.npz`` / ``.csv`` file.

    Args:
        source: A profile name (``"synthetic-tg"``...) or a path ending in ``.npz`` or ``.csv``.
        days: For a profile, the number of days to generate (the profile's default, 60, when
            None). Not accepted for files.
        seed: For a profile, the generator's seed.
        flow: For a profile, the task flow: ``"wave"`` (default) or ``"poisson"`` (legacy).
        interval_s: The frame length in seconds, stated (``--interval-s``): a file's timestamps
            must lie on its grid, an ``.npz`` must agree with it (or lack ``interval_s``), a
            profile must have it. None: the file's own (a CSV's inferred).

    Returns:
        The validated data set.

    Raises:
        ValueError: The source is unknown, the file is malformed (the message of
            :mod:`warehouse_env.flow.formats` names the key or line), or ``days`` is given
            for a file.
    """
    from warehouse_env.flow.profiles import PROFILES

    text = os.fspath(source)
    given: dict[str, Any] = {} if interval_s is None else {"interval_s": interval_s}
    if text in PROFILES:
        kw: dict[str, Any] = {"seed": seed, "flow": flow, **given}
        if days is not None:
            kw["days"] = days
        return load(text, **kw)
    if days is not None:
        raise ValueError(f"--days / days={days!r} applies to a synthetic profile, not to {text!r}")
    if text.lower().endswith((".npz", ".csv")) and not os.path.exists(text):
        raise ValueError(f"data set file {text!r} does not exist")
    return load(text, **given)


def split_bounds(
    num_frames: int, ratios: tuple[float, float, float] = SPLIT_RATIOS
) -> dict[str, tuple[int, int]]:
    """Chronological frame ranges of the train / validation / test parts.

    Args:
        num_frames: Frames ``T`` of the series.
        ratios: Shares of train, validation and test; positive, summing to 1.

    Returns:
        ``{"train": (0, t1), "val": (t1, t2), "test": (t2, T)}`` with ``t1 = round(r0 T)`` and
        ``t2 = round((r0 + r1) T)``.
    """
    if len(ratios) != 3 or any(r <= 0 for r in ratios) or not math.isclose(sum(ratios), 1.0):
        raise ValueError(f"split ratios {ratios!r} must be three positive shares summing to 1")
    t1 = round(ratios[0] * num_frames)
    t2 = round((ratios[0] + ratios[1]) * num_frames)
    return {"train": (0, t1), "val": (t1, t2), "test": (t2, num_frames)}


def window_starts(
    num_frames: int, input_frames: int, horizon: int, start: int = 0, stop: int | None = None
) -> np.ndarray:
    """First frames of every window lying wholly inside ``[start, stop)``.

    Window ``s`` has inputs ``s .. s+input_frames-1`` and targets
    ``s+input_frames .. s+input_frames+horizon-1``.

    Returns:
        ``(num_windows,)`` int64, ascending; empty when the range is shorter than a window.
    """
    stop = num_frames if stop is None else stop
    if not 0 <= start <= stop <= num_frames:
        raise ValueError(f"frame range [{start}, {stop}) is out of range for {num_frames} frames")
    last = stop - input_frames - horizon  # last valid start
    if last < start:
        return np.zeros(0, dtype=np.int64)
    return np.arange(start, last + 1, dtype=np.int64)


def forecast_frames(
    bounds: dict[str, tuple[int, int]], part: str, input_frames: int, horizon: int
) -> np.ndarray:
    """Frames at which forecasts of ``part`` are scored: ``window_starts(...) + input_frames``.

    A forecast made at frame ``f`` (history = frames ``< f``) predicts frames ``f .. f+H-1``.
    The same frames score every predictor, whatever history it needs before them.
    """
    start, stop = bounds[part]
    return window_starts(stop, input_frames, horizon, start, stop) + input_frames


def subsample_evenly(starts: np.ndarray, max_windows: int | None) -> np.ndarray:
    """At most ``max_windows`` of ``starts``, evenly spread over the whole range (first and last
    kept); all of them when ``max_windows`` is None or not smaller."""
    if max_windows is None or len(starts) <= max_windows:
        return starts
    if max_windows < 1:
        raise ValueError(f"max_windows must be >= 1, got {max_windows}")
    index = np.unique(np.round(np.linspace(0, len(starts) - 1, max_windows)).astype(np.int64))
    return starts[index]


def check_history(
    history: Any, *, name: str, num_sectors: int, interval_s: float, needed: int, num_extra: int
) -> TaskFlowDataset:
    """Check a ``predict`` history against what the predictor was fitted on; clear errors."""
    if not isinstance(history, TaskFlowDataset):
        raise ValueError(
            f"{name}: history must be a warehouse_env.flow.formats.TaskFlowDataset, "
            f"got {type(history).__name__}"
        )
    if history.num_sectors != num_sectors:
        raise ValueError(
            f"{name}: history has {history.num_sectors} sectors; the model was fitted on "
            f"{num_sectors}"
        )
    if not math.isclose(history.interval_s, interval_s):
        raise ValueError(
            f"{name}: history has frames of {history.interval_s} s; the model was fitted on "
            f"{interval_s} s frames"
        )
    if history.num_extra_features != num_extra:
        raise ValueError(
            f"{name}: history has {history.num_extra_features} extra features; the model was "
            f"fitted on {num_extra}"
        )
    if history.num_frames < needed:
        raise ValueError(f"history has {history.num_frames} frames; {name} needs {needed}")
    return history


@dataclass(frozen=True, eq=False)
class PreparedData:
    """A data set made ready for training: split, scaler, features and windows.

    Attributes:
        dataset: The source data set.
        spec: The input features.
        scaler: Fitted on the training frames only.
        bounds: Frame ranges of ``train``, ``val``, ``test``.
        features: Scaled features of every frame. # (num_frames, num_sectors, in_features)
        targets: Scaled counts. # (num_frames, num_sectors)
        starts: Window starts per part (training ones subsampled to ``max_windows``).
        input_frames: ``I``.
        horizon: ``H``.
    """

    dataset: TaskFlowDataset
    spec: FeatureSpec
    scaler: Scaler
    bounds: dict[str, tuple[int, int]]
    features: torch.Tensor
    targets: torch.Tensor
    starts: dict[str, np.ndarray] = field(default_factory=dict)
    input_frames: int = INPUT_FRAMES
    horizon: int = HORIZON

    def windows(self, part: str) -> WindowDataset:
        """The windows of ``part`` (``"train"``, ``"val"`` or ``"test"``)."""
        return WindowDataset(
            self.features, self.targets, self.starts[part], self.input_frames, self.horizon
        )


def check_split(
    dataset: TaskFlowDataset,
    bounds: dict[str, tuple[int, int]],
    input_frames: int,
    horizon: int,
    ratios: tuple[float, float, float],
) -> None:
    need = input_frames + horizon
    for part, share in zip(PARTS, ratios, strict=True):
        start, stop = bounds[part]
        if stop - start < need:
            raise ValueError(
                f"{dataset.name!r} has {dataset.num_frames} frames: too short for the windows; "
                f"its {_PART_LABEL[part]} part (frames {start}..{stop - 1}, {share:.0%}) has "
                f"{stop - start} frames but a window of {input_frames} input + {horizon} horizon "
                f"frames needs {need} (at least {math.ceil(need / min(ratios))} frames in all)"
            )


def prepare(
    dataset: TaskFlowDataset,
    *,
    input_frames: int = INPUT_FRAMES,
    horizon: int = HORIZON,
    time_of_day: bool = True,
    day_of_week: bool = True,
    ratios: tuple[float, float, float] = SPLIT_RATIOS,
    max_windows: int | None = None,
    max_val_windows: int | None = None,
) -> PreparedData:
    """Split, scale (on training frames only), build features and windows.

    Args:
        dataset: The data set.
        input_frames: Input frames per window.
        horizon: Target frames per window.
        time_of_day: Add the time-of-day feature.
        day_of_week: Add the day-of-week feature.
        ratios: Train / validation / test shares.
        max_windows: Keep at most this many training windows, evenly spread.
        max_val_windows: Keep at most this many validation windows, evenly spread.

    Raises:
        ValueError: A part is too short for one window (the message names the part, its frames
            and what a window needs).
    """
    if not isinstance(dataset, TaskFlowDataset):
        raise ValueError(f"expected a TaskFlowDataset, got {type(dataset).__name__}")
    for label, value in (("input_frames", input_frames), ("horizon", horizon)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{label} must be an integer >= 1, got {value!r}")
    bounds = split_bounds(dataset.num_frames, ratios)
    check_split(dataset, bounds, input_frames, horizon, ratios)
    spec = FeatureSpec(dataset.num_extra_features, time_of_day, day_of_week)
    t1 = bounds["train"][1]
    raw_train = dataset.counts[:t1, :, None]
    if spec.num_extra:
        assert dataset.extra_features is not None
        raw_train = np.concatenate([raw_train, dataset.extra_features[:t1]], axis=2)
    scaler = Scaler.fit(raw_train)  # training frames only
    features = torch.from_numpy(frame_features(dataset, 0, dataset.num_frames, spec, scaler))
    targets = features[:, :, 0].contiguous()  # (num_frames, num_sectors)
    starts = {
        part: window_starts(dataset.num_frames, input_frames, horizon, *bounds[part])
        for part in PARTS
    }
    starts["train"] = subsample_evenly(starts["train"], max_windows)
    starts["val"] = subsample_evenly(starts["val"], max_val_windows)
    return PreparedData(
        dataset=dataset,
        spec=spec,
        scaler=scaler,
        bounds=bounds,
        features=features,
        targets=targets,
        starts=starts,
        input_frames=input_frames,
        horizon=horizon,
    )
