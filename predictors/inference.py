"""Batched eval-mode forecasts of a trained spatio-temporal model at many frames.

:func:`batched_outputs` is what ``NeuralPredictor.predict_at`` / ``forecasts_at`` run: the
features of the frames' span computed once, the input windows gathered from them, and the model
called on passes of :func:`eval_batch` windows: 512 up to :data:`EXACT_EVAL_SECTORS` sectors
(every preset and profile, as before), and beyond that as many as a training micro-batch holds
(:mod:`predictors.micro_batch`: the windows whose saved activations fit the training budget),
so that a 700-sector model forecasts within the memory it trains in.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import torch
from torch import nn

from predictors.features import FeatureSpec, Scaler, frame_features
from predictors.micro_batch import choose_micro_batch, saved_bytes_per_window
from predictors.train import ModelOutput, as_output
from warehouse_env.flow.formats import TaskFlowDataset

__all__ = ["EXACT_EVAL_SECTORS", "batched_outputs", "eval_batch"]

_EVAL_BATCH = 512
# Up to this many sectors a forecast pass takes 512 windows whatever the model: every preset
# (<= 29 sectors) and profile (24) forecasts as it always has.
EXACT_EVAL_SECTORS = 32


def eval_batch(
    model: nn.Module, window: torch.Tensor, num_sectors: int, budget_mb: float | None
) -> int:
    """Windows per forecast pass: 512 up to :data:`EXACT_EVAL_SECTORS` sectors or without a
    budget, else the training micro-batch of ``budget_mb`` (measured on ``model`` with
    ``window``, one ``(I, N, F)`` input), at most 512 and at least 1."""
    if num_sectors <= EXACT_EVAL_SECTORS or budget_mb is None:
        return _EVAL_BATCH
    return choose_micro_batch(_EVAL_BATCH, saved_bytes_per_window(model, [window]), budget_mb)


def batched_outputs(
    model: nn.Module,
    dataset: TaskFlowDataset,
    frames: Iterable[int],
    *,
    input_frames: int,
    horizon: int,
    spec: FeatureSpec,
    scaler: Scaler,
    device: torch.device,
    name: str,
    chunk: int | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Eval-mode means and model stds at ``frames``, on the count scale.

    Args:
        model: The trained model (put in eval mode here).
        dataset: The history; each forecast at frame ``f`` reads frames ``f - input_frames``
            to ``f - 1``.
        frames: Forecast frames, each in ``[input_frames, dataset.num_frames]``.
        input_frames: Input window length.
        horizon: Forecast frames per window.
        spec: The model's input features.
        scaler: The fitted scaler.
        device: Where the model lives.
        name: The predictor's name, for errors.
        chunk: Windows per pass (None: 512).

    Returns:
        ``(mean, std)``, each ``(W, horizon, N)`` float64 counts; ``std`` is None when the
        model has no std output. The mean is clipped at 0.

    Raises:
        ValueError: A frame outside the history, naming it.
    """
    f = np.asarray(list(frames) if not isinstance(frames, np.ndarray) else frames, np.int64)
    if f.size == 0:
        return np.zeros((0, horizon, dataset.num_sectors)), None
    if f.min() < input_frames or f.max() > dataset.num_frames:
        bad = int(f.min()) if f.min() < input_frames else int(f.max())
        raise ValueError(
            f"forecast frame {bad}: history has {min(bad, dataset.num_frames)} frames; "
            f"{name} needs {input_frames} (and at most {dataset.num_frames})"
        )
    lo, hi = int(f.min()) - input_frames, int(f.max())
    feats = torch.from_numpy(frame_features(dataset, lo, hi, spec, scaler))
    offsets = torch.arange(input_frames)
    out: list[np.ndarray] = []
    stds: list[np.ndarray] = []
    model.eval()
    with torch.no_grad():
        chunk = chunk or _EVAL_BATCH
        for i in range(0, len(f), chunk):
            starts = torch.from_numpy(f[i : i + chunk] - input_frames - lo)
            x = feats[starts[:, None] + offsets[None, :]]  # (B, I, N, F)
            res: ModelOutput = as_output(model(x.to(device)))
            out.append(res.mean.cpu().numpy())
            if res.std is not None:
                stds.append(res.std.cpu().numpy())
    scaled = np.concatenate(out, axis=0)  # (W, H, N)
    mean = np.maximum(scaler.inverse_counts(scaled).astype(np.float64), 0.0)
    if len(stds) != len(out):
        return mean, None
    std = np.concatenate(stds, axis=0).astype(np.float64) * scaler.std[:, 0]
    return mean, std  # (W, H, N) counts
