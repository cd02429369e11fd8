"""The fitted state of a ``NeuralPredictor`` as checkpoint tensors, and its checks on the way back.

A checkpoint's ``state`` (:mod:`predictors.base` writes the file around it) holds the model's
weights, the scaler, the adjacency the model was built with, and the validation RMSE and
model-std calibration of the forecast std (:mod:`predictors.neural_uncertainty`), all as CPU
tensors so that ``torch.load(..., weights_only=True)`` reads it back. :func:`fitted_state` writes
it; :func:`read_fitted_state` checks a saved one against its signature (feature flags, scaler
and adjacency shapes) and :func:`load_weights` the weights against the model rebuilt for it,
each failure naming the file and the difference. :func:`data_hash` fingerprints the data set a
training run resumes on. It is separate from :mod:`predictors.neural` because what a
checkpoint holds, and what makes one fit, is its own concern beside fitting and forecasting.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from predictors.base import DatasetSignature, PathLike
from predictors.features import FeatureSpec, Scaler
from warehouse_env.flow.formats import TaskFlowDataset

__all__ = ["RestoredState", "data_hash", "fitted_state", "load_weights", "read_fitted_state"]


def data_hash(dataset: TaskFlowDataset) -> str:
    """``"{frames}x{sectors}:{crc32}:{start_time}"`` of the counts (and extra features)."""
    crc = zlib.crc32(np.ascontiguousarray(dataset.counts).tobytes())
    if dataset.extra_features is not None:
        crc = zlib.crc32(np.ascontiguousarray(dataset.extra_features).tobytes(), crc)
    return f"{dataset.num_frames}x{dataset.num_sectors}:{crc:08x}:{dataset.start_time}"


def fitted_state(
    weights: dict[str, torch.Tensor],
    scaler: Scaler,
    adjacency: np.ndarray,
    resid: np.ndarray | None,
    std_scale: np.ndarray | None,
) -> dict[str, Any]:
    """The ``state`` of a checkpoint: CPU copies of everything, none sharing the predictor's.

    Args:
        weights: The model's state dict (or the best one of a training run).
        scaler: The fitted scaler.
        adjacency: The model's graph. # (num_sectors, num_sectors)
        resid: Validation RMSE per sector and horizon frame (None before it is measured).
            # (num_sectors, horizon)
        std_scale: Calibration of the model std (None without one). # (num_sectors, horizon)
    """
    return {
        "weights": {k: v.detach().cpu().clone() for k, v in weights.items()},
        "scaler": scaler.to_state(),
        "adjacency": torch.from_numpy(np.ascontiguousarray(adjacency)),
        "resid": None if resid is None else torch.from_numpy(resid.copy()),
        "std_scale": None if std_scale is None else torch.from_numpy(std_scale.copy()),
    }


@dataclass(frozen=True, eq=False)
class RestoredState:
    """A saved ``state`` read back and checked against its signature (weights not yet loaded).

    Attributes:
        spec: The input features the signature's flags give.
        scaler: The saved scaler. # (num_sectors, spec.num_scaled) mean and std
        adjacency: The saved graph, float32. # (num_sectors, num_sectors)
        weights: The saved state dict, for :func:`load_weights`.
        resid: Validation RMSE, float64 (None when not saved). # (num_sectors, horizon)
        std_scale: Model-std calibration, float64 (None when not saved). # (num_sectors, horizon)
    """

    spec: FeatureSpec
    scaler: Scaler
    adjacency: np.ndarray
    weights: dict[str, Any]
    resid: np.ndarray | None
    std_scale: np.ndarray | None


def read_fitted_state(
    state: dict[str, Any],
    signature: DatasetSignature,
    path: PathLike,
    *,
    input_frames: int,
    horizon: int,
) -> RestoredState:
    """Read a checkpoint's ``state`` and check it against its ``signature``.

    Args:
        state: The ``state`` of the checkpoint (:func:`fitted_state`'s output, read back).
        signature: The checkpoint's signature.
        path: The file, for messages.
        input_frames: The rebuilt predictor's history frames (from the saved config).
        horizon: Its horizon frames.

    Raises:
        ValueError: The signature disagrees with the config or its own feature flags, a key
            is missing, or the scaler or adjacency has the wrong shape; the message names the
            file.
    """
    sig = signature
    where = f"checkpoint {str(path)!r}"
    if (sig.input_frames, sig.horizon) != (input_frames, horizon):
        raise ValueError(
            f"{where}: signature has input_frames={sig.input_frames}, horizon={sig.horizon} "
            f"but its config {input_frames}, {horizon}"
        )
    spec = FeatureSpec(sig.num_extra, sig.time_of_day, sig.day_of_week)
    if spec.in_features != sig.in_features:
        raise ValueError(
            f"{where}: signature in_features={sig.in_features} disagrees with its feature "
            f"flags ({spec.in_features})"
        )
    try:
        scaler = Scaler.from_state(state["scaler"])
        adjacency = np.asarray(state["adjacency"], dtype=np.float32)
        weights = state["weights"]
    except (KeyError, ValueError) as err:
        raise ValueError(f"{where}: malformed state ({err})") from err
    if scaler.mean.shape != (sig.num_sectors, spec.num_scaled):
        raise ValueError(
            f"{where}: scaler has shape {scaler.mean.shape}; the signature says "
            f"({sig.num_sectors}, {spec.num_scaled})"
        )
    if adjacency.shape != (sig.num_sectors, sig.num_sectors):
        raise ValueError(
            f"{where}: adjacency has shape {adjacency.shape}; expected "
            f"({sig.num_sectors}, {sig.num_sectors})"
        )
    resid = state.get("resid")
    std_scale = state.get("std_scale")
    return RestoredState(
        spec=spec,
        scaler=scaler,
        adjacency=adjacency,
        weights=weights,
        resid=None if resid is None else np.asarray(resid, dtype=np.float64),
        std_scale=None if std_scale is None else np.asarray(std_scale, dtype=np.float64),
    )


def load_weights(
    model: nn.Module, weights: dict[str, Any], signature: DatasetSignature, path: PathLike
) -> None:
    """Load ``weights`` into ``model`` (built for ``signature``) and put it in eval mode.

    Raises:
        ValueError: The weights do not fit the model; the message names the file.
    """
    try:
        model.load_state_dict(weights)
    except RuntimeError as err:
        raise ValueError(
            f"checkpoint {str(path)!r}: the weights do not fit {type(model).__name__} built for "
            f"{signature.num_sectors} sectors, {signature.in_features} features: {err}"
        ) from err
    model.eval()
