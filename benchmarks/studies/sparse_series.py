"""A short, zero-heavy series like a city's hourly boardings per bus stop, as an ``.npz``.

``python -m benchmarks.studies.sparse_series --out results/sparse/bus-like-31d.npz [--stops 675]
[--days 31] [--zero-share 0.8] [--seed 0]`` writes hourly counts per stop that have what made
the learned models lose to the calendar on the real data set of issue 28 (675 stops, 31 days,
744 frames, 80 % zeros): few frames, many series, most of them zero, a strong daily and weekly
shape. ``warehouse-bench predict --dataset FILE.npz`` then fits any model on it
(``docs/predictors.md``, "Short, zero-heavy series"). It is an analogue, not the real data set,
so that the number of days and the zero share can be varied one at a time.

Each stop ``i`` has a level ``a_i`` (log-normal with sigma :data:`LEVEL_SIGMA`, so a few stops
carry most boardings), a daily profile shared by all (no service from 1:00 to 5:00, a morning
peak at 8:00 and an evening one at 17:00), weekends at 60 % of weekdays, and Poisson counts
``y ~ Poisson(c a_i p(h) w(d))``. The overall level ``c`` is set by bisection so that the
expected share of zero counts is ``--zero-share``. The spread of the levels was chosen so that
``historical-average`` scores about what it scored on the real data set (WMAPE 0.59 at horizon
3): with sigma 1.2 most of the volume sits in stop-hours of 0 or 1 boarding, where even the true
mean has a WMAPE above 1 (a zero forecast has 1), which the real data set's figures rule out.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from warehouse_env.flow.dataset import TaskFlowDataset
from warehouse_env.flow.npz_format import save_npz

LEVEL_SIGMA = 2.4
"""Sigma of the stops' log-normal levels (module docstring: why this value)."""


def daily_profile() -> np.ndarray:
    """Relative boardings per hour of the day, peak 1. # (24,)"""
    hour = np.arange(24, dtype=np.float64)
    bumps = np.exp(-0.5 * ((hour - 8.0) / 1.5) ** 2) + 0.8 * np.exp(
        -0.5 * ((hour - 17.0) / 2.0) ** 2
    )
    profile = 0.15 + bumps
    profile[1:5] = 0.0  # no service at night
    return profile / profile.max()


def expected_zero_share(mean: np.ndarray) -> float:
    """The expected share of zeros of Poisson counts with these means: ``exp(-m)`` averaged."""
    return float(np.mean(np.exp(-mean)))


def sparse_series(
    stops: int = 675, days: float = 31.0, zero_share: float = 0.8, seed: int = 0
) -> TaskFlowDataset:
    """Hourly counts per stop (module docstring), starting on a Monday at 00:00.

    Raises:
        ValueError: ``stops`` or ``days`` not positive, or ``zero_share`` not above the share of
            the no-service hours (1/6) and below 1.
    """
    if stops < 1 or not days > 0:
        raise ValueError(f"stops and days must be positive; got {stops} and {days}")
    night = 4 / 24
    if not night < zero_share < 1.0:
        raise ValueError(
            f"zero_share must lie between the no-service hours' share ({night:.3f}) and 1; "
            f"got {zero_share}"
        )
    frames = round(days * 24)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    level = rng.lognormal(0.0, LEVEL_SIGMA, size=stops)  # (stops,)
    hour = np.arange(frames) % 24
    weekend = (np.arange(frames) // 24) % 7 >= 5  # day 0 is a Monday
    shape = daily_profile()[hour] * np.where(weekend, 0.6, 1.0)  # (frames,)
    unit = shape[:, None] * level[None, :]  # (frames, stops) means at scale 1
    low, high = 1e-6, 1e6  # the scale whose expected zero share is zero_share
    for _ in range(200):
        mid = np.sqrt(low * high)
        if expected_zero_share(mid * unit) > zero_share:
            low = mid
        else:
            high = mid
    mean = np.sqrt(low * high) * unit
    counts = rng.poisson(mean).astype(np.float32)  # (frames, stops)
    name = f"bus-like-{stops}x{frames}-z{zero_share:g}-s{seed}"
    return TaskFlowDataset(
        name, counts, interval_s=3600.0, start_time=np.datetime64("2024-01-01T00:00:00")
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="the .npz to write")
    parser.add_argument("--stops", type=int, default=675)
    parser.add_argument("--days", type=float, default=31.0)
    parser.add_argument("--zero-share", type=float, default=0.8)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    data = sparse_series(args.stops, args.days, args.zero_share, args.seed)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    save_npz(data, args.out)
    zeros = float((data.counts == 0).mean())
    print(
        f"wrote {args.out}: {data.num_frames} hourly frames x {data.num_sectors} stops, "
        f"zero share {zeros:.3f}, mean {float(data.counts.mean()):.3f} per stop-hour"
    )


if __name__ == "__main__":
    main()
