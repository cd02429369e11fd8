"""Training: determinism, early stopping, checkpoints, resume, and a tiny batch overfitted.

A tiny model defined here (a linear layer over each sector's flattened window) stands in for
STGCN and Graph WaveNet, so the trainer is tested on its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

import predictors
from predictors.data import prepare
from predictors.neural import NeuralPredictor
from predictors.train import TrainConfig
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.flow.profiles import generate_dataset

torch.set_num_threads(1)


@dataclass(frozen=True)
class TinyConfig:
    dropout: float = 0.3
    hidden: int = 16

    def __post_init__(self) -> None:
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout!r}")


class TinyModel(nn.Module):
    """(batch, I, N, F) -> (batch, H, N): an MLP over each sector's flattened window."""

    def __init__(
        self,
        config: TinyConfig,
        num_nodes: int,
        in_features: int,
        input_frames: int,
        horizon: int,
        adjacency: np.ndarray,
    ) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(input_frames * in_features, config.hidden),
            nn.ReLU(),
            nn.Dropout(config.dropout),
            nn.Linear(config.hidden, horizon),
        )
        self.register_buffer("adjacency", torch.as_tensor(adjacency, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, i, n, f = x.shape
        flat = x.permute(0, 2, 1, 3).reshape(b, n, i * f)  # (B, N, I*F)
        return self.net(flat).transpose(1, 2)  # (B, H, N)


def tiny_factory(**config: object) -> NeuralPredictor:
    return NeuralPredictor.build("tiny", TinyModel, TinyConfig, **config)


predictors.register("tiny", tiny_factory, overwrite=True)

FAST = {"max_windows": 128, "max_val_windows": 128, "batch_size": 32, "progress": False}


@pytest.fixture(scope="module")
def small_data() -> TaskFlowDataset:
    return generate_dataset("synthetic-bb", days=1.0, seed=5)  # 2880 frames, 6 sectors


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["state"]


def test_train__same_seed_same_weights_on_cpu(small_data) -> None:
    a = predictors.make("tiny", epochs=2, seed=3, **FAST)
    b = predictors.make("tiny", epochs=2, seed=3, **FAST)
    a.fit(small_data)
    b.fit(small_data)
    assert isinstance(a, NeuralPredictor) and isinstance(b, NeuralPredictor)
    assert a.model is not None and b.model is not None
    for (ka, va), (kb, vb) in zip(
        a.model.state_dict().items(), b.model.state_dict().items(), strict=True
    ):
        assert ka == kb and torch.equal(va, vb)
    c = predictors.make("tiny", epochs=2, seed=4, **FAST)
    c.fit(small_data)
    assert c.model is not None
    assert not torch.equal(c.model.net[0].weight, a.model.net[0].weight)


def test_train__report_and_best_checkpoint_keep_the_best_validation_epoch(
    small_data, tmp_path
) -> None:
    model = predictors.make("tiny", epochs=3, checkpoint_dir=str(tmp_path), **FAST)
    report = model.fit(small_data)
    assert report.epochs == 3 and len(report.val_loss) == 3 and len(report.seconds_per_epoch) == 3
    assert report.best_epoch == int(np.argmin(report.val_loss)) + 1
    assert report.num_parameters == (12 * 3 * 16 + 16) + (16 * 15 + 15)
    assert (tmp_path / "last.pt").is_file() and (tmp_path / "best.pt").is_file()
    best = predictors.load(tmp_path / "best.pt")
    np.testing.assert_array_equal(best.predict(small_data).mean, model.predict(small_data).mean)


def test_train__early_stopping_stops_after_patience(small_data) -> None:
    # A learning rate of 0 never improves the validation loss after epoch 1.
    model = predictors.make("tiny", epochs=10, patience=2, lr=1e-12, **FAST)
    report = model.fit(small_data)
    assert report.stopped_early and report.epochs <= 4 and report.best_epoch <= 2


def test_train__resume_ends_with_the_weights_of_an_uninterrupted_run(small_data, tmp_path) -> None:
    whole, split = tmp_path / "whole", tmp_path / "split"
    predictors.make("tiny", epochs=2, checkpoint_dir=str(whole), **FAST).fit(small_data)
    predictors.make("tiny", epochs=1, checkpoint_dir=str(split), **FAST).fit(small_data)
    resumed = predictors.make("tiny", epochs=2, checkpoint_dir=str(split), **FAST)
    report = resumed.fit(small_data, resume=True)
    assert report.resumed_from == 1 and report.epochs == 2 and len(report.seconds_per_epoch) == 1
    a, b = _weights(whole / "last.pt"), _weights(split / "last.pt")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    full = predictors.load(whole / "best.pt")
    np.testing.assert_array_equal(full.predict(small_data).mean, resumed.predict(small_data).mean)


def test_train__resume_counts_the_earlier_epochs_against_the_time_budget(
    small_data, tmp_path
) -> None:
    first = predictors.make("tiny", epochs=2, checkpoint_dir=str(tmp_path), **FAST)
    spent = first.fit(small_data).train_seconds
    assert spent > 0 and torch.load(tmp_path / "last.pt")["train_seconds"] == spent
    # The budget was spent before the interruption: the resumed run starts no epoch.
    resumed = predictors.make(
        "tiny", epochs=5, checkpoint_dir=str(tmp_path), time_budget_s=spent / 2, **FAST
    )
    report = resumed.fit(small_data, resume=True)
    assert report.out_of_time and report.epochs == 2 and report.seconds_per_epoch == ()
    assert report.train_seconds == spent


def test_train__cpu_seconds_add_up_over_a_resume_and_are_unknown_from_an_old_checkpoint(
    small_data, tmp_path
) -> None:
    first = predictors.make("tiny", epochs=1, checkpoint_dir=str(tmp_path), **FAST)
    fresh = first.fit(small_data)
    before = fresh.train_cpu_seconds
    assert before is not None and before > 0
    assert len(fresh.cpu_seconds_per_epoch) == 1 and fresh.cpu_seconds_per_epoch[0] == before
    assert torch.load(tmp_path / "last.pt")["train_cpu_seconds"] == before
    report = predictors.make("tiny", epochs=2, checkpoint_dir=str(tmp_path), **FAST).fit(
        small_data, resume=True
    )
    assert report.train_cpu_seconds is not None and report.train_cpu_seconds > before
    assert torch.load(tmp_path / "last.pt")["train_cpu_seconds"] == report.train_cpu_seconds
    # A last.pt written before the field existed: the total is unknown, not a partial sum.
    state = torch.load(tmp_path / "last.pt")
    del state["train_cpu_seconds"]
    torch.save(state, tmp_path / "last.pt")
    old = predictors.make("tiny", epochs=3, checkpoint_dir=str(tmp_path), **FAST).fit(
        small_data, resume=True
    )
    assert old.epochs == 3 and old.train_cpu_seconds is None
    assert torch.load(tmp_path / "last.pt")["train_cpu_seconds"] is None


def test_train__resume_accepts_a_checkpoint_from_before_the_memory_settings(
    small_data, tmp_path
) -> None:
    predictors.make("tiny", epochs=1, checkpoint_dir=str(tmp_path), **FAST).fit(small_data)
    last = tmp_path / "last.pt"
    saved = torch.load(last, weights_only=True)
    assert "activation_budget_mb" in saved["identity"]["config"]
    for part in (saved["identity"]["config"], saved["config"]):
        part.pop("activation_budget_mb", None)  # as written before these settings existed
        part.pop("micro_batch_size", None)
    torch.save(saved, last)
    resumed = predictors.make(
        "tiny", epochs=2, checkpoint_dir=str(tmp_path), activation_budget_mb=512.0, **FAST
    )
    assert resumed.fit(small_data, resume=True).resumed_from == 1


def test_train__resume_refuses_another_runs_checkpoint(small_data, tmp_path) -> None:
    predictors.make("tiny", epochs=1, checkpoint_dir=str(tmp_path), **FAST).fit(small_data)
    other = predictors.make("tiny", epochs=2, lr=1e-3, checkpoint_dir=str(tmp_path), **FAST)
    with pytest.raises(ValueError, match=r"last\.pt.*another run.*config\.lr: saved 0\.0005"):
        other.fit(small_data, resume=True)
    more_data = generate_dataset("synthetic-bb", days=1.0, seed=6)
    same = predictors.make("tiny", epochs=2, checkpoint_dir=str(tmp_path), **FAST)
    with pytest.raises(ValueError, match="data: saved"):
        same.fit(more_data, resume=True)


def test_train__corrupt_checkpoint_names_the_file(small_data, tmp_path) -> None:
    (tmp_path / "last.pt").write_bytes(b"not a checkpoint")
    model = predictors.make("tiny", epochs=1, checkpoint_dir=str(tmp_path), **FAST)
    with pytest.raises(ValueError, match=r"last\.pt' is corrupt"):
        model.fit(small_data, resume=True)
    with pytest.raises(ValueError, match=r"best\.pt' does not exist"):
        predictors.load(tmp_path / "best.pt")
    with pytest.raises(ValueError, match=r"resume=True needs TrainConfig.checkpoint_dir"):
        predictors.make("tiny", epochs=1, **FAST).fit(small_data, resume=True)


def overfit_loss_drop(model: nn.Module, data: TaskFlowDataset, steps: int = 150) -> float:
    """Train on one batch of 8 windows; returns final loss / first loss."""
    prepared = prepare(data, max_windows=8)
    windows = prepared.windows("train")
    x = torch.stack([windows[i][0] for i in range(len(windows))])
    y = torch.stack([windows[i][1] for i in range(len(windows))])
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    model.train()
    first = last = 0.0
    for step in range(steps):
        optimizer.zero_grad()
        loss = nn.functional.mse_loss(model(x), y)
        loss.backward()
        optimizer.step()
        if step == 0:
            first = loss.item()
        last = loss.item()
    return last / first


def test_train__tiny_model_overfits_a_tiny_batch(small_data) -> None:
    torch.manual_seed(0)
    model = TinyModel(TinyConfig(dropout=0.0, hidden=64), 6, 3, 12, 15, np.eye(6))
    assert overfit_loss_drop(model, small_data) < 0.1


def test_train_config__bad_values_are_refused() -> None:
    with pytest.raises(ValueError, match=r"TrainConfig\.lr must be a number > 0"):
        TrainConfig(lr=0.0)
    with pytest.raises(ValueError, match="loss must be one of mae, mse, poisson"):
        TrainConfig(loss="huber")
    with pytest.raises(ValueError, match=r"TrainConfig\.epochs must be an integer > 0"):
        TrainConfig(epochs=0)
    with pytest.raises(ValueError, match="unknown option"):
        predictors.make("tiny", epocs=3)
    assert TrainConfig().lr == 5e-4 and TrainConfig().weight_decay == 1e-4


def test_train__time_budget_stops_before_the_next_epoch_and_says_so() -> None:
    data = generate_dataset("synthetic-bb", days=2, seed=0)
    model = predictors.make("stgcn")
    report = model.fit(
        data, TrainConfig(epochs=5, max_windows=64, max_val_windows=64, time_budget_s=1e-6)
    )
    assert report.epochs == 1 and report.out_of_time and not report.stopped_early
    with pytest.raises(ValueError, match=r"TrainConfig\.time_budget_s must be"):
        TrainConfig(time_budget_s=0.0)


def test_train__poisson_loss_fits_reproducibly_and_reports_the_nll(small_data, monkeypatch) -> None:
    import predictors.train as train_module
    from predictors.losses import make_point_loss

    kinds: list[str] = []
    real_loss_fn = train_module._loss_fn

    def spy(kind, data):  # type: ignore[no-untyped-def]
        kinds.append(kind)
        return real_loss_fn(kind, data)

    monkeypatch.setattr(train_module, "_loss_fn", spy)
    a = predictors.make("tiny", epochs=2, seed=3, loss="poisson", **FAST)
    b = predictors.make("tiny", epochs=2, seed=3, loss="poisson", **FAST)
    report = a.fit(small_data)
    b.fit(small_data)
    assert kinds and set(kinds) == {"poisson"}  # the trainer and its validation asked for it
    np.testing.assert_array_equal(a.predict(small_data).mean, b.predict(small_data).mean)
    # The reported validation loss is the Poisson NLL of the validation windows' counts.
    assert isinstance(a, NeuralPredictor) and a.model is not None and a.scaler is not None
    data = prepare(small_data, max_windows=128, max_val_windows=128)
    loss = make_point_loss("poisson", a.scaler.mean[:, 0], a.scaler.std[:, 0])
    x, y = (torch.stack(t) for t in zip(*data.windows("val"), strict=True))
    a.model.eval()
    with torch.no_grad():
        nll = float(loss(a.model(x), y))
    assert report.val_loss[report.best_epoch - 1] == pytest.approx(nll, rel=1e-4)
    mse = predictors.make("tiny", epochs=2, seed=3, loss="mse", **FAST).fit(small_data)
    assert report.val_loss != mse.val_loss
