"""The data pipeline: split, scaler, features, windows and input errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictors.data import (
    load_dataset,
    prepare,
    split_bounds,
    subsample_evenly,
    window_starts,
)
from predictors.features import FeatureSpec, Scaler, frame_features
from predictors.loaders import WindowDataset
from warehouse_env.flow.formats import TaskFlowDataset, save_csv, save_npz

torch.set_num_threads(1)


def _dataset(counts: np.ndarray, interval_s: float = 600.0) -> TaskFlowDataset:
    return TaskFlowDataset(name="hand", counts=counts, interval_s=interval_s)


def test_windows__indices_match_hand_example() -> None:
    # 20 frames, 12 inputs, 3 targets: windows start at 0..5 (5 + 12 + 3 = 20).
    starts = window_starts(20, 12, 3)
    assert starts.tolist() == [0, 1, 2, 3, 4, 5]
    features = torch.arange(20, dtype=torch.float32).reshape(20, 1, 1)  # frame t holds t
    targets = torch.arange(20, dtype=torch.float32).reshape(20, 1) + 100.0
    windows = WindowDataset(features, targets, starts, 12, 3)
    x, y = windows[2]
    assert x[:, 0, 0].tolist() == list(range(2, 14))
    assert y[:, 0].tolist() == [114.0, 115.0, 116.0]
    assert len(windows) == 6
    assert window_starts(20, 12, 3, start=3, stop=19).tolist() == [3, 4]
    assert window_starts(14, 12, 3).size == 0


def test_windows__items_are_views_into_one_tensor() -> None:
    features = torch.zeros(50, 2, 3)
    targets = torch.zeros(50, 2)
    x, y = WindowDataset(features, targets, window_starts(50, 12, 15), 12, 15)[7]
    assert x.untyped_storage().data_ptr() == features.untyped_storage().data_ptr()
    assert y.untyped_storage().data_ptr() == targets.untyped_storage().data_ptr()


def test_split__is_chronological_7_2_1() -> None:
    assert split_bounds(100) == {"train": (0, 70), "val": (70, 90), "test": (90, 100)}
    assert split_bounds(1000)["val"] == (700, 900)


def test_scaler__never_sees_validation_or_test_frames() -> None:
    rng = np.random.default_rng(0)
    counts = rng.poisson(1.0, size=(400, 3)).astype(np.float32)
    changed = counts.copy()
    changed[280:] = 1000.0  # validation and test frames only
    data_a = prepare(_dataset(counts), time_of_day=False, day_of_week=False)
    data_b = prepare(_dataset(changed), time_of_day=False, day_of_week=False)
    np.testing.assert_allclose(data_a.scaler.mean[:, 0], counts[:280].mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(data_a.scaler.std[:, 0], counts[:280].std(axis=0), rtol=1e-5)
    assert np.array_equal(data_a.scaler.mean, data_b.scaler.mean)
    assert np.array_equal(data_a.scaler.std, data_b.scaler.std)


def test_scaler__constant_series_gets_unit_scale() -> None:
    values = np.zeros((10, 2, 1), dtype=np.float32)
    values[:, 1, 0] = np.arange(10)
    scaler = Scaler.fit(values)
    assert scaler.std[0, 0] == 1.0 and scaler.mean[0, 0] == 0.0
    assert np.isfinite(scaler.transform(values)).all()
    np.testing.assert_allclose(
        scaler.inverse_counts(scaler.transform(values)[..., 0]), values[..., 0], atol=1e-5
    )


def test_features__time_features_match_the_dataset_calendar() -> None:
    counts = np.ones((300, 2), dtype=np.float32)
    data = _dataset(counts)
    spec = FeatureSpec(0, True, True)
    scaler = Scaler.fit(counts[:, :, None])
    feats = frame_features(data, 0, 300, spec, scaler)
    assert feats.shape == (300, 2, 3)
    np.testing.assert_array_equal(feats[:, 0, 1], data.time_of_day())
    np.testing.assert_allclose(feats[:, 1, 2], data.day_of_week() / 7.0, rtol=1e-6)
    only_tod = frame_features(data, 10, 20, FeatureSpec(0, True, False), scaler)
    assert only_tod.shape == (10, 2, 2)
    np.testing.assert_array_equal(only_tod[:, 0, 1], data.time_of_day()[10:20])


def test_subsample_evenly__spreads_over_the_range() -> None:
    starts = np.arange(100)
    assert subsample_evenly(starts, 5).tolist() == [0, 25, 50, 74, 99]
    assert subsample_evenly(starts, None) is starts
    assert subsample_evenly(starts, 500) is starts


def test_prepare__caps_training_windows_and_builds_features() -> None:
    counts = np.random.default_rng(1).poisson(0.5, size=(400, 4)).astype(np.float32)
    data = prepare(_dataset(counts), max_windows=10)
    assert len(data.starts["train"]) == 10
    assert data.features.shape == (400, 4, 3)
    assert data.starts["val"][0] == 280 and data.starts["val"][-1] == 360 - 27
    assert data.starts["test"][-1] + 27 == 400


def test_prepare__too_short_series_says_which_part_and_what_is_needed() -> None:
    with pytest.raises(
        ValueError, match=r"validation part \(frames 70\..89, 20%\) has 20 frames.*needs 27"
    ):
        prepare(_dataset(np.zeros((100, 2), dtype=np.float32)))
    with pytest.raises(ValueError, match=r"test part \(frames 180\..199, 10%\) has 20 frames"):
        prepare(_dataset(np.zeros((200, 2), dtype=np.float32)))


def test_load_dataset__npz_and_csv_files_round_trip(tmp_path) -> None:
    counts = np.random.default_rng(2).poisson(0.7, size=(60, 3)).astype(np.float32)
    data = TaskFlowDataset(name="ext", counts=counts, interval_s=30.0)
    save_npz(data, tmp_path / "ext.npz")
    save_csv(data, tmp_path / "ext.csv")
    for path in (tmp_path / "ext.npz", tmp_path / "ext.csv"):
        loaded = load_dataset(path)
        assert np.array_equal(loaded.counts, counts)
        assert loaded.interval_s == 30.0
    profile = load_dataset("synthetic-bb", days=0.5, seed=3)
    assert profile.counts.shape == (1440, 6)


@pytest.mark.parametrize(
    ("arrays", "message"),
    [
        ({"counts": np.array([[1.0, 2.0], [np.nan, 0.0]])}, r"counts\[1, 0\] is NaN"),
        ({"counts": np.array([[1.0, -2.0], [0.0, 0.0]])}, r"counts\[0, 1\] is negative"),
        (
            {"counts": np.zeros((4, 3)), "adjacency": np.zeros((2, 2))},
            r"adjacency has shape \(2, 2\); expected \(3, 3\)",
        ),
    ],
)
def test_load_dataset__bad_files_say_what_and_where(tmp_path, arrays, message) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=message):
        load_dataset(path)


def test_load_dataset__unknown_source_and_days_for_a_file(tmp_path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        load_dataset(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="expected a profile name"):
        load_dataset("synthetic-xx")
    path = tmp_path / "ok.npz"
    np.savez(path, counts=np.zeros((5, 2)))
    with pytest.raises(ValueError, match="applies to a synthetic profile"):
        load_dataset(path, days=2)
