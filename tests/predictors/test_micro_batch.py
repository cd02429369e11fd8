"""Micro-batches: activation bytes measured by hand, the split's gradients equal the batch's,
and a batch that fits trains bit for bit as without the probe."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

import predictors
from predictors.micro_batch import (
    choose_micro_batch,
    micro_batch_sizes,
    saved_bytes,
    saved_bytes_per_window,
)
from predictors.train import TrainConfig
from tests.predictors.test_train import FAST, TinyConfig, TinyModel
from warehouse_env.flow.profiles import generate_dataset

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def small_data():
    return generate_dataset("synthetic-bb", days=1.0, seed=5)  # 2880 frames, 6 sectors


def _linear_tanh() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(3, 5), nn.Tanh())


def test_saved_bytes__counts_the_input_and_the_tanh_output_not_the_weights() -> None:
    # Linear saves its input (B x 3 floats; its weight is a parameter, not counted) and tanh
    # its output (B x 5 floats): 4 bytes x (3 + 5) = 32 bytes per row.
    model = _linear_tanh()
    assert saved_bytes(model, torch.randn(4, 3)) == 4 * 32
    assert saved_bytes(model, torch.randn(2, 3)) == 2 * 32


def test_saved_bytes_per_window__is_the_growth_per_window_and_leaves_the_model_alone() -> None:
    model = _linear_tanh()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    window = torch.randn(3)
    rng_before = torch.get_rng_state()
    assert saved_bytes_per_window(model, [window]) == 32.0
    assert torch.equal(torch.get_rng_state(), rng_before)
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())
    with pytest.raises(ValueError, match="at least one window"):
        saved_bytes_per_window(model, [])


def test_saved_bytes_per_window__batch_norm_running_stats_and_rng_untouched() -> None:
    torch.manual_seed(1)
    model = nn.Sequential(nn.Conv2d(2, 4, 1), nn.BatchNorm2d(4), nn.Dropout(0.5))
    model.train()
    mean = model[1].running_mean.clone()
    window = torch.randn(2, 3, 5)
    rng = torch.get_rng_state()
    saved_bytes_per_window(model, [window])
    assert torch.equal(model[1].running_mean, mean)
    assert int(model[1].num_batches_tracked) == 0
    assert torch.equal(torch.get_rng_state(), rng)


def test_choose_micro_batch__largest_that_fits_the_budget() -> None:
    per_window = 100 * 2**10  # 100 KiB
    assert choose_micro_batch(64, per_window, 1.0) == 10  # 1 MiB / 100 KiB = 10.24
    assert choose_micro_batch(8, per_window, 1.0) == 8  # the whole batch fits
    assert choose_micro_batch(64, per_window, 0.01) == 1  # never below one window
    assert choose_micro_batch(64, per_window, None) == 64  # no budget: no split


def test_micro_batch_sizes__fewest_passes_as_even_as_can_be() -> None:
    assert micro_batch_sizes(64, 31) == [22, 21, 21]  # not 31 + 31 + 2
    assert micro_batch_sizes(64, 10) == [10, 9, 9, 9, 9, 9, 9]  # 7 passes, as 64 / 10 needs
    assert micro_batch_sizes(51, 31) == [26, 25]
    assert micro_batch_sizes(64, 64) == [64] and micro_batch_sizes(5, 64) == [5]
    assert micro_batch_sizes(3, 1) == [1, 1, 1]
    for batch in range(1, 70):
        for micro in range(1, 70):
            sizes = micro_batch_sizes(batch, micro)
            assert sum(sizes) == batch and max(sizes) <= micro
            assert len(sizes) == -(-batch // micro) and max(sizes) - min(sizes) <= 1


def test_micro_batch_sizes__rejects_an_empty_batch_or_pass() -> None:
    with pytest.raises(ValueError, match=r"batch and micro must be >= 1, got batch=0, micro=4"):
        micro_batch_sizes(0, 4)
    with pytest.raises(ValueError, match=r"batch and micro must be >= 1, got batch=4, micro=0"):
        micro_batch_sizes(4, 0)


def test_train__passes_are_the_even_micro_batch_sizes(small_data, monkeypatch) -> None:
    import predictors.train as trainer

    seen: list[int] = []
    original = trainer._backward

    def recording(model, x, *args, **kwargs):
        seen.append(len(x))
        return original(model, x, *args, **kwargs)

    monkeypatch.setattr(trainer, "_backward", recording)
    _fit(small_data, micro_batch_size=FAST["batch_size"] // 2 + 1)
    expected = micro_batch_sizes(FAST["batch_size"], FAST["batch_size"] // 2 + 1)
    assert len(expected) == 2 and expected[0] - expected[1] <= 1
    assert seen[:2] == expected  # the first batch is a whole one


def test_train_config__micro_batch_options_are_validated() -> None:
    with pytest.raises(ValueError, match=r"TrainConfig\.micro_batch_size must be an integer > 0"):
        TrainConfig(micro_batch_size=0)
    with pytest.raises(ValueError, match=r"TrainConfig\.activation_budget_mb must be a number > 0"):
        TrainConfig(activation_budget_mb=-1.0)
    assert TrainConfig(activation_budget_mb=None).activation_budget_mb is None


def _fit(data, **options):
    predictor = predictors.make("tiny", epochs=2, **{**FAST, **options})
    report = predictor.fit(data)
    return report, predictor.model.state_dict()


def test_train__a_batch_that_fits_trains_bit_for_bit_as_with_no_budget(small_data) -> None:
    report, default = _fit(small_data)
    unbounded_report, unbounded = _fit(small_data, activation_budget_mb=None)
    assert report.micro_batch_size == unbounded_report.micro_batch_size == FAST["batch_size"]
    assert report.train_loss == unbounded_report.train_loss
    assert all(torch.equal(default[k], unbounded[k]) for k in default)


def test_train__micro_batches_sum_to_the_batch_gradient(small_data) -> None:
    # Without dropout or batch statistics the split changes only the summation order.
    whole_report, whole = _fit(small_data, dropout=0.0, activation_budget_mb=None)
    split_report, split = _fit(small_data, dropout=0.0, micro_batch_size=5)
    assert split_report.micro_batch_size == 5
    np.testing.assert_allclose(split_report.train_loss, whole_report.train_loss, rtol=1e-5)
    for key in whole:
        torch.testing.assert_close(split[key], whole[key], rtol=1e-5, atol=1e-6)


def test_train__budget_splits_the_batch_by_the_measured_bytes(small_data) -> None:
    # The tiny model saves a few KiB per window; a budget of 4 windows' worth splits a batch
    # of 32 into micro-batches of 4.
    model = TinyModel(TinyConfig(), 6, 3, 12, 15, np.eye(6))
    x = torch.zeros(12, 6, 3)
    per_window = saved_bytes_per_window(model, [x])
    budget_mb = 4.5 * per_window / 2**20
    report, _ = _fit(small_data, activation_budget_mb=budget_mb)
    assert report.micro_batch_size == 4
    assert np.isfinite(report.train_loss).all()


def test_eval_batch__512_windows_up_to_32_sectors_then_a_training_micro_batch() -> None:
    from predictors.inference import EXACT_EVAL_SECTORS, eval_batch

    model = _linear_tanh()  # 32 bytes per window (by hand above)
    window = torch.randn(3)
    assert eval_batch(model, window, EXACT_EVAL_SECTORS, 1e-6) == 512  # presets: as before
    assert eval_batch(model, window, 700, None) == 512  # no budget
    assert eval_batch(model, window, 700, 320 / 2**20) == 10  # 320 bytes / 32 per window
    assert eval_batch(model, window, 700, 1.0) == 512  # never above 512


@pytest.mark.parametrize(
    "name", ["stgcn", "graph-wavenet", "ddstgcn", "stsgcn", "d2stgnn", "tdtgcn"]
)
def test_default_budget__keeps_a_29_sector_batch_of_64_in_one_pass(name) -> None:
    # The largest preset has 29 sectors: its batches must not be split (bit for bit as before).
    from benchmarks.perf.predictors import random_dataset
    from predictors.data import prepare

    dataset = random_dataset(29, 300, 30.0, 6, 0)
    predictor = predictors.make(name, device="cpu", progress=False)
    data = prepare(dataset, input_frames=predictor.input_frames, horizon=predictor.horizon)
    torch.manual_seed(0)
    model = predictor._build_model(29, data.spec.in_features, dataset.adjacency)
    windows = data.windows("train")
    per_window = saved_bytes_per_window(model, [windows[i][0] for i in range(4)])
    budget = TrainConfig().activation_budget_mb
    assert budget is not None
    assert choose_micro_batch(64, per_window, budget) == 64
