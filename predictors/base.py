"""The one predictor interface (DESIGN 5), its fit report, data-set signature and checkpoints.

Every predictor, statistical or learned, is a :class:`Predictor`: ``fit(dataset, config)`` (the
chronological 7:2:1 split happens inside), ``predict(history) -> Forecast``, ``save(path)`` and
``load(path)``. ``predict_at(dataset, frames)`` is the batched form used for evaluation; its
forecast at frame ``f`` equals ``predict(dataset.slice_frames(0, f)).mean.T``.

Checkpoints are ``torch.save`` files of plain types and tensors (read back with
``weights_only=True``, so loading runs no pickled code)::

    {"format_version": 1, "name": "stgcn", "config": {...make kwargs...},
     "signature": {...DatasetSignature...}, "state": {...tensors...}, ...}
"""

from __future__ import annotations

import dataclasses
import os
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from predictors.data import HORIZON, INPUT_FRAMES, forecast_frames, split_bounds
from predictors.metrics import HORIZONS, horizon_metrics
from warehouse_env.files import write_atomically
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.types import Forecast

if TYPE_CHECKING:
    from predictors.train_config import TrainConfig

__all__ = [
    "FORMAT_VERSION",
    "DatasetSignature",
    "FitReport",
    "Predictor",
    "evaluate",
    "forecast_split",
    "read_checkpoint",
    "write_checkpoint",
]

FORMAT_VERSION = 1
MIN_STD = 1e-3  # floor of every forecast std, so that std > 0
PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class DatasetSignature:
    """What a fitted predictor expects of its input; saved in, and checked against, checkpoints.

    Attributes:
        num_sectors: Sectors ``N``.
        in_features: Input features per sector and frame.
        input_frames: History frames the predictor needs.
        horizon: Frames it forecasts.
        interval_s: Frame length in seconds.
        time_of_day: Whether the time-of-day feature is used.
        day_of_week: Whether the day-of-week feature is used.
        num_extra: Extra per-frame features of the data set.
    """

    num_sectors: int
    in_features: int
    input_frames: int
    horizon: int
    interval_s: float
    time_of_day: bool = False
    day_of_week: bool = False
    num_extra: int = 0

    def __post_init__(self) -> None:
        for label in ("num_sectors", "in_features", "input_frames", "horizon"):
            value = getattr(self, label)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"DatasetSignature.{label} must be an integer >= 1, got {value!r}")
            object.__setattr__(self, label, int(value))
        if not (np.isfinite(self.interval_s) and self.interval_s > 0):
            raise ValueError(f"DatasetSignature.interval_s must be > 0, got {self.interval_s!r}")
        object.__setattr__(self, "interval_s", float(self.interval_s))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DatasetSignature:
        return cls(**dict(data))

    def differences(self, other: DatasetSignature) -> list[str]:
        """``"field: self vs other"`` for each field that differs."""
        mine, theirs = self.to_dict(), other.to_dict()
        return [f"{k}: {mine[k]!r} vs {theirs[k]!r}" for k in mine if mine[k] != theirs[k]]


@dataclass(frozen=True)
class FitReport:
    """What ``fit`` did.

    Attributes:
        name: Predictor name.
        epochs: Epochs run in all (0 for statistical predictors), resumed ones included.
        best_epoch: Epoch (1-based) of the kept weights; 0 for statistical predictors.
        train_loss: Mean training loss per epoch (``TrainConfig.loss``: MAE or MSE of the
            scaled counts, or the Poisson NLL of the counts).
        val_loss: Validation loss per epoch, in the same terms.
        seconds_per_epoch: Wall time of each epoch run in this call.
        cpu_seconds_per_epoch: CPU seconds of the process in each of those epochs (empty when
            not measured).
        num_parameters: Trainable parameters (0 for statistical predictors).
        stopped_early: Whether early stopping ended training.
        out_of_time: Whether the time budget (``TrainConfig.time_budget_s``) ended training.
        resumed_from: Epoch resumed from (``None`` when not resumed).
        fit_seconds: Wall time of the whole ``fit`` call.
        micro_batch_size: Windows per forward/backward pass (a training batch larger than it
            was split; see ``TrainConfig.activation_budget_mb``); 0 for statistical predictors.
        train_seconds: Wall seconds of all training epochs, those run before a resume
            included (what ``TrainConfig.time_budget_s`` bounds); 0 for statistical predictors.
        train_cpu_seconds: CPU seconds of the training process (all its threads) over the same
            epochs, less sensitive to other load on the machine than the wall time (GPU time
            not included); None when not measured (a statistical predictor, a plug-in that does
            not record it, a resume from a checkpoint written without it).
    """

    name: str
    epochs: int = 0
    best_epoch: int = 0
    train_loss: tuple[float, ...] = ()
    val_loss: tuple[float, ...] = ()
    seconds_per_epoch: tuple[float, ...] = ()
    num_parameters: int = 0
    stopped_early: bool = False
    out_of_time: bool = False
    resumed_from: int | None = None
    fit_seconds: float = 0.0
    micro_batch_size: int = 0
    train_seconds: float = 0.0
    train_cpu_seconds: float | None = None
    cpu_seconds_per_epoch: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.epochs < 0 or self.best_epoch < 0 or self.best_epoch > self.epochs:
            raise ValueError(
                f"FitReport: best_epoch {self.best_epoch} must lie in 0..epochs ({self.epochs})"
            )
        if self.num_parameters < 0:
            raise ValueError(f"FitReport.num_parameters must be >= 0, got {self.num_parameters}")

    @property
    def mean_epoch_seconds(self) -> float:
        """Mean wall time per epoch of this call (0 when none ran)."""
        return float(np.mean(self.seconds_per_epoch)) if self.seconds_per_epoch else 0.0

    @property
    def stop_reason(self) -> str:
        """What ended the fit: ``"early stopping"``, ``"time budget"``, ``"epoch cap"`` (the
        epochs ran out first) or ``"-"`` for a statistical predictor (no epochs)."""
        if self.epochs == 0:
            return "-"
        if self.stopped_early:
            return "early stopping"
        if self.out_of_time:
            return "time budget"
        return "epoch cap"


def write_checkpoint(path: PathLike, payload: dict[str, Any]) -> None:
    """Write ``payload`` with ``torch.save`` atomically (temporary file, then rename)."""
    write_atomically(path, lambda handle: torch.save(payload, handle))


def read_checkpoint(path: PathLike, *, kind: str = "predictor") -> dict[str, Any]:
    """Read a checkpoint safely (``weights_only=True``) and check its format.

    Raises:
        ValueError: Missing, unreadable or corrupt file, wrong format version or kind; the
            message names the file.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"checkpoint {str(p)!r} does not exist")
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt file
        raise ValueError(f"checkpoint {str(p)!r} is corrupt or not a checkpoint ({err})") from err
    if not isinstance(payload, dict) or "format_version" not in payload:
        raise ValueError(
            f"checkpoint {str(p)!r} is not a predictors checkpoint (no format_version)"
        )
    if payload["format_version"] != FORMAT_VERSION:
        raise ValueError(
            f"checkpoint {str(p)!r} has format version {payload['format_version']!r}; this "
            f"version of predictors reads {FORMAT_VERSION}"
        )
    if payload.get("kind", "predictor") != kind:
        raise ValueError(
            f"checkpoint {str(p)!r} is a {payload.get('kind')!r} checkpoint; expected {kind!r}"
        )
    for key in ("name", "config", "signature", "state"):
        if key not in payload:
            raise ValueError(f"checkpoint {str(p)!r} lacks the key {key!r}")
    return payload


class Predictor(ABC):
    """A sector task-flow predictor (DESIGN 5).

    Attributes:
        name: Registry name (``"stgcn"``, ``"zero"``...); ``predictors.load`` dispatches on it.
        input_frames: Frames of history ``predict`` needs.
        horizon: Frames it forecasts (15 by default).
    """

    name: str
    input_frames: int = INPUT_FRAMES
    horizon: int = HORIZON

    def __init__(self) -> None:
        self.signature: DatasetSignature | None = None

    # ------------------------------------------------------------------ the interface
    @abstractmethod
    def fit(self, dataset: TaskFlowDataset, config: TrainConfig | None = None) -> FitReport:
        """Fit on ``dataset`` (chronological 7:2:1 split inside); returns what was done."""

    @abstractmethod
    def predict(self, history: TaskFlowDataset) -> Forecast:
        """Forecast the ``horizon`` frames after ``history``'s last frame.

        Args:
            history: Counts up to now; only its tail is used, its calendar gives the time.

        Returns:
            ``Forecast`` with mean ``>= 0`` and std ``> 0`` of shape ``(num_sectors, horizon)``,
            ``frame = history.num_frames``, ``frame_s = history.interval_s``.
        """

    @abstractmethod
    def config_dict(self) -> dict[str, Any]:
        """Keyword arguments of ``predictors.make`` that rebuild this (unfitted) predictor."""

    @abstractmethod
    def _state(self) -> dict[str, Any]:
        """Fitted state as plain types and tensors."""

    @abstractmethod
    def _restore(self, state: dict[str, Any], path: PathLike) -> None:
        """Restore the fitted state from ``_state``'s output (``path`` for messages)."""

    def save(self, path: PathLike) -> None:
        """Save config, data-set signature and fitted state to ``path`` (one file)."""
        signature = self._require_fitted()
        write_checkpoint(
            path,
            {
                "format_version": FORMAT_VERSION,
                "kind": "predictor",
                "name": self.name,
                "config": self.config_dict(),
                "signature": signature.to_dict(),
                "state": self._state(),
            },
        )

    @classmethod
    def load(cls, path: PathLike) -> Predictor:
        """Load a saved predictor; ``predictors.load(path)`` dispatches on the saved name.

        Raises:
            ValueError: Corrupt or mismatched file, or it holds a predictor of another class.
        """
        from predictors.registry import load as registry_load

        predictor = registry_load(path)
        if not isinstance(predictor, cls):
            raise ValueError(
                f"checkpoint {os.fspath(path)!r} holds a {type(predictor).__name__} "
                f"({predictor.name!r}), not a {cls.__name__}"
            )
        return predictor

    def describe(self) -> str | None:
        """A line on what this predictor does with the data set it was fitted on, for reports
        (e.g. the calendar bins of ``historical-average``); None when there is nothing to add."""
        return None

    # ------------------------------------------------------------------ helpers
    def predict_at(self, dataset: TaskFlowDataset, frames: Iterable[int]) -> np.ndarray:
        """Batched mean forecasts made at each of ``frames`` (history = frames before it).

        Returns:
            ``(len(frames), horizon, num_sectors)`` float64. This default calls ``predict`` on
            each slice; subclasses vectorise it.
        """
        out = [self.predict(dataset.slice_frames(0, int(f))).mean.T for f in frames]
        if not out:
            n = dataset.num_sectors
            return np.zeros((0, self.horizon, n))
        return np.stack(out)

    def forecasts_at(
        self, dataset: TaskFlowDataset, frames: Iterable[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Batched full forecasts (mean and std) made at each of ``frames``.

        The forecast at frame ``f`` sees only the frames before it: it equals
        ``predict(dataset.slice_frames(0, f))`` (tested). This default calls ``predict`` on each
        slice; subclasses vectorise it (one pass for a whole episode:
        :mod:`predictors.precomputed`).

        Returns:
            ``mean`` and ``std``, each ``(len(frames), num_sectors, horizon)`` float64.
        """
        out = [self.predict(dataset.slice_frames(0, int(f))) for f in frames]
        if not out:
            empty = np.zeros((0, dataset.num_sectors, self.horizon))
            return empty, empty.copy()
        return np.stack([f.mean for f in out]), np.stack([f.std for f in out])

    def _require_fitted(self) -> DatasetSignature:
        if self.signature is None:
            raise ValueError(f"{self.name} is not fitted; call fit(dataset) or load(path) first")
        return self.signature

    def _forecast(self, history: TaskFlowDataset, mean: np.ndarray, std: np.ndarray) -> Forecast:
        """``Forecast`` from mean/std # (num_sectors, horizon): clipped to >= 0 and >= MIN_STD."""
        return Forecast(
            mean=np.maximum(mean, 0.0),
            std=np.maximum(std, MIN_STD),
            frame=history.num_frames,
            frame_s=history.interval_s,
        )

    def __repr__(self) -> str:
        fitted = "fitted" if self.signature is not None else "unfitted"
        return f"<{type(self).__name__} {self.name!r} {fitted}>"


def forecast_split(
    predictor: Predictor,
    dataset: TaskFlowDataset,
    part: str = "test",
    *,
    lead: int = INPUT_FRAMES,
    max_windows: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forecasts of ``predictor`` over one part of the chronological split.

    Forecasts are made at frames ``f`` with ``part_start + lead <= f <= part_stop - horizon``,
    the same frames for every predictor (a predictor needing more history reads it from before
    the part: it is the past, known at forecast time).

    Returns:
        ``(frames (W,), y_true (W, horizon, N), y_pred (W, horizon, N))`` on the count scale.
    """
    from predictors.data import subsample_evenly

    bounds = split_bounds(dataset.num_frames)
    frames = forecast_frames(bounds, part, lead, predictor.horizon)
    frames = subsample_evenly(frames, max_windows)
    if frames.size == 0:
        raise ValueError(
            f"the {part} part of {dataset.name!r} (frames {bounds[part][0]}..{bounds[part][1] - 1})"
            f" is too short for {lead} input + {predictor.horizon} horizon frames"
        )
    index = frames[:, None] + np.arange(predictor.horizon)[None, :]  # (W, H)
    y_true = dataset.counts[index].astype(np.float64)  # (W, H, N)
    y_pred = predictor.predict_at(dataset, frames)
    return frames, y_true, y_pred


def evaluate(
    predictor: Predictor,
    dataset: TaskFlowDataset,
    part: str = "test",
    *,
    horizons: Iterable[int] = HORIZONS,
    max_windows: int | None = None,
) -> dict[int, dict[str, float]]:
    """MAE, RMSE, WMAPE per horizon of ``predictor`` on one part (test by default), unmasked."""
    _, y_true, y_pred = forecast_split(predictor, dataset, part, max_windows=max_windows)
    return horizon_metrics(y_true, y_pred, horizons)


def residual_std(
    predictor: Predictor, dataset: TaskFlowDataset, part: str = "val", max_windows: int = 2000
) -> np.ndarray:
    """Root mean squared error per sector and horizon frame on ``part`` # (num_sectors, horizon).

    Used as the uncertainty of the statistical predictors and as the aleatoric part of the
    learned ones.
    """
    from predictors.data import subsample_evenly

    frames = forecast_frames(
        split_bounds(dataset.num_frames), part, INPUT_FRAMES, predictor.horizon
    )
    frames = subsample_evenly(frames[frames >= predictor.input_frames], max_windows)
    if frames.size == 0:
        raise ValueError(
            f"{predictor.name}: no {part} window of {dataset.name!r} ({dataset.num_frames} frames) "
            f"has the {predictor.input_frames} frames of history it needs; use a longer data set"
        )
    index = frames[:, None] + np.arange(predictor.horizon)[None, :]  # (W, H)
    y_true = dataset.counts[index].astype(np.float64)  # (W, H, N)
    y_pred = predictor.predict_at(dataset, frames)
    return np.sqrt(np.mean((y_true - y_pred) ** 2, axis=0)).T
