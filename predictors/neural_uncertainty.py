"""The std of a ``NeuralPredictor``'s forecast: MC-dropout spread, validation error, model std.

The forecast std combines the model's own uncertainty and the noise it cannot predict
(:mod:`predictors.neural` states the rule): ``std = sqrt(std_mc² + rmse_val²)``, where
:func:`mc_dropout_std` is the spread of ``mc_samples`` forward passes with dropout on (batched
into one pass, seeded so a forecast is reproducible), and for a model with a std of its own the
``rmse_val`` term is replaced by that std calibrated on the validation windows
(:func:`std_calibration`, applied by :func:`unexplained_std`). It is separate from
:mod:`predictors.neural` because it is the arithmetic of the spread alone: the wrapper decides
when to run it, these functions what it gives.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from predictors.train import as_output

__all__ = ["MC_SEED", "mc_dropout_std", "std_calibration", "unexplained_std"]

MC_SEED = 12345  # the seed of every forecast's dropout passes


def mc_dropout_std(
    model: nn.Module, x: torch.Tensor, mc_samples: int, count_std: np.ndarray
) -> np.ndarray:
    """Spread of ``mc_samples`` dropout passes of ``model`` on ``x``, on the count scale.

    The passes run as one batch, under a forked RNG seeded with :data:`MC_SEED` (the caller's
    RNG is left as it was); only the dropout layers are put in training mode, batch-norm layers
    stay in eval mode, and every dropout layer is back in eval mode afterwards.

    Args:
        model: The model, in eval mode, under ``torch.no_grad``.
        x: One input window. # (1, input_frames, num_sectors, in_features)
        mc_samples: Passes (``>= 1``).
        count_std: The scaler's std of the counts. # (num_sectors,)

    Returns:
        # (horizon, num_sectors) float32
    """
    dropouts = [m for m in model.modules() if isinstance(m, nn.modules.dropout._DropoutNd)]
    devices = [x.device] if x.device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(MC_SEED)
        for m in dropouts:
            m.train()
        try:
            samples = as_output(model(x.expand(mc_samples, *x.shape[1:]))).mean.cpu().numpy()
        finally:
            for m in dropouts:
                m.eval()
    std: np.ndarray = samples.std(axis=0) * count_std  # (H, N)
    return std


def std_calibration(resid: np.ndarray, model_std: np.ndarray) -> np.ndarray:
    """``c = rmse_val / rms_val(std_model)`` per (sector, frame): NaN where the model's std is
    zero on every validation window (there ``rmse_val`` is kept).

    Args:
        resid: Validation RMSE. # (num_sectors, horizon)
        model_std: The model's std at the validation windows, counts. # (W, horizon, num_sectors)

    Returns:
        # (num_sectors, horizon)
    """
    rms = np.sqrt(np.mean(model_std**2, axis=0)).T  # (N, H) counts
    scale = np.full_like(rms, np.nan)
    ok = rms > 1e-12
    scale[ok] = resid[ok] / rms[ok]
    return scale


def unexplained_std(
    resid: np.ndarray, std_scale: np.ndarray | None, model_std: np.ndarray | None
) -> np.ndarray:
    """The std term beside the MC spread: the calibrated model std ``c · std_model`` where the
    calibration ``c`` is finite, ``rmse_val`` elsewhere and without a model std.

    Args:
        resid: Validation RMSE, transposed. # (..., horizon, num_sectors)
        std_scale: :func:`std_calibration`'s ``c`` (None without a model std).
            # (num_sectors, horizon)
        model_std: The model's std of the forecasts, counts (None without one).
            # (..., horizon, num_sectors)
    """
    if model_std is None or std_scale is None:
        return resid
    scale = std_scale.T  # (H, N)
    calibrated: np.ndarray = np.where(np.isfinite(scale), np.nan_to_num(scale) * model_std, resid)
    return calibrated
