"""The short, zero-heavy analogue data set: its shape, zero share, calendar and determinism."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.studies.sparse_series import (
    daily_profile,
    expected_zero_share,
    sparse_series,
)
from warehouse_env.flow.npz_format import load_npz, save_npz


def test_expected_zero_share__is_the_poisson_zero_probability() -> None:
    # P(0) = exp(-m): m = ln 4 gives 1/4, m = 0 gives 1.
    assert expected_zero_share(np.array([np.log(4.0), 0.0])) == pytest.approx((0.25 + 1.0) / 2)


def test_daily_profile__peaks_at_eight_and_has_no_night_service() -> None:
    profile = daily_profile()
    assert profile.shape == (24,) and profile.max() == 1.0 and int(profile.argmax()) == 8
    assert (profile[1:5] == 0).all() and (profile[5:] > 0).all() and profile[0] > 0


def test_sparse_series__hourly_counts_with_the_zero_share_asked_for(tmp_path) -> None:
    data = sparse_series(stops=300, days=28, zero_share=0.8, seed=1)
    assert data.counts.shape == (28 * 24, 300) and data.interval_s == 3600.0
    assert abs(float((data.counts == 0).mean()) - 0.8) < 0.01
    hours = np.arange(data.num_frames) % 24
    assert (data.counts[(hours >= 1) & (hours < 5)] == 0).all()
    days = (np.arange(data.num_frames) // 24) % 7
    weekday, weekend = data.counts[days < 5].mean(), data.counts[days >= 5].mean()
    assert 0.5 < weekend / weekday < 0.7  # weekends at 60 %
    np.testing.assert_array_equal(data.counts, sparse_series(300, 28, 0.8, seed=1).counts)
    assert not np.array_equal(data.counts, sparse_series(300, 28, 0.8, seed=2).counts)
    save_npz(data, tmp_path / "d.npz")
    np.testing.assert_array_equal(load_npz(tmp_path / "d.npz").counts, data.counts)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"stops": 0}, "stops and days must be positive"),
        ({"days": 0.0}, "stops and days must be positive"),
        ({"zero_share": 0.1}, "zero_share must lie between"),
        ({"zero_share": 1.0}, "zero_share must lie between"),
    ],
)
def test_sparse_series__rejects_bad_settings(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        sparse_series(**kwargs)
