"""``TrainConfig``: the training settings of the learned predictors, validated when built.

Kept apart from the training loop (:mod:`predictors.train`, which re-exports it) so that the
settings and their checks read at one sitting.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

__all__ = ["POINT_LOSSES", "RESUMABLE_FIELDS", "TrainConfig"]

# The point losses (predictors.losses): the paper's MAE, and two that fit the mean.
POINT_LOSSES = ("mae", "mse", "poisson")

# Fields that may differ between an interrupted run and its resumption (see predictors.train).
# The memory settings are among them: a run saved before they existed resumes, and a resumed
# run may split its batches otherwise (as a new device may round otherwise).
RESUMABLE_FIELDS = frozenset(
    {
        "epochs",
        "patience",
        "time_budget_s",
        "device",
        "progress",
        "mc_samples",
        "checkpoint_dir",
        "activation_budget_mb",
        "micro_batch_size",
    }
)
_DEVICE_PREFIXES = ("auto", "cpu", "cuda", "mps")


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (the paper's optimiser settings by default).

    Attributes:
        lr: Adam learning rate.
        weight_decay: Adam weight decay (L2).
        epochs: Maximum epochs.
        batch_size: Windows per batch (per optimiser step).
        micro_batch_size: Windows per forward/backward pass; a larger batch is split and its
            gradients summed (``None``: chosen from ``activation_budget_mb``).
        activation_budget_mb: MiB of activations one pass may save for its backward pass,
            measured on the model (:mod:`predictors.micro_batch`); a batch that would save more
            is split into micro-batches that fit (``None``: never split). The default, 640,
            keeps every preset and profile data set in one pass (the largest, D2STGNN on 29
            sectors, saves 576 MiB a batch: bit for bit as without a budget) and every model
            on 700 sectors under 3 GB of peak memory (1,024 let three of them reach 3.4 GB).
        grad_clip: Max gradient norm (``None``: no clipping).
        patience: Epochs without validation improvement before stopping.
        time_budget_s: Wall seconds of training after which no new epoch starts (``None``: no
            bound); at least one epoch always runs.
        max_windows: Keep at most this many training windows, evenly spread (small CPU runs).
        max_val_windows: Keep at most this many validation windows, evenly spread.
        seed: Seed of initialisation, shuffling and dropout.
        device: ``"auto"`` (CUDA when available, else CPU), ``"cpu"``, ``"cuda"``, ``"cuda:1"``.
        checkpoint_dir: Where ``last.pt`` / ``best.pt`` go (``None``: nothing written).
        mc_samples: MC-dropout samples for the forecast's uncertainty (0: none).
        loss: ``"mae"`` (L1) or ``"mse"`` on the scaled counts, or ``"poisson"`` (the
            Poisson NLL of the counts); :mod:`predictors.losses`.
        aux_weight: Weight of a model's ``aux_loss`` (e.g. TDTGCN's embedding reconstruction).
        std_weight: Weight of the Gaussian NLL that trains a model's ``std`` (0: not trained).
        progress: Show a progress bar (``None``: only when stderr is a terminal).
    """

    lr: float = 5e-4
    weight_decay: float = 1e-4
    epochs: int = 20
    batch_size: int = 64
    micro_batch_size: int | None = None
    activation_budget_mb: float | None = 640.0
    grad_clip: float | None = 5.0
    patience: int = 5
    time_budget_s: float | None = None
    max_windows: int | None = None
    max_val_windows: int | None = None
    seed: int = 0
    device: str = "auto"
    checkpoint_dir: str | None = None
    mc_samples: int = 4
    loss: str = "mae"
    progress: bool | None = None
    aux_weight: float = 1.0
    std_weight: float = 0.1

    def __post_init__(self) -> None:
        def positive(
            label: str, value: float | None, allow_none: bool = False, integer: bool = True
        ) -> None:
            if value is None:
                if allow_none:
                    return
                raise ValueError(f"TrainConfig.{label} must not be None")
            kinds: tuple[type, ...] = (int,) if integer else (int, float)
            if isinstance(value, bool) or not isinstance(value, kinds) or not value > 0:
                want = "an integer" if integer else "a number"
                raise ValueError(f"TrainConfig.{label} must be {want} > 0, got {value!r}")
            if not integer and not math.isfinite(value):
                raise ValueError(f"TrainConfig.{label} must be finite, got {value!r}")

        positive("lr", self.lr, integer=False)
        positive("epochs", self.epochs)
        positive("batch_size", self.batch_size)
        positive("micro_batch_size", self.micro_batch_size, allow_none=True)
        positive("activation_budget_mb", self.activation_budget_mb, allow_none=True, integer=False)
        positive("patience", self.patience)
        positive("time_budget_s", self.time_budget_s, allow_none=True, integer=False)
        positive("grad_clip", self.grad_clip, allow_none=True, integer=False)
        positive("max_windows", self.max_windows, allow_none=True)
        positive("max_val_windows", self.max_val_windows, allow_none=True)
        wd = self.weight_decay
        if isinstance(wd, bool) or not isinstance(wd, (int, float)) or not 0 <= wd < math.inf:
            raise ValueError(f"TrainConfig.weight_decay must be a number >= 0, got {wd!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"TrainConfig.seed must be an integer >= 0, got {self.seed!r}")
        ms = self.mc_samples
        if isinstance(ms, bool) or not isinstance(ms, int) or ms < 0:
            raise ValueError(f"TrainConfig.mc_samples must be an integer >= 0, got {ms!r}")
        for label in ("aux_weight", "std_weight"):
            w = getattr(self, label)
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0 <= w < math.inf:
                raise ValueError(f"TrainConfig.{label} must be a number >= 0, got {w!r}")
        if self.loss not in POINT_LOSSES:
            raise ValueError(
                f"TrainConfig.loss must be one of {', '.join(POINT_LOSSES)}, got {self.loss!r}"
            )
        if not isinstance(self.device, str) or not self.device.startswith(_DEVICE_PREFIXES):
            raise ValueError(
                f"TrainConfig.device must be 'auto', 'cpu' or 'cuda[:N]', got {self.device!r}"
            )
        if self.checkpoint_dir is not None:
            object.__setattr__(self, "checkpoint_dir", str(self.checkpoint_dir))
        if self.progress is not None and not isinstance(self.progress, bool):
            raise ValueError(f"TrainConfig.progress must be a bool or None, got {self.progress!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
