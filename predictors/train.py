"""Training of the learned predictors: Adam, early stopping, checkpoints, resume.

The paper's settings (§V-B) are the defaults: Adam with learning rate 5e-4 and weight decay 1e-4
(dropout 0.3 is a field of each model's config). Gradients are clipped by norm; training stops
early when the validation loss has not improved for ``patience`` epochs, and the weights of the
best validation epoch are kept. ``time_budget_s`` bounds the wall time of training as well: no
epoch starts once the epochs run so far took that long (so every model of a comparison gets the
same time; the epochs it reached are in the report, and those, unlike the wall time, are
reproducible: the same seed and epoch count give the same weights).

Reproducibility: ``torch.manual_seed(seed)`` before the model is built, a seeded
``torch.Generator`` for the DataLoader's shuffling, and ``torch.use_deterministic_algorithms``
while training (restored afterwards), so two runs on CPU with the same seed give the same weights.

Checkpoints (when ``checkpoint_dir`` is set): ``last.pt`` after every epoch (weights, optimizer,
epoch, best validation loss and weights, early-stopping counter, loss history, training seconds
(which a resumed run counts against ``time_budget_s``), RNG states and the
run's identity: predictor name, config, scaler, data-set signature and a hash of the counts) and
``best.pt``, a predictor checkpoint loadable with ``predictors.load``. ``resume=True`` continues
from ``last.pt`` and ends with the same weights as an uninterrupted run; a ``last.pt`` of another
run (other data, model, config or signature) is refused with a message naming the file and what
differs. ``epochs``, ``patience``, ``time_budget_s``, ``device``, ``progress``, ``mc_samples``
``checkpoint_dir``, ``activation_budget_mb`` and ``micro_batch_size`` may change between the
interrupted and the resumed run (a ``last.pt`` written before the last two existed resumes).

Model outputs: a model returns either the ``(batch, H, N)`` tensor of scaled counts or a
:class:`ModelOutput` (or a dict with the same keys): ``mean`` (that tensor), optional ``std``
(``(batch, H, N)``, > 0, the model's own uncertainty in scaled units) and optional ``aux_loss``
(a scalar, e.g. the reconstruction term of the Gaussian-kernel embedding). The training loss is
then ``loss(mean, y) + aux_weight * aux_loss + std_weight * NLL(y | mean.detach(), std)``, where
NLL is the Gaussian negative log-likelihood; the mean is detached there so that the point
forecast is trained by the chosen loss alone and the NLL term shapes only the spread. The
reported training loss and the validation loss (early stopping) are ``loss(mean, y)`` alone, so
they compare across models trained with the same loss (:mod:`predictors.losses`).
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import torch
from torch import nn
from tqdm import tqdm

from predictors.base import FORMAT_VERSION, read_checkpoint, write_checkpoint
from predictors.data import PreparedData
from predictors.loaders import make_loader
from predictors.losses import PointLoss, make_point_loss
from predictors.micro_batch import choose_micro_batch, micro_batch_sizes, saved_bytes_per_window
from predictors.train_config import RESUMABLE_FIELDS, TrainConfig

__all__ = [
    "RESUMABLE_FIELDS",
    "ModelOutput",
    "TrainConfig",
    "TrainResult",
    "as_output",
    "resolve_device",
    "train_model",
]


class ModelOutput(NamedTuple):
    """What a model may return instead of a bare tensor (see the module docstring).

    Attributes:
        mean: Scaled counts. # (batch, horizon, nodes)
        std: The model's own uncertainty, > 0, scaled units, or None. # (batch, horizon, nodes)
        aux_loss: A scalar auxiliary loss added to the training loss, or None.
    """

    mean: torch.Tensor
    std: torch.Tensor | None = None
    aux_loss: torch.Tensor | None = None


def as_output(out: Any) -> ModelOutput:
    """Normalise a model's return value (tensor, :class:`ModelOutput` or dict) to ModelOutput.

    Raises:
        TypeError: Anything else.
    """
    if isinstance(out, ModelOutput):
        return out
    if isinstance(out, torch.Tensor):
        return ModelOutput(out)
    if isinstance(out, dict) and "mean" in out:
        return ModelOutput(out["mean"], out.get("std"), out.get("aux_loss"))
    raise TypeError(
        f"a model must return a tensor, a ModelOutput or a dict with 'mean'; got {type(out)}"
    )


@dataclass(frozen=True, eq=False)
class TrainResult:
    """Outcome of :func:`train_model` (the model holds the best weights afterwards)."""

    best_epoch: int
    best_val_loss: float
    epochs: int
    train_loss: tuple[float, ...]
    val_loss: tuple[float, ...]
    seconds_per_epoch: tuple[float, ...]  # wall seconds of each epoch run in this call
    stopped_early: bool
    resumed_from: int | None
    out_of_time: bool = False
    best_state: dict[str, torch.Tensor] = field(repr=False, default_factory=dict)
    micro_batch_size: int = 0  # windows per forward/backward pass used
    train_seconds: float = 0.0  # wall seconds of all epochs, those before a resume included
    # CPU seconds of the process (all its threads) over the same epochs, less sensitive to other
    # load than the wall time; None when resumed from a last.pt that lacks them.
    train_cpu_seconds: float | None = None
    cpu_seconds_per_epoch: tuple[float, ...] = ()  # CPU seconds of each epoch run in this call


def resolve_device(spec: str) -> torch.device:
    """``"auto"`` -> CUDA when available, else CPU; anything else as given (checked)."""
    if spec == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(spec)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {spec!r} was asked for but CUDA is not available")
    return device


@contextlib.contextmanager
def _deterministic() -> Iterator[None]:
    before = torch.are_deterministic_algorithms_enabled()
    warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(before, warn_only=warn_only)


def _loss_fn(kind: str, data: PreparedData) -> PointLoss:
    scaler = data.scaler
    return make_point_loss(kind, scaler.mean[:, 0], scaler.std[:, 0])


def _clone_state(model: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()}


def _evaluate_loss(
    model: nn.Module,
    data: PreparedData,
    part: str,
    config: TrainConfig,
    device: torch.device,
    micro: int,
) -> float:
    """Mean loss on ``part``'s windows; passes of 256 windows, or ``micro`` when the training
    batch had to be split (an eval pass saves nothing, but its largest tensors still grow
    with the windows)."""
    loss_fn = _loss_fn(config.loss, data)
    model.eval()
    total, count = 0.0, 0
    eval_batch = max(config.batch_size, 256) if micro >= config.batch_size else micro
    loader = make_loader(data.windows(part), eval_batch, shuffle=False, generator=None)
    with torch.no_grad():
        for x, y in loader:
            out = as_output(model(x.to(device))).mean
            total += float(loss_fn(out, y.to(device), reduction="sum").item())
            count += y.numel()
    return total / max(count, 1)


def _identity_differences(saved: dict[str, Any], current: dict[str, Any]) -> list[str]:
    diffs = []
    for key in sorted(set(saved) | set(current)):
        a, b = saved.get(key), current.get(key)
        if key == "config":
            a = {k: v for k, v in (a or {}).items() if k not in RESUMABLE_FIELDS}
            b = {k: v for k, v in (b or {}).items() if k not in RESUMABLE_FIELDS}
            for k in sorted(set(a) | set(b)):
                if a.get(k) != b.get(k):
                    diffs.append(f"config.{k}: saved {a.get(k)!r}, now {b.get(k)!r}")
            continue
        if key == "scaler":
            same = (
                a is not None
                and b is not None
                and all(
                    torch.equal(torch.as_tensor(a[k]), torch.as_tensor(b[k]))
                    for k in ("mean", "std")
                )
            )
            if not same:
                diffs.append("scaler: the training data differ")
            continue
        if a != b:
            diffs.append(f"{key}: saved {a!r}, now {b!r}")
    return diffs


def _backward(
    model: nn.Module,
    x: torch.Tensor,
    y: torch.Tensor,
    batch: int,
    config: TrainConfig,
    loss_fn: PointLoss,
    label: str,
    epoch: int,
) -> float:
    """Forward and backward of one (micro-)batch, its gradients added to the parameters'.

    The loss is weighted by ``len(y) / batch``, so the gradients of a batch's micro-batches
    sum to the gradient of the batch's mean loss (for a model without batch statistics:
    batch-norm layers normalise each micro-batch by its own statistics and update their running
    statistics once per micro-batch). Returns the unweighted main loss.
    """
    out = as_output(model(x))
    main = loss_fn(out.mean, y)
    loss = main
    if out.aux_loss is not None and config.aux_weight > 0:
        loss = loss + config.aux_weight * out.aux_loss
    if out.std is not None and config.std_weight > 0:
        nll = nn.functional.gaussian_nll_loss(out.mean.detach(), y, out.std.square(), eps=1e-6)
        loss = loss + config.std_weight * nll
    if not torch.isfinite(loss):
        raise ValueError(
            f"{label}: training loss became {loss.item()} in epoch {epoch + 1}; "
            "lower the learning rate or check the data"
        )
    if len(y) != batch:
        loss = loss * (len(y) / batch)
    loss.backward()
    return float(main.item())


def micro_batch_for(model: nn.Module, data: PreparedData, config: TrainConfig) -> int:
    """Windows per forward/backward pass: ``config.micro_batch_size``, else the largest that
    keeps the saved activations within ``config.activation_budget_mb`` (measured on ``model``
    with the first training windows; see :mod:`predictors.micro_batch`)."""
    if config.micro_batch_size is not None:
        return min(config.micro_batch_size, config.batch_size)
    if config.activation_budget_mb is None:
        return config.batch_size
    windows = data.windows("train")
    sample = [windows[i][0] for i in range(min(len(windows), 4))]
    if not sample:
        return config.batch_size
    per_window = saved_bytes_per_window(model, sample)
    return choose_micro_batch(config.batch_size, per_window, config.activation_budget_mb)


def train_model(
    model: nn.Module,
    data: PreparedData,
    config: TrainConfig,
    *,
    identity: dict[str, Any],
    make_best_checkpoint: Callable[[dict[str, torch.Tensor]], dict[str, Any]] | None = None,
    resume: bool = False,
    label: str = "train",
) -> TrainResult:
    """Train ``model`` on ``data``'s training windows with early stopping on validation loss.

    Args:
        model: Maps ``(batch, I, N, F)`` scaled inputs to ``(batch, H, N)`` scaled counts; built
            (and seeded) by the caller, on CPU.
        data: Prepared windows (training ones already subsampled).
        config: The settings.
        identity: What makes this run this run (name, config, signature, scaler, data hash);
            stored in ``last.pt`` and compared on resume.
        make_best_checkpoint: Builds the ``best.pt`` payload from the best weights.
        resume: Continue from ``checkpoint_dir/last.pt`` if it exists.
        label: Progress-bar label.

    Returns:
        The history; ``model`` holds the best weights (on the training device) afterwards.

    Raises:
        ValueError: ``resume`` without ``checkpoint_dir``, or a corrupt / mismatched ``last.pt``.
    """
    device = resolve_device(config.device)
    ckpt_dir = Path(config.checkpoint_dir) if config.checkpoint_dir else None
    if resume and ckpt_dir is None:
        raise ValueError("resume=True needs TrainConfig.checkpoint_dir (where last.pt lives)")
    model.to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    generator = torch.Generator()
    generator.manual_seed(config.seed)
    loader = make_loader(
        data.windows("train"), config.batch_size, shuffle=True, generator=generator
    )
    loss_fn = _loss_fn(config.loss, data)
    micro = micro_batch_for(model, data, config)

    epoch, bad_epochs, best_epoch, best_val = 0, 0, 0, math.inf
    train_hist: list[float] = []
    val_hist: list[float] = []
    best_state = _clone_state(model)
    stopped = False
    resumed_from: int | None = None
    spent_before = 0.0  # training seconds of the epochs run before a resume
    cpu_before: float | None = 0.0  # their CPU seconds (None: a last.pt without them)
    last_path = ckpt_dir / "last.pt" if ckpt_dir else None
    if resume and last_path is not None and last_path.exists():
        saved = read_checkpoint(last_path, kind="train-state")
        diffs = _identity_differences(saved["identity"], identity)
        if diffs:
            raise ValueError(
                f"cannot resume from {str(last_path)!r}: it belongs to another run; "
                + "; ".join(diffs)
            )
        try:
            model.load_state_dict(saved["state"])
            optimizer.load_state_dict(saved["optimizer"])
        except (RuntimeError, KeyError, ValueError) as err:
            raise ValueError(f"cannot resume from {str(last_path)!r}: {err}") from err
        epoch = int(saved["epoch"])
        bad_epochs = int(saved["bad_epochs"])
        best_epoch = int(saved["best_epoch"])
        best_val = float(saved["best_val"])
        train_hist = [float(v) for v in saved["train_loss"]]
        val_hist = [float(v) for v in saved["val_loss"]]
        best_state = {k: v.clone() for k, v in saved["best_state"].items()}
        stopped = bool(saved["stopped"])
        # A last.pt written before this field existed counts as no time spent.
        spent_before = float(saved.get("train_seconds", 0.0))
        saved_cpu = saved.get("train_cpu_seconds")
        cpu_before = None if saved_cpu is None else float(saved_cpu)
        generator.set_state(saved["rng"]["generator"])
        torch.set_rng_state(saved["rng"]["torch"])
        if device.type == "cuda" and saved["rng"].get("cuda") is not None:
            with contextlib.suppress(RuntimeError):
                torch.cuda.set_rng_state_all(saved["rng"]["cuda"])
        resumed_from = epoch

    show = config.progress if config.progress is not None else sys.stderr.isatty()
    seconds: list[float] = []
    cpu_seconds: list[float] = []
    cpu_total = cpu_before  # CPU seconds of every epoch so far (None: unknown, see cpu_before)
    out_of_time = False
    with _deterministic():
        while epoch < config.epochs and not stopped:
            # At least one epoch runs; a resumed run counts the time its earlier epochs took.
            if (
                config.time_budget_s is not None
                and (seconds or epoch > 0)
                and spent_before + sum(seconds) >= config.time_budget_s
            ):
                out_of_time = True
                break
            start, cpu_start = time.perf_counter(), time.process_time()
            model.train()
            running, seen = 0.0, 0
            bar = tqdm(
                loader,
                desc=f"{label} epoch {epoch + 1}/{config.epochs}",
                disable=not show,
                leave=False,
                file=sys.stderr,
                dynamic_ncols=True,
            )
            for x, y in bar:
                x, y = x.to(device), y.to(device)
                optimizer.zero_grad(set_to_none=True)
                sizes = micro_batch_sizes(len(y), micro)
                for xs, ys in zip(x.split(sizes), y.split(sizes), strict=True):
                    main = _backward(model, xs, ys, len(y), config, loss_fn, label, epoch)
                    running += main * len(ys)
                if config.grad_clip is not None:
                    nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
                optimizer.step()
                seen += len(y)
                bar.set_postfix(loss=f"{running / seen:.4f}")
            bar.close()
            epoch += 1
            train_hist.append(running / max(seen, 1))
            val = _evaluate_loss(model, data, "val", config, device, micro)
            val_hist.append(val)
            if val < best_val:
                best_val, best_epoch, bad_epochs = val, epoch, 0
                best_state = _clone_state(model)
                if ckpt_dir is not None and make_best_checkpoint is not None:
                    write_checkpoint(ckpt_dir / "best.pt", make_best_checkpoint(best_state))
            else:
                bad_epochs += 1
                stopped = bad_epochs >= config.patience
            seconds.append(time.perf_counter() - start)
            cpu_seconds.append(time.process_time() - cpu_start)
            cpu_total = None if cpu_total is None else cpu_total + cpu_seconds[-1]
            if last_path is not None:
                write_checkpoint(
                    last_path,
                    {
                        "format_version": FORMAT_VERSION,
                        "kind": "train-state",
                        "name": identity.get("name", label),
                        "config": identity.get("config", {}),
                        "signature": identity.get("signature", {}),
                        "state": _clone_state(model),
                        "identity": identity,
                        "optimizer": optimizer.state_dict(),
                        "epoch": epoch,
                        "bad_epochs": bad_epochs,
                        "best_epoch": best_epoch,
                        "best_val": best_val,
                        "train_loss": train_hist,
                        "val_loss": val_hist,
                        "best_state": best_state,
                        "stopped": stopped,
                        "train_seconds": spent_before + sum(seconds),
                        "train_cpu_seconds": cpu_total,
                        "rng": {
                            "generator": generator.get_state(),
                            "torch": torch.get_rng_state(),
                            "cuda": torch.cuda.get_rng_state_all()
                            if device.type == "cuda"
                            else None,
                        },
                    },
                )
    model.load_state_dict(best_state)
    return TrainResult(
        best_epoch=best_epoch,
        best_val_loss=best_val,
        epochs=epoch,
        train_loss=tuple(train_hist),
        val_loss=tuple(val_hist),
        seconds_per_epoch=tuple(seconds),
        cpu_seconds_per_epoch=tuple(cpu_seconds),
        stopped_early=stopped,
        resumed_from=resumed_from,
        out_of_time=out_of_time,
        best_state=best_state,
        micro_batch_size=micro,
        train_seconds=spent_before + sum(seconds),
        train_cpu_seconds=cpu_total,
    )
