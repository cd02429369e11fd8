"""``NeuralPredictor``: any spatio-temporal ``nn.Module`` behind the one predictor interface.

The wrapped model follows the contract of ``predictors.stgcn`` / ``predictors.graph_wavenet``::

    model = ModelClass(config, num_nodes, in_features, input_frames, horizon, adjacency)
    y = model(x)  # x: (batch, input_frames, num_nodes, in_features) float32, z-scored
                  # y: (batch, horizon, num_nodes) scaled counts

The predictor adds the data pipeline (:mod:`predictors.data`: 7:2:1 split, scaler fitted on the
training part, windows, optional time-of-day / day-of-week features), training
(:mod:`predictors.train`), forecasts and checkpoints.

**Adjacency**: the data set's ``adjacency`` when it has one; otherwise the complete graph
without self-loops, row-normalised, ``(1 - I) / (N - 1)`` (every sector equally linked to every
other, so the model's graph layers can still learn from all of them); for one sector the
identity ``[[1]]``. The matrix is passed as a float32 ``numpy`` array ``(N, N)`` and saved in
the checkpoint.

**Forecast**: the mean is the deterministic (eval-mode) output, back on the count scale and
clipped at 0. The std combines the model's own uncertainty and the noise it cannot predict:
``std = sqrt(std_mc² + rmse_val²)``, where ``std_mc`` is the spread of ``mc_samples`` forward
passes with dropout on (batched into one pass, seeded so a forecast is reproducible) and
``rmse_val`` the validation RMSE per sector and horizon frame. Batch-norm layers stay in eval
mode for the MC passes.

**Model uncertainty** (models that return a :class:`~predictors.train.ModelOutput` with ``std``,
e.g. TDTGCN's reverse-mapping mixture spread): the ``rmse_val`` term is replaced by the
calibrated model std, ``std = sqrt(std_mc² + (c · std_model)²)``, where ``std_model`` is the
model's std of this forecast on the count scale and ``c`` (per sector and horizon frame, fixed
after ``fit``) is ``rmse_val / sqrt(mean_val(std_model²))``: on the validation windows the
calibrated variance averages to the squared validation error, while each forecast keeps the
model's input-dependent shape (noisier history, wider spread). Where the model's std is zero on
all validation windows the ``rmse_val`` term is kept. (The arithmetic of the std:
:mod:`predictors.neural_uncertainty`.)

**Checkpoint** (one ``torch.save`` file, read with ``weights_only=True``): format version, name,
config (model config fields, training config, features), data-set signature (sectors, input
features, input frames, horizon, frame length, feature flags), and the state: weights, scaler,
adjacency and validation RMSE (:mod:`predictors.neural_state` writes and checks it). Loading into
another setting fails naming the file and the difference.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from predictors.base import (
    FORMAT_VERSION,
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
    check_history,
    forecast_frames,
    prepare,
    split_bounds,
    subsample_evenly,
)
from predictors.features import FeatureSpec, Scaler, frame_features
from predictors.graph_ops import default_adjacency, num_parameters
from predictors.inference import EXACT_EVAL_SECTORS, batched_outputs, eval_batch
from predictors.neural_state import data_hash, fitted_state, load_weights, read_fitted_state
from predictors.neural_uncertainty import mc_dropout_std, std_calibration, unexplained_std
from predictors.train import TrainConfig, as_output, train_model
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.types import Forecast

__all__ = ["DATA_OPTIONS", "NeuralPredictor", "default_adjacency", "num_parameters"]

DATA_OPTIONS = ("input_frames", "horizon", "time_of_day", "day_of_week")


def _tuples(value: Any) -> Any:
    return tuple(_tuples(v) for v in value) if isinstance(value, (list, tuple)) else value


class NeuralPredictor(Predictor):
    """A learned predictor: a model class and its config dataclass, wrapped.

    Args:
        name: Registry name (saved in checkpoints).
        model_cls: The ``nn.Module`` class (contract in the module docstring).
        model_config: An instance of its frozen config dataclass.
        train_config: Default training settings (``fit(config=...)`` overrides them).
        input_frames: History frames per forecast (12, the paper's).
        horizon: Frames forecast (15).
        time_of_day: Feed the time of day as an input feature.
        day_of_week: Feed the day of week as an input feature.
    """

    def __init__(
        self,
        name: str,
        model_cls: type[nn.Module],
        model_config: Any,
        train_config: TrainConfig | None = None,
        *,
        input_frames: int = INPUT_FRAMES,
        horizon: int = HORIZON,
        time_of_day: bool = True,
        day_of_week: bool = True,
    ) -> None:
        super().__init__()
        if not dataclasses.is_dataclass(model_config) or isinstance(model_config, type):
            raise ValueError(f"{name}: model_config must be a dataclass instance")
        for label, value in (("input_frames", input_frames), ("horizon", horizon)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: {label} must be an integer >= 1, got {value!r}")
        self.name = name
        self.model_cls = model_cls
        self.model_config = model_config
        self.train_config = train_config or TrainConfig()
        self.input_frames = input_frames
        self.horizon = horizon
        self.spec = FeatureSpec(0, bool(time_of_day), bool(day_of_week))
        self.model: nn.Module | None = None
        self._eval_chunk: int | None = None  # windows per forecast pass, measured once
        self.scaler: Scaler | None = None
        self.adjacency: np.ndarray | None = None
        self._resid: np.ndarray | None = None  # (num_sectors, horizon)
        self._std_scale: np.ndarray | None = None  # (num_sectors, horizon), model std -> counts
        self._has_std = False
        self.last_report: FitReport | None = None

    @classmethod
    def build(
        cls, name: str, model_cls: type[nn.Module], config_cls: type[Any], **kwargs: Any
    ) -> NeuralPredictor:
        """Split ``predictors.make`` keywords into model config, training config and features.

        Keywords naming a field of ``config_cls`` go to the model config, those of
        :class:`TrainConfig` to the training config (or pass ``train=TrainConfig(...)``), and
        ``input_frames``, ``horizon``, ``time_of_day``, ``day_of_week`` to the data pipeline.

        Raises:
            ValueError: An unknown keyword (the message lists the accepted ones), or a value the
                config dataclasses reject.
        """
        model_fields = {f.name for f in dataclasses.fields(config_cls)}
        train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
        train = kwargs.pop("train", None)
        if train is not None and not isinstance(train, TrainConfig):
            raise ValueError(f"{name}: train must be a TrainConfig, got {type(train).__name__}")
        unknown = sorted(set(kwargs) - model_fields - train_fields - set(DATA_OPTIONS))
        if unknown:
            raise ValueError(
                f"{name}: unknown option(s) {', '.join(unknown)}; accepted: model "
                f"{', '.join(sorted(model_fields))}; training {', '.join(sorted(train_fields))}; "
                f"data {', '.join(DATA_OPTIONS)}"
            )
        model_kw = {k: _tuples(v) for k, v in kwargs.items() if k in model_fields}
        train_kw = {k: v for k, v in kwargs.items() if k in train_fields}
        data_kw = {k: v for k, v in kwargs.items() if k in DATA_OPTIONS}
        if train is not None:
            train_config = dataclasses.replace(train, **train_kw) if train_kw else train
        else:
            train_config = TrainConfig(**train_kw)
        try:
            model_config = config_cls(**model_kw)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{name}: invalid model config: {err}") from err
        return cls(name, model_cls, model_config, train_config, **data_kw)

    # ------------------------------------------------------------------ model
    def _build_model(self, num_sectors: int, in_features: int, adjacency: np.ndarray) -> nn.Module:
        model = self.model_cls(
            self.model_config, num_sectors, in_features, self.input_frames, self.horizon, adjacency
        )
        if not isinstance(model, nn.Module):
            raise ValueError(f"{self.name}: {self.model_cls.__name__} did not build an nn.Module")
        return model

    @property
    def num_parameters(self) -> int:
        """Trainable parameters of the fitted model (0 before fit)."""
        return 0 if self.model is None else num_parameters(self.model)

    def _identity(self, config: TrainConfig, dataset: TaskFlowDataset) -> dict[str, Any]:
        assert self.signature is not None and self.scaler is not None
        return {
            "name": self.name,
            "config": self.config_dict(config),
            "signature": self.signature.to_dict(),
            "scaler": self.scaler.to_state(),
            "data": data_hash(dataset),
        }

    # ------------------------------------------------------------------ fit
    def fit(
        self, dataset: TaskFlowDataset, config: TrainConfig | None = None, *, resume: bool = False
    ) -> FitReport:
        """Train on the training part, early-stopped on the validation part.

        Args:
            dataset: The data set (split 7:2:1 chronologically inside).
            config: Training settings; the predictor's own ``train_config`` when None.
            resume: Continue from ``config.checkpoint_dir/last.pt`` when it exists.

        Returns:
            The report (epochs, losses, seconds per epoch, parameters).
        """
        start = time.perf_counter()
        cfg = config or self.train_config
        self.train_config = cfg
        data = prepare(
            dataset,
            input_frames=self.input_frames,
            horizon=self.horizon,
            time_of_day=self.spec.time_of_day,
            day_of_week=self.spec.day_of_week,
            max_windows=cfg.max_windows,
            max_val_windows=cfg.max_val_windows,
        )
        self.spec = data.spec
        adjacency = (
            dataset.adjacency
            if dataset.adjacency is not None
            else default_adjacency(dataset.num_sectors)
        )
        torch.manual_seed(cfg.seed)
        model = self._build_model(dataset.num_sectors, data.spec.in_features, adjacency)
        self._check_output(model, data)
        self.model, self.scaler, self.adjacency = model, data.scaler, adjacency
        self._eval_chunk = None
        self.signature = DatasetSignature(
            num_sectors=dataset.num_sectors,
            in_features=data.spec.in_features,
            input_frames=self.input_frames,
            horizon=self.horizon,
            interval_s=dataset.interval_s,
            time_of_day=data.spec.time_of_day,
            day_of_week=data.spec.day_of_week,
            num_extra=data.spec.num_extra,
        )
        self._resid = None
        self._std_scale = None

        def best_checkpoint(state: dict[str, torch.Tensor]) -> dict[str, Any]:
            return self._payload(weights=state)

        result = train_model(
            model,
            data,
            cfg,
            identity=self._identity(cfg, dataset),
            make_best_checkpoint=best_checkpoint,
            resume=resume,
            label=self.name,
        )
        if dataset.num_sectors > EXACT_EVAL_SECTORS and cfg.activation_budget_mb is not None:
            # The forecast passes hold a training micro-batch: measured already, not again.
            self._eval_chunk = min(result.micro_batch_size, cfg.batch_size)
        self._resid = residual_std(self, dataset, "val")
        self._std_scale = self._calibrate_std(dataset)
        if cfg.checkpoint_dir is not None:
            self.save(Path(cfg.checkpoint_dir) / "best.pt")
        report = FitReport(
            name=self.name,
            epochs=result.epochs,
            best_epoch=result.best_epoch,
            train_loss=result.train_loss,
            val_loss=result.val_loss,
            seconds_per_epoch=result.seconds_per_epoch,
            cpu_seconds_per_epoch=result.cpu_seconds_per_epoch,
            num_parameters=num_parameters(model),
            stopped_early=result.stopped_early,
            out_of_time=result.out_of_time,
            resumed_from=result.resumed_from,
            fit_seconds=time.perf_counter() - start,
            micro_batch_size=result.micro_batch_size,
            train_seconds=result.train_seconds,
            train_cpu_seconds=result.train_cpu_seconds,
        )
        self.last_report = report
        return report

    def _check_output(self, model: nn.Module, data: Any) -> None:
        x, _ = data.windows("train")[0]
        model.eval()
        with torch.no_grad():
            res = as_output(model(x[None]))
        y = res.mean
        self._has_std = res.std is not None
        want = (1, self.horizon, data.dataset.num_sectors)
        if tuple(y.shape) != want:
            raise ValueError(
                f"{self.name}: the model maps input {tuple(x[None].shape)} to {tuple(y.shape)}; "
                f"expected (batch, horizon, num_sectors) = {want}"
            )

    # ------------------------------------------------------------------ predict
    def _device(self) -> torch.device:
        assert self.model is not None
        for p in self.model.parameters():
            return p.device
        return torch.device("cpu")

    def _check(self, dataset: TaskFlowDataset) -> DatasetSignature:
        sig = self._require_fitted()
        check_history(
            dataset,
            name=self.name,
            num_sectors=sig.num_sectors,
            interval_s=sig.interval_s,
            needed=self.input_frames,
            num_extra=sig.num_extra,
        )
        return sig

    def _calibrate_std(
        self, dataset: TaskFlowDataset, max_windows: int = 2000
    ) -> np.ndarray | None:
        """``c = rmse_val / rms_val(std_model)`` per (sector, frame); None without a model std."""
        assert self._resid is not None
        if not self._has_std:
            return None
        bounds = split_bounds(dataset.num_frames)
        frames = forecast_frames(bounds, "val", INPUT_FRAMES, self.horizon)
        frames = subsample_evenly(frames[frames >= self.input_frames], max_windows)
        _, std = self._outputs_at(dataset, frames)
        if std is None:
            return None
        return std_calibration(self._resid, std)

    def predict(self, history: TaskFlowDataset) -> Forecast:
        """Forecast the next ``horizon`` frames from the last ``input_frames`` of ``history``."""
        self._check(history)
        assert self.model is not None and self.scaler is not None
        T = history.num_frames
        feats = frame_features(history, T - self.input_frames, T, self.spec, self.scaler)
        x = torch.from_numpy(feats)[None].to(self._device())  # (1, I, N, F)
        model = self.model
        with torch.no_grad():
            model.eval()
            out = as_output(model(x))
            mean_scaled = out.mean[0].cpu().numpy()  # (H, N)
            model_std = None if out.std is None else out.std[0].cpu().numpy()  # (H, N) scaled
            mc_samples = self.train_config.mc_samples
            if mc_samples > 0:
                mc_std = mc_dropout_std(model, x, mc_samples, self.scaler.std[:, 0])  # (H, N)
            else:
                mc_std = np.zeros_like(mean_scaled)
        mean = self.scaler.inverse_counts(mean_scaled).astype(np.float64)  # (H, N)
        resid = self._resid.T if self._resid is not None else np.zeros_like(mean)  # (H, N)
        own = None if model_std is None else model_std.astype(np.float64) * self.scaler.std[:, 0]
        resid = unexplained_std(resid, self._std_scale, own)  # (H, N) counts
        std = np.sqrt(mc_std.astype(np.float64) ** 2 + resid**2)
        return self._forecast(history, mean.T, std.T)

    def predict_at(self, dataset: TaskFlowDataset, frames: Iterable[int]) -> np.ndarray:
        """Batched eval-mode means at ``frames`` # -> (W, horizon, num_sectors) float64."""
        return self._outputs_at(dataset, frames)[0]

    def forecasts_at(
        self, dataset: TaskFlowDataset, frames: Iterable[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """``predict`` at each of ``frames`` in batched forward passes: mean and std
        # (W, N, H) each. With ``mc_samples > 0`` (seeded dropout passes per forecast) it falls
        back to one ``predict`` per frame, so that every forecast stays reproducible."""
        if self.train_config.mc_samples > 0:
            return super().forecasts_at(dataset, frames)
        assert self.scaler is not None
        mean, model_std = self._outputs_at(dataset, frames)  # (W, H, N) counts
        resid = self._resid.T if self._resid is not None else np.zeros(mean.shape[1:])
        std = unexplained_std(np.broadcast_to(resid, mean.shape), self._std_scale, model_std)
        mean = np.transpose(mean, (0, 2, 1))
        std = np.maximum(np.transpose(np.abs(std), (0, 2, 1)), MIN_STD)
        return np.maximum(mean, 0.0), std

    def _outputs_at(
        self, dataset: TaskFlowDataset, frames: Iterable[int]
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Eval-mode means and model stds (counts; None without one) # (W, horizon, N) each."""
        self._check(dataset)
        assert self.model is not None and self.scaler is not None
        if self._eval_chunk is None:
            first = frame_features(dataset, 0, self.input_frames, self.spec, self.scaler)
            window = torch.from_numpy(first).to(self._device())  # (I, N, F)
            budget = self.train_config.activation_budget_mb
            self._eval_chunk = eval_batch(self.model, window, dataset.num_sectors, budget)
        return batched_outputs(
            self.model,
            dataset,
            frames,
            input_frames=self.input_frames,
            horizon=self.horizon,
            spec=self.spec,
            scaler=self.scaler,
            device=self._device(),
            name=self.name,
            chunk=self._eval_chunk,
        )

    # ------------------------------------------------------------------ persistence
    def config_dict(self, train: TrainConfig | None = None) -> dict[str, Any]:
        cfg = (train or self.train_config).to_dict()
        model_cfg = dataclasses.asdict(self.model_config)
        return {
            **model_cfg,
            **cfg,
            "input_frames": self.input_frames,
            "horizon": self.horizon,
            "time_of_day": self.spec.time_of_day,
            "day_of_week": self.spec.day_of_week,
        }

    def _state(self, weights: dict[str, torch.Tensor] | None = None) -> dict[str, Any]:
        assert self.model is not None and self.scaler is not None and self.adjacency is not None
        state = weights if weights is not None else self.model.state_dict()
        return fitted_state(state, self.scaler, self.adjacency, self._resid, self._std_scale)

    def _payload(self, weights: dict[str, torch.Tensor] | None = None) -> dict[str, Any]:
        sig = self._require_fitted()
        return {
            "format_version": FORMAT_VERSION,
            "kind": "predictor",
            "name": self.name,
            "config": self.config_dict(),
            "signature": sig.to_dict(),
            "state": self._state(weights),
        }

    def _restore(self, state: dict[str, Any], path: PathLike) -> None:
        sig = self._require_fitted()
        restored = read_fitted_state(
            state, sig, path, input_frames=self.input_frames, horizon=self.horizon
        )
        self.spec = restored.spec
        model = self._build_model(sig.num_sectors, sig.in_features, restored.adjacency)
        load_weights(model, restored.weights, sig, path)
        self.model, self.scaler, self.adjacency = model, restored.scaler, restored.adjacency
        self._eval_chunk = None
        self._resid = restored.resid
        self._std_scale = restored.std_scale
