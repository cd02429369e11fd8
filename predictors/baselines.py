"""Statistical baselines: real predictors that a learned model must beat.

* ``zero``: always 0 tasks. On sparse counts it scores a deceptively low MAE (most sector-frames
  hold no task) but its WMAPE is exactly 1; always report WMAPE too.
* ``last-value``: the counts of the latest frame, repeated over the horizon.
* ``moving-average``: the mean count of the latest ``input_frames`` frames (12, the learned
  models' input), repeated over the horizon: the recent rate, the reference of what a learned model
  adds beyond it (``last-value`` is its one-frame case).
* ``historical-average``: the mean count of the training part per sector and calendar bin. A
  bin with no training frame falls back to the same time of day over all days, then to the
  sector's mean.
* ``seasonal-naive``: the count one day earlier (``round(86400 / interval_s)`` frames back); it
  needs a full day of history (``input_frames`` = frames per day), frames of at most a day, and
  a day of at least ``horizon`` frames (a forecast must not read the future).

**Calendar bins** of ``historical-average`` (:func:`calendar_bins`) follow the frame length
unless ``bin_s`` is given: the bins are the first of these that is at least a frame long,

* frames of at most 10 minutes: 10-minute-of-week bins (7 days x 144 bins of 600 s; the 30 s
  data sets get exactly these);
* at most an hour: hour-of-week bins (7 x 24);
* at most a day: day-of-week bins (7 x 1);
* longer (weekly, monthly frames): a single bin, the per-sector mean of the training part (a
  calendar position inside a frame longer than a day means nothing).

``by_day_of_week=False`` drops the day of week from any of these. The bins used are told by
``bins_description`` and :meth:`~predictors.base.Predictor.describe` (``warehouse-bench predict``
prints it).

Their uncertainty is the root mean squared error per sector and horizon frame on the validation
part (floored at ``1e-3`` so that ``std > 0``). They fit on the training part of the same
chronological 7:2:1 split as the learned models; ``config`` is accepted and ignored.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from predictors.base import (
    MIN_STD,
    DatasetSignature,
    FitReport,
    PathLike,
    Predictor,
    residual_std,
)
from predictors.data import (
    HORIZON,
    INPUT_FRAMES,
    SPLIT_RATIOS,
    check_history,
    check_split,
    split_bounds,
)
from predictors.features import calendar
from predictors.train import TrainConfig
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.types import Forecast

__all__ = [
    "CalendarBins",
    "HistoricalAverage",
    "LastValue",
    "MovingAverage",
    "SeasonalNaive",
    "StatisticalPredictor",
    "ZeroPredictor",
    "calendar_bins",
]

_DAY_S = 86_400
_BIN_TIERS: tuple[tuple[float, float], ...] = ((600.0, 600.0), (3600.0, 3600.0), (_DAY_S, _DAY_S))
"""(longest frame in s, bin width in s): the calendar bins chosen for a frame length."""
_WIDTH_NAMES = {600.0: "10-minute", 3600.0: "hour", float(_DAY_S): "day"}


@dataclass(frozen=True)
class CalendarBins:
    """The calendar cells of ``historical-average``: time-of-day bins, by day of week or not.

    Attributes:
        bin_s: Width of a time-of-day bin in seconds, in ``(0, 86400]``; 86400 is one bin a day.
        by_day_of_week: Separate cells per day of week (Monday = 0).
    """

    bin_s: float
    by_day_of_week: bool = True

    def __post_init__(self) -> None:
        bin_s = self.bin_s
        if isinstance(bin_s, bool) or not (
            isinstance(bin_s, (int, float)) and 0 < bin_s <= _DAY_S and math.isfinite(bin_s)
        ):
            raise ValueError(f"bin_s must be a number in (0, 86400], got {bin_s!r}")
        object.__setattr__(self, "bin_s", float(bin_s))
        object.__setattr__(self, "by_day_of_week", bool(self.by_day_of_week))

    @property
    def num_bins(self) -> int:
        """Time-of-day bins per day, ``ceil(86400 / bin_s)``."""
        return math.ceil(_DAY_S / self.bin_s)

    def describe(self) -> str:
        """E.g. ``"hour-of-week bins (7 x 24 = 168 cells)"``."""
        days, bins = (7 if self.by_day_of_week else 1), self.num_bins
        if days * bins == 1:
            return "a single bin (the per-sector mean of the training part)"
        width = _WIDTH_NAMES.get(self.bin_s, f"{self.bin_s:g}-second")
        if bins == 1:
            return "day-of-week bins (7 cells)"
        of = "week" if self.by_day_of_week else "day"
        return f"{width}-of-{of} bins ({days} x {bins} = {days * bins} cells)"


def calendar_bins(interval_s: float, by_day_of_week: bool | None = None) -> CalendarBins:
    """The calendar bins that fit frames of ``interval_s`` seconds (rule in the module docstring).

    Args:
        interval_s: Frame length in seconds, ``> 0``.
        by_day_of_week: Force the day of week in or out; None: the rule's choice (in, except
            for the single bin of frames longer than a day).

    Returns:
        10-minute-of-week bins for frames ``<= 600`` s, hour-of-week ``<= 3600`` s,
        day-of-week ``<= 86400`` s, else a single bin.
    """
    for longest, width in _BIN_TIERS:
        if interval_s <= longest:
            return CalendarBins(width, True if by_day_of_week is None else by_day_of_week)
    return CalendarBins(float(_DAY_S), bool(by_day_of_week))


def _check_horizon(horizon: Any) -> int:
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
    return int(horizon)


class StatisticalPredictor(Predictor):
    """Shared fit / predict / save of the statistical baselines.

    Subclasses implement ``_fit_stats`` (on training frames) and ``_means`` (vectorised).
    """

    input_frames = 1

    def __init__(self, horizon: int = HORIZON) -> None:
        super().__init__()
        self.horizon = _check_horizon(horizon)
        self._resid: np.ndarray | None = None  # (num_sectors, horizon)

    def fit(self, dataset: TaskFlowDataset, config: TrainConfig | None = None) -> FitReport:
        """Fit the statistics on the training part and the uncertainty on the validation part."""
        start = time.perf_counter()
        if not isinstance(dataset, TaskFlowDataset):
            raise ValueError(
                f"{self.name}: expected a TaskFlowDataset, got {type(dataset).__name__}"
            )
        self._configure(dataset)  # first: a frame length it cannot use is the reason to give
        bounds = split_bounds(dataset.num_frames)
        check_split(dataset, bounds, INPUT_FRAMES, self.horizon, SPLIT_RATIOS)
        self.signature = DatasetSignature(
            num_sectors=dataset.num_sectors,
            in_features=1 + dataset.num_extra_features,
            input_frames=self.input_frames,
            horizon=self.horizon,
            interval_s=dataset.interval_s,
            num_extra=dataset.num_extra_features,
        )
        self._fit_stats(dataset, *bounds["train"])
        self._resid = None
        self._resid = residual_std(self, dataset, "val")
        return FitReport(name=self.name, fit_seconds=time.perf_counter() - start)

    def _configure(self, dataset: TaskFlowDataset) -> None:
        """Set what depends on the data set's calendar (before the signature is made)."""

    def _fit_stats(self, dataset: TaskFlowDataset, start: int, stop: int) -> None:
        """Fit on frames ``start .. stop-1`` (the training part)."""

    def _means(self, dataset: TaskFlowDataset, frames: np.ndarray) -> np.ndarray:
        """Mean forecasts at ``frames`` # -> (W, horizon, num_sectors)."""
        raise NotImplementedError

    def _check(self, dataset: TaskFlowDataset, needed: int) -> DatasetSignature:
        sig = self._require_fitted()
        check_history(
            dataset,
            name=self.name,
            num_sectors=sig.num_sectors,
            interval_s=sig.interval_s,
            needed=needed,
            num_extra=sig.num_extra,
        )
        return sig

    def predict_at(self, dataset: TaskFlowDataset, frames: Iterable[int]) -> np.ndarray:
        """Vectorised mean forecasts at ``frames`` # -> (W, horizon, num_sectors) float64."""
        f = np.asarray(list(frames) if not isinstance(frames, np.ndarray) else frames, np.int64)
        self._check(dataset, self.input_frames)
        if f.size and (f.min() < self.input_frames or f.max() > dataset.num_frames):
            bad = int(f.min()) if f.min() < self.input_frames else int(f.max())
            raise ValueError(
                f"history has {min(bad, dataset.num_frames)} frames at forecast frame {bad}; "
                f"{self.name} needs {self.input_frames} (and at most {dataset.num_frames})"
            )
        return self._means(dataset, f).astype(np.float64)

    def predict(self, history: TaskFlowDataset) -> Forecast:
        """Forecast after ``history``'s last frame; std = validation RMSE per sector and frame."""
        self._check(history, self.input_frames)
        mean = self._means(history, np.array([history.num_frames]))[0].T  # (N, H)
        std = self._resid if self._resid is not None else np.zeros_like(mean)
        return self._forecast(history, mean.astype(np.float64), std)

    def forecasts_at(
        self, dataset: TaskFlowDataset, frames: Iterable[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised ``predict`` at each of ``frames``: mean and std # (W, N, H) each."""
        mean = np.transpose(self.predict_at(dataset, frames), (0, 2, 1))  # (W, N, H)
        std = self._resid if self._resid is not None else np.zeros(mean.shape[1:])
        std = np.broadcast_to(np.maximum(std, MIN_STD), mean.shape).copy()
        return np.maximum(mean, 0.0), std

    # ------------------------------------------------------------------ persistence
    def config_dict(self) -> dict[str, Any]:
        return {"horizon": self.horizon}

    def _state(self) -> dict[str, Any]:
        assert self._resid is not None
        return {"resid": torch.from_numpy(np.ascontiguousarray(self._resid))}

    def _restore(self, state: dict[str, Any], path: PathLike) -> None:
        resid = np.asarray(state["resid"], dtype=np.float64)
        sig = self._require_fitted()
        if resid.shape != (sig.num_sectors, self.horizon):
            raise ValueError(
                f"checkpoint {str(path)!r}: residual std has shape {resid.shape}; expected "
                f"({sig.num_sectors}, {self.horizon})"
            )
        self._resid = resid


class ZeroPredictor(StatisticalPredictor):
    """Always forecasts 0 tasks (WMAPE exactly 1)."""

    name = "zero"

    def _means(self, dataset: TaskFlowDataset, frames: np.ndarray) -> np.ndarray:
        return np.zeros((len(frames), self.horizon, dataset.num_sectors))


class LastValue(StatisticalPredictor):
    """Repeats the counts of the latest complete frame over the horizon."""

    name = "last-value"

    def _means(self, dataset: TaskFlowDataset, frames: np.ndarray) -> np.ndarray:
        last = dataset.counts[frames - 1].astype(np.float64)  # (W, N)
        return np.repeat(last[:, None, :], self.horizon, axis=1)


class MovingAverage(StatisticalPredictor):
    """The mean count of the latest ``input_frames`` complete frames, repeated over the horizon.

    Args:
        horizon: Frames forecast.
        input_frames: Frames averaged (``>= 1``; 12 by default, the learned models' input
            length, and named as theirs).
    """

    name = "moving-average"

    def __init__(self, horizon: int = HORIZON, input_frames: int = INPUT_FRAMES) -> None:
        super().__init__(horizon)
        k = input_frames
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"moving-average: input_frames must be an integer >= 1, got {k!r}")
        self.input_frames = int(k)

    def describe(self) -> str:
        """What it averages, e.g. ``"the mean of the latest 12 frames"``."""
        return f"the mean of the latest {self.input_frames} frames"

    def _means(self, dataset: TaskFlowDataset, frames: np.ndarray) -> np.ndarray:
        k = self.input_frames
        if frames.size == 0:
            return np.zeros((0, self.horizon, dataset.num_sectors))
        lo, hi = int(frames.min()) - k, int(frames.max())  # only the frames it reads
        counts = np.asarray(dataset.counts[lo:hi], dtype=np.float64)
        cumulative = np.vstack([np.zeros((1, counts.shape[1])), np.cumsum(counts, axis=0)])
        mean = (cumulative[frames - lo] - cumulative[frames - k - lo]) / k  # (W, N)
        return np.repeat(mean[:, None, :], self.horizon, axis=1)

    def config_dict(self) -> dict[str, Any]:
        return {"horizon": self.horizon, "input_frames": self.input_frames}


class SeasonalNaive(StatisticalPredictor):
    """The count one day earlier: ``ŷ[f + h] = y[f + h - D]`` with ``D`` frames per day."""

    name = "seasonal-naive"

    def __init__(self, horizon: int = HORIZON) -> None:
        super().__init__(horizon)
        self.input_frames = round(_DAY_S / 30.0)
        if self.horizon > self.input_frames:
            raise ValueError("seasonal-naive needs a horizon of at most one day")

    def _configure(self, dataset: TaskFlowDataset) -> None:
        interval = dataset.interval_s
        longest = _DAY_S / self.horizon  # the longest frame for which a day holds the horizon
        if interval > _DAY_S:
            raise ValueError(
                f"seasonal-naive: frames of {interval:g} s are longer than a day, so there is no "
                f"day-ago frame; it needs frames of at most {longest:g} s (a day of at least "
                f"{self.horizon} frames, the horizon)"
            )
        day = round(_DAY_S / interval)
        if day < self.horizon:
            raise ValueError(
                f"seasonal-naive: frames of {interval:g} s make a day of {day} frames, fewer "
                f"than the horizon of {self.horizon} (the day-ago frame of a later forecast frame "
                f"is in the future); it needs frames of at most {longest:g} s, or a horizon of "
                f"at most {day} frames"
            )
        self.input_frames = day

    def describe(self) -> str:
        """Which frame it copies, e.g. ``"the count one day (24 frames) earlier"``."""
        return f"the count one day ({self.input_frames} frames) earlier"

    def _means(self, dataset: TaskFlowDataset, frames: np.ndarray) -> np.ndarray:
        index = frames[:, None] + np.arange(self.horizon)[None, :] - self.input_frames  # (W, H)
        return dataset.counts[index].astype(np.float64)  # (W, H, N)

    def _state(self) -> dict[str, Any]:
        return {**super()._state(), "day_frames": int(self.input_frames)}

    def _restore(self, state: dict[str, Any], path: PathLike) -> None:
        self.input_frames = int(state["day_frames"])
        super()._restore(state, path)


class HistoricalAverage(StatisticalPredictor):
    """Mean count per sector and calendar bin (time of day, day of week), from training frames.

    Args:
        horizon: Frames forecast.
        bin_s: Width of a time-of-day bin in seconds (divides a day into ``ceil(86400 / bin_s)``);
            None: chosen from the frame length at ``fit`` (:func:`calendar_bins`).
        by_day_of_week: Average per day of week too (else per time-of-day bin only); None: yes,
            except for the single bin chosen for frames longer than a day.

    Attributes:
        bins: The calendar bins used (None before ``fit`` when chosen from the frame length).
    """

    name = "historical-average"

    def __init__(
        self,
        horizon: int = HORIZON,
        bin_s: float | None = None,
        by_day_of_week: bool | None = None,
    ) -> None:
        super().__init__(horizon)
        self.bin_s = None if bin_s is None else CalendarBins(bin_s).bin_s
        self.by_day_of_week = None if by_day_of_week is None else bool(by_day_of_week)
        self.bins: CalendarBins | None = None
        if self.bin_s is not None:
            dow = True if self.by_day_of_week is None else self.by_day_of_week
            self.bins = CalendarBins(self.bin_s, dow)
        self._table: np.ndarray | None = None  # (7, num_bins, num_sectors)

    @property
    def num_bins(self) -> int:
        """Time-of-day bins per day (known once the bins are; see ``bins``)."""
        return self._bins().num_bins

    @property
    def bins_description(self) -> str | None:
        """The bins used and why, e.g. ``"hour-of-week bins (7 x 24 = 168 cells), chosen for
        3600 s frames"``; None before ``fit`` when they are chosen from the frame length."""
        if self.bins is None:
            return None
        if self.bin_s is not None:
            return f"{self.bins.describe()}, bin_s={self.bin_s:g} given"
        interval = self._require_fitted().interval_s
        return f"{self.bins.describe()}, chosen for {interval:g} s frames"

    def describe(self) -> str | None:
        """The calendar bins used (:attr:`bins_description`)."""
        return self.bins_description

    def _bins(self) -> CalendarBins:
        if self.bins is None:
            raise ValueError(f"{self.name}: the calendar bins are chosen at fit; fit it first")
        return self.bins

    def _configure(self, dataset: TaskFlowDataset) -> None:
        if self.bin_s is None:
            self.bins = calendar_bins(dataset.interval_s, self.by_day_of_week)

    def _cells(self, dataset: TaskFlowDataset, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Day of week and time-of-day bin of the given frames of ``dataset``."""
        bins = self._bins()
        start = float(dataset.start_time.astype(np.int64))
        seconds = np.mod(start + frames.astype(np.float64) * dataset.interval_s, _DAY_S)
        index = np.minimum(np.floor(seconds / bins.bin_s).astype(np.int64), bins.num_bins - 1)
        _, dow = calendar(dataset, frames)
        return dow, index

    def _fit_stats(self, dataset: TaskFlowDataset, start: int, stop: int) -> None:
        frames = np.arange(start, stop)
        counts = dataset.counts[start:stop].astype(np.float64)  # (T, N)
        dow, bins = self._cells(dataset, frames)
        N, B = dataset.num_sectors, self.num_bins
        sums = np.zeros((7, B, N))
        hits = np.zeros((7, B))
        np.add.at(sums, (dow, bins), counts)
        np.add.at(hits, (dow, bins), 1.0)
        by_bin = sums.sum(axis=0) / np.maximum(hits.sum(axis=0), 1.0)[:, None]  # (B, N)
        overall = counts.mean(axis=0)  # (N,)
        by_bin = np.where(hits.sum(axis=0)[:, None] > 0, by_bin, overall[None, :])
        if self._bins().by_day_of_week:
            table = np.where(
                hits[:, :, None] > 0, sums / np.maximum(hits, 1.0)[:, :, None], by_bin[None]
            )
        else:
            table = np.broadcast_to(by_bin[None], (7, B, N)).copy()
        self._table = table

    def _means(self, dataset: TaskFlowDataset, frames: np.ndarray) -> np.ndarray:
        assert self._table is not None
        targets = frames[:, None] + np.arange(self.horizon)[None, :]  # (W, H)
        dow, bins = self._cells(dataset, targets.ravel())
        return self._table[dow, bins].reshape(len(frames), self.horizon, dataset.num_sectors)

    def config_dict(self) -> dict[str, Any]:
        return {**super().config_dict(), "bin_s": self.bin_s, "by_day_of_week": self.by_day_of_week}

    def _state(self) -> dict[str, Any]:
        assert self._table is not None
        bins = self._bins()
        return {
            **super()._state(),
            "table": torch.from_numpy(np.ascontiguousarray(self._table)),
            "bin_s": bins.bin_s,
            "by_day_of_week": bins.by_day_of_week,
        }

    def _restore(self, state: dict[str, Any], path: PathLike) -> None:
        table = np.asarray(state["table"], dtype=np.float64)
        sig = self._require_fitted()
        if self.bin_s is None:  # chosen at fit: saved with the state (or the rule, if older)
            if "bin_s" in state:
                self.bins = CalendarBins(float(state["bin_s"]), bool(state["by_day_of_week"]))
            else:
                self.bins = calendar_bins(sig.interval_s, self.by_day_of_week)
        if table.shape != (7, self.num_bins, sig.num_sectors):
            raise ValueError(
                f"checkpoint {str(path)!r}: table has shape {table.shape}; expected "
                f"(7, {self.num_bins}, {sig.num_sectors})"
            )
        self._table = table
        super()._restore(state, path)
