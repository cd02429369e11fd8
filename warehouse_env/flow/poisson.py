"""The legacy task flow (``--flow poisson``): a non-homogeneous Poisson process of merchants.

The default task flow is the wave-released one of :mod:`warehouse_env.flow.waves`; this generator,
the package's first, stays selectable (``generate_dataset(..., flow="poisson")``, ``--flow
poisson``) so that earlier results can be reproduced. It also provides the merchants' calendar
(shifts, weekdays, sector affinity) that the wave flow's order arrivals follow.

The paper traces the task flow of a robotic warehouse to the **orders of several merchants** plus
some anomalous orders. This module generates such a flow per sector and frame (30 s by default)
as a non-homogeneous Poisson process whose intensity is the sum of three parts:

* **Merchants** ``j = 1..M``. Each has a share ``s_j`` of the regular volume (Dirichlet), a sector
  affinity ``a_j`` (a distribution over sectors: spatially clustered around a home sector when
  sector coordinates are given, else a Dirichlet draw) and a temporal profile
  ``g_j(t) = day_j(hour) * week_j(weekday) * wave_j(t)`` normalised to mean 1 over a week:

  - ``day_j``: the factory's **shifts** (smooth boxes in hours of the day with edges of
    ``shift_edge_h``), each weighted per merchant, over a low ``night_level`` floor;
  - ``week_j``: the **weekday weights** (weekend lower), jittered per merchant;
  - ``wave_j``: short **order waves** of period 10-40 min (drawn per merchant from
    ``wave_period_min`` and rounded so a day holds a whole number of waves), a von Mises pulse
    ``exp(κ (cos φ - 1))`` of sharpness ``κ = wave_sharpness`` mixed with a flat part by
    ``wave_depth``. Waves model batch releases of orders by a merchant's system.

  Merchant jitter (``merchant_jitter``, a log-normal σ) makes each merchant's shift and weekday
  weights its own.
* **Background noise**: a constant share ``noise_share`` of the regular volume, spread evenly
  over sectors and time.
* **Bursts**: anomalous large orders. Per calendar day a Poisson number of bursts (mean
  ``bursts_per_day`` times that weekday's relative weight); each burst belongs to a merchant,
  lands on one or two sectors drawn from its affinity, starts at a time drawn from the factory's
  daily activity, lasts ``burst_frames`` frames and carries a gamma-distributed (shape 2) total of
  mean ``burst_size`` tasks spread evenly over its frames.

``mean_rate`` is the expected number of tasks per sector-frame over a whole week, bursts
included: the regular part is scaled to ``mean_rate`` minus the expected burst rate. Counts are
Poisson draws of the intensity, or gamma-Poisson (negative binomial, ``Var = μ + μ²/k`` with
``k = dispersion``) when ``dispersion`` is finite. Most sector-frames hold 0 tasks.

Everything is a pure function of the seed: the merchants' parameters come from one child of the
seed's ``SeedSequence`` and the bursts of calendar day ``d`` from the child with spawn key
``(..., 1, d)``, so ``intensity`` over any frame range is deterministic and the same frame has the
same value whichever range it is asked in. No global RNG is used.

:data:`POISSON_PROFILES` are this generator's versions of the synthetic stand-ins ``synthetic-tg``,
``synthetic-ja`` and ``synthetic-bb`` (what ``--flow poisson`` generates for those names).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.special import expit, i0e

from warehouse_env.flow.dataset import TaskFlowDataset

__all__ = [
    "FRAME_S",
    "POISSON_PROFILES",
    "TaskFlowConfig",
    "TaskFlowModel",
    "generate_poisson_dataset",
]

FRAME_S: float = 30.0
_DAY_S = 86_400.0
_WEEK_S = 7 * _DAY_S
_MONDAY_EPOCH_S = 4 * _DAY_S  # 1970-01-05 was a Monday
_BURST_SPLIT_TWO = 0.4  # probability that a burst covers two sectors instead of one


def _bad(name: str, value: Any, want: str) -> ValueError:
    return ValueError(f"TaskFlowConfig.{name} must be {want}, got {value!r}")


def check_range(start_frame: int, num_frames: int) -> None:
    """Raise a ValueError unless ``start_frame`` and ``num_frames`` are integers ``>= 0``."""
    for name, value in (("start_frame", start_frame), ("num_frames", num_frames)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {value!r}")


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number (int or float, numpy's too), not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


@dataclass(frozen=True)
class TaskFlowConfig:
    """Parameters of the task-flow generator (see the module docstring for the model).

    Attributes:
        num_sectors: Number of sectors ``N`` (> 0).
        frame_s: Frame length in seconds (> 0).
        num_merchants: Number of merchants ``M`` (> 0).
        mean_rate: Expected tasks per sector-frame over a whole week, bursts included (> 0).
        shifts: Shifts as ``(start_h, end_h)`` hours of the day; ``end_h`` may exceed 24 for a
            shift past midnight (``0 <= start_h < end_h <= start_h + 24``).
        shift_weights: Relative level of each shift (>= 0, not all 0), or None for all 1.
        shift_edge_h: Smoothness of shift start and end in hours (> 0).
        night_level: Relative intensity outside every shift (>= 0).
        weekday_weights: Seven relative weights, Monday first (>= 0, not all 0).
        merchant_jitter: Log-normal σ of per-merchant shift and weekday weights (>= 0).
        wave_period_min: ``(low, high)`` range of order-wave periods in minutes.
        wave_sharpness: Von Mises concentration κ of the wave pulse (>= 0).
        wave_depth: Share of the wave pulse in the merchant's rate, in ``[0, 1]``.
        bursts_per_day: Mean number of bursts per day (>= 0).
        burst_size: Mean tasks per burst (>= 0).
        burst_frames: ``(low, high)`` burst duration in frames (1 <= low <= high, <= one day).
        noise_share: Share of the regular volume that is uniform background noise, ``[0, 1]``.
        dispersion: Gamma shape ``k`` of the gamma-Poisson mixture (> 0); ``inf`` = Poisson.
        affinity_concentration: Dirichlet α of merchant sector affinity without a map (> 0);
            smaller = more concentrated.
        affinity_length_m: Length scale (m) of affinity decay from a merchant's home sector when
            sector coordinates are given (> 0).
        affinity_jitter: Log-normal σ of the spatial affinity (>= 0).
        start: Time of frame 0, ISO 8601 (default a Monday, midnight UTC).
    """

    num_sectors: int
    frame_s: float = FRAME_S
    num_merchants: int = 6
    mean_rate: float = 0.5
    shifts: tuple[tuple[float, float], ...] = ((8.0, 16.0), (16.0, 24.0))
    shift_weights: tuple[float, ...] | None = None
    shift_edge_h: float = 0.5
    night_level: float = 0.05
    weekday_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.25)
    merchant_jitter: float = 0.3
    wave_period_min: tuple[float, float] = (10.0, 40.0)
    wave_sharpness: float = 2.0
    wave_depth: float = 0.6
    bursts_per_day: float = 2.0
    burst_size: float = 40.0
    burst_frames: tuple[int, int] = (4, 20)
    noise_share: float = 0.05
    dispersion: float = math.inf
    affinity_concentration: float = 0.5
    affinity_length_m: float = 15.0
    affinity_jitter: float = 0.5
    start: str = "2026-01-05T00:00:00"

    def __post_init__(self) -> None:
        def positive_int(name: str) -> None:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise _bad(name, value, "a positive integer")

        def real(
            name: str,
            low: float,
            high: float = math.inf,
            *,
            strict_low: bool = False,
            allow_inf: bool = False,
        ) -> None:
            value = getattr(self, name)
            ok = is_real(value) and not math.isnan(value)
            ok = ok and (value > low if strict_low else value >= low) and value <= high
            ok = ok and (allow_inf or math.isfinite(value))
            if not ok:
                lo = f"> {low}" if strict_low else f">= {low}"
                want = f"a finite number {lo}" + (f" and <= {high}" if math.isfinite(high) else "")
                raise _bad(name, value, want)

        positive_int("num_sectors")
        positive_int("num_merchants")
        real("frame_s", 0.0, strict_low=True)
        real("mean_rate", 0.0, strict_low=True)
        real("shift_edge_h", 0.0, strict_low=True)
        real("night_level", 0.0)
        real("merchant_jitter", 0.0)
        real("wave_sharpness", 0.0)
        real("wave_depth", 0.0, 1.0)
        real("bursts_per_day", 0.0)
        real("burst_size", 0.0)
        real("noise_share", 0.0, 1.0)
        real("dispersion", 0.0, strict_low=True, allow_inf=True)
        real("affinity_concentration", 0.0, strict_low=True)
        real("affinity_length_m", 0.0, strict_low=True)
        real("affinity_jitter", 0.0)

        shifts = self._tuple("shifts", self.shifts)
        if not shifts:
            raise _bad("shifts", self.shifts, "a non-empty sequence of (start_h, end_h)")
        parsed = []
        for shift in shifts:
            pair = self._tuple("shifts", shift)
            if len(pair) != 2 or not all(is_real(x) and math.isfinite(x) for x in pair):
                raise _bad("shifts", self.shifts, "(start_h, end_h) pairs of finite numbers")
            lo, hi = float(pair[0]), float(pair[1])
            if not (0.0 <= lo < 24.0 and lo < hi <= lo + 24.0):
                raise _bad(
                    "shifts",
                    self.shifts,
                    "pairs with 0 <= start_h < 24 and start_h < end_h <= start_h + 24",
                )
            parsed.append((lo, hi))
        object.__setattr__(self, "shifts", tuple(parsed))

        if self.shift_weights is not None:
            weights = self._weights("shift_weights", self.shift_weights, len(parsed))
            object.__setattr__(self, "shift_weights", weights)
        object.__setattr__(
            self, "weekday_weights", self._weights("weekday_weights", self.weekday_weights, 7)
        )

        period = self._tuple("wave_period_min", self.wave_period_min)
        if (
            len(period) != 2
            or not all(is_real(x) and math.isfinite(x) for x in period)
            or not 0 < period[0] <= period[1] <= 1440
        ):
            raise _bad(
                "wave_period_min",
                self.wave_period_min,
                "(low, high) minutes with 0 < low <= high <= 1440",
            )
        object.__setattr__(self, "wave_period_min", (float(period[0]), float(period[1])))

        frames = self._tuple("burst_frames", self.burst_frames)
        day_frames = _DAY_S / float(self.frame_s)
        if (
            len(frames) != 2
            or not all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in frames)
            or not 1 <= frames[0] <= frames[1] <= day_frames
        ):
            raise _bad(
                "burst_frames",
                self.burst_frames,
                f"(low, high) integers with 1 <= low <= high <= {day_frames:g} (one day)",
            )
        object.__setattr__(self, "burst_frames", (int(frames[0]), int(frames[1])))

        if not isinstance(self.start, str):
            raise _bad("start", self.start, "an ISO 8601 string")
        try:
            np.datetime64(self.start, "s")
        except ValueError:
            raise _bad("start", self.start, "an ISO 8601 date-time") from None
        if self.burst_rate >= self.mean_rate:
            raise _bad(
                "burst_size",
                self.burst_size,
                f"small enough that bursts ({self.bursts_per_day} per day x {self.burst_size} "
                f"tasks = {self.burst_rate:.4g} per sector-frame) stay below mean_rate "
                f"{self.mean_rate}",
            )

    @staticmethod
    def _tuple(name: str, value: Any) -> tuple[Any, ...]:
        if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
            raise _bad(name, value, "a sequence")
        return tuple(value)

    def _weights(self, name: str, value: Any, length: int) -> tuple[float, ...]:
        items = self._tuple(name, value)
        if (
            len(items) != length
            or not all(is_real(x) and math.isfinite(x) and x >= 0 for x in items)
            or not any(x > 0 for x in items)
        ):
            raise _bad(name, value, f"{length} finite numbers >= 0, not all 0")
        return tuple(float(x) for x in items)

    @property
    def frames_per_day(self) -> float:
        """Frames per day (``86400 / frame_s``)."""
        return _DAY_S / self.frame_s

    @property
    def burst_rate(self) -> float:
        """Expected burst tasks per sector-frame over a week."""
        return self.bursts_per_day * self.burst_size / (self.frames_per_day * self.num_sectors)

    @property
    def start_epoch_s(self) -> int:
        """Time of frame 0 in seconds since the Unix epoch."""
        return int(np.datetime64(self.start, "s").astype(np.int64))


@dataclass(frozen=True, eq=False)
class TaskFlowModel:
    """One realisation of the merchants' parameters, drawn from a seed.

    Build it with :meth:`from_seed`. Arrays are per merchant ``j`` (``M`` rows).

    Attributes:
        config: The generator's parameters.
        share: Share of the regular volume per merchant, sums to 1. # (M,)
        affinity: Sector distribution per merchant, rows sum to 1. # (M, num_sectors)
        shift_weight: Per-merchant weight of each shift. # (M, num_shifts)
        weekday_weight: Per-merchant weekday weight, Monday first. # (M, 7)
        wave_period_s: Order-wave period in seconds; a day holds a whole number. # (M,)
        wave_phase: Order-wave phase in radians. # (M,)
        norm: Mean over a week of the unnormalised temporal profile. # (M,)
        entropy: Entropy of the seed's SeedSequence (for the per-day burst seeds).
        spawn_key: Spawn key of the seed's SeedSequence.
    """

    config: TaskFlowConfig
    share: np.ndarray  # (M,)
    affinity: np.ndarray  # (M, num_sectors)
    shift_weight: np.ndarray  # (M, num_shifts)
    weekday_weight: np.ndarray  # (M, 7)
    wave_period_s: np.ndarray  # (M,)
    wave_phase: np.ndarray  # (M,)
    norm: np.ndarray = field(repr=False)  # (M,)
    entropy: int | Sequence[int] = field(repr=False, default=0)
    spawn_key: tuple[int, ...] = field(repr=False, default=())

    @classmethod
    def from_seed(
        cls,
        config: TaskFlowConfig,
        seed: int | np.random.SeedSequence,
        sector_xy: np.ndarray | None = None,
    ) -> TaskFlowModel:
        """Draw the merchants' parameters from ``seed``.

        Args:
            config: Generator parameters.
            seed: An integer or a ``SeedSequence``; the model is a pure function of it.
            sector_xy: Optional sector centre coordinates in metres, ``(num_sectors, 2)``. When
                given, each merchant's affinity is clustered around a random home sector,
                ``exp(-distance / affinity_length_m)`` times log-normal jitter; otherwise it is
                ``Dirichlet(affinity_concentration)``.

        Returns:
            The model.
        """
        if not isinstance(config, TaskFlowConfig):
            raise ValueError(f"config must be a TaskFlowConfig, got {type(config).__name__}")
        if isinstance(seed, np.random.SeedSequence):
            seq = seed
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
            seq = np.random.SeedSequence(int(seed))
        else:
            raise ValueError(f"seed must be a non-negative int or a SeedSequence, got {seed!r}")
        entropy = seq.entropy if seq.entropy is not None else 0
        spawn_key = tuple(int(k) for k in seq.spawn_key)
        rng = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(*spawn_key, 0)))
        M, N, K = config.num_merchants, config.num_sectors, len(config.shifts)

        share = rng.dirichlet(np.full(M, 2.0))
        if sector_xy is None:
            affinity = rng.dirichlet(np.full(N, config.affinity_concentration), size=M)
        else:
            xy = np.asarray(sector_xy, dtype=np.float64)
            if xy.shape != (N, 2) or not np.all(np.isfinite(xy)):
                raise ValueError(
                    f"sector_xy has shape {xy.shape}; expected ({N}, 2) finite coordinates "
                    f"for {N} sectors"
                )
            home = rng.integers(0, N, size=M)
            dist = np.linalg.norm(xy[home][:, None, :] - xy[None, :, :], axis=2)  # (M, N)
            jitter = rng.lognormal(0.0, config.affinity_jitter, size=(M, N))
            affinity = np.exp(-dist / config.affinity_length_m) * jitter
        affinity = affinity + 1e-9  # keep every sector reachable for burst draws
        affinity = affinity / affinity.sum(axis=1, keepdims=True)

        base_shift = np.ones(K) if config.shift_weights is None else np.array(config.shift_weights)
        sigma = config.merchant_jitter
        shift_weight = base_shift[None, :] * rng.lognormal(0.0, sigma, size=(M, K))
        weekday_weight = np.array(config.weekday_weights)[None, :] * rng.lognormal(
            0.0, sigma / 2, size=(M, 7)
        )
        lo, hi = config.wave_period_min
        period_min = rng.uniform(lo, hi, size=M)
        waves_per_day = np.maximum(np.round(1440.0 / period_min), 1.0)
        wave_period_s = _DAY_S / waves_per_day
        wave_phase = rng.uniform(0.0, 2 * np.pi, size=M)

        model = cls(
            config=config,
            share=share,
            affinity=affinity,
            shift_weight=shift_weight,
            weekday_weight=weekday_weight,
            wave_period_s=wave_period_s,
            wave_phase=wave_phase,
            norm=np.ones(M),
            entropy=entropy,
            spawn_key=spawn_key,
        )
        # Normalise each merchant's profile to mean 1 over a week (1-minute grid, midpoints); the
        # profile is week-periodic because every wave period divides a day.
        grid = np.arange(0.5, 7 * 1440, 1.0) * 60.0  # seconds since Monday 00:00
        profiles = model._profiles(grid)
        object.__setattr__(model, "norm", profiles.mean(axis=0))
        return model

    # ------------------------------------------------------------------------------ temporal

    def _shift_boxes(self, hours: np.ndarray) -> np.ndarray:
        """Smooth indicator of each shift at ``hours`` (in [0, 24)). # (T, K)"""
        edge = self.config.shift_edge_h
        out = np.zeros((hours.size, len(self.config.shifts)))
        for k, (lo, hi) in enumerate(self.config.shifts):
            for wrap in (-24.0, 0.0, 24.0):
                h = hours + wrap
                out[:, k] += expit((h - lo) / edge) * expit((hi - h) / edge)
        return out

    def _profiles(self, week_s: np.ndarray) -> np.ndarray:
        """Unnormalised temporal profile of each merchant. # (T, M)

        Args:
            week_s: Seconds since the most recent Monday 00:00 (UTC), in ``[0, 604800)``.
        """
        cfg = self.config
        hours = np.mod(week_s, _DAY_S) / 3600.0
        weekday = (week_s // _DAY_S).astype(np.int64) % 7
        boxes = self._shift_boxes(hours)  # (T, K)
        day = np.full((week_s.size, self.share.size), cfg.night_level)  # (T, M)
        for k in range(boxes.shape[1]):  # elementwise (no BLAS), so identical for any range
            day += boxes[:, k, None] * self.shift_weight[None, :, k]
        week = self.weekday_weight.T[weekday]  # (T, M)
        pulse_norm = i0e(cfg.wave_sharpness)  # mean of exp(κ(cos φ - 1)) over a period
        phase = 2 * np.pi * (np.mod(week_s[:, None], self.wave_period_s) / self.wave_period_s)
        pulse = np.exp(cfg.wave_sharpness * (np.cos(phase + self.wave_phase) - 1.0)) / pulse_norm
        wave = (1.0 - cfg.wave_depth) + cfg.wave_depth * pulse
        return day * week * wave

    def _week_seconds(self, frames: np.ndarray) -> np.ndarray:
        """Seconds since Monday 00:00 of each frame's midpoint. # (T,)"""
        cfg = self.config
        offset = float((cfg.start_epoch_s - _MONDAY_EPOCH_S) % int(_WEEK_S))
        return np.mod(offset + (frames + 0.5) * cfg.frame_s, _WEEK_S)

    def order_profile(self, times_s: np.ndarray) -> np.ndarray:
        """Each merchant's temporal profile ``g_j`` (weekly mean 1) at times. # (T, M)

        Args:
            times_s: Seconds after frame 0. # (T,)
        """
        cfg = self.config
        offset = float((cfg.start_epoch_s - _MONDAY_EPOCH_S) % int(_WEEK_S))
        week_s = np.mod(offset + np.asarray(times_s, dtype=np.float64), _WEEK_S)
        return self._profiles(week_s) / self.norm

    # ------------------------------------------------------------------------------ bursts

    def _day_rng(self, day: int) -> np.random.Generator:
        key = (*self.spawn_key, 1, day)
        return np.random.default_rng(np.random.SeedSequence(self.entropy, spawn_key=key))

    def bursts(self, day: int) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
        """The bursts of calendar day ``day`` (0 = the calendar day of frame 0).

        Returns:
            A list of ``(first_frame, num_frames, sectors, tasks_per_frame)``: the burst adds
            ``tasks_per_frame[i]`` expected tasks to sector ``sectors[i]`` in frames
            ``first_frame .. first_frame + num_frames - 1`` (frame indices relative to frame 0;
            may be negative for bursts before frame 0).
        """
        cfg = self.config
        rng = self._day_rng(day)
        day_start_s = (cfg.start_epoch_s // int(_DAY_S) + day) * _DAY_S - cfg.start_epoch_s
        weekday = int((cfg.start_epoch_s // int(_DAY_S) + day + 3) % 7)
        weights = np.array(cfg.weekday_weights)
        count = rng.poisson(cfg.bursts_per_day * weights[weekday] / weights.mean())
        out: list[tuple[int, int, np.ndarray, np.ndarray]] = []
        if count == 0 or cfg.burst_size == 0:
            return out
        minutes = np.arange(1440) + 0.5
        levels = np.ones(len(cfg.shifts)) if cfg.shift_weights is None else cfg.shift_weights
        activity = cfg.night_level + self._shift_boxes(minutes / 60.0) @ np.asarray(levels)
        cdf = np.cumsum(activity) / activity.sum()
        lo, hi = cfg.burst_frames
        for _ in range(count):
            minute = int(np.searchsorted(cdf, rng.uniform(), side="right"))
            t0 = day_start_s + (min(minute, 1439) + rng.uniform()) * 60.0
            first = math.ceil(t0 / cfg.frame_s)
            length = int(rng.integers(lo, hi + 1))
            merchant = int(rng.choice(cfg.num_merchants, p=self.share))
            width = 2 if (cfg.num_sectors > 1 and rng.uniform() < _BURST_SPLIT_TWO) else 1
            sectors = rng.choice(
                cfg.num_sectors, size=width, replace=False, p=self.affinity[merchant]
            )
            split = np.array([1.0]) if width == 1 else np.array([u := rng.uniform(0.3, 0.7), 1 - u])
            total = cfg.burst_size * rng.gamma(2.0, 0.5)
            out.append((first, length, sectors.astype(np.int64), total * split / length))
        return out

    # ------------------------------------------------------------------------------ public

    def intensity(self, start_frame: int, num_frames: int) -> np.ndarray:
        """Expected tasks per frame and sector, bursts included.

        A pure function of the model and the frame: the same frame has the same value whichever
        range it is asked in.

        Args:
            start_frame: First frame (0 = ``config.start``), ``>= 0``.
            num_frames: Number of frames, ``>= 0``.

        Returns:
            ``(num_frames, num_sectors)`` float64, finite and ``>= 0``.
        """
        check_range(start_frame, num_frames)
        cfg = self.config
        N = cfg.num_sectors
        frames = np.arange(start_frame, start_frame + num_frames, dtype=np.float64)
        g = self._profiles(self._week_seconds(frames)) / self.norm  # (T, M), weekly mean 1
        base = (cfg.mean_rate - cfg.burst_rate) * N  # regular tasks per frame, all sectors
        merchant_w = base * (1.0 - cfg.noise_share) * self.share  # (M,)
        lam = np.full((num_frames, N), base * cfg.noise_share / N)
        for j in range(cfg.num_merchants):  # elementwise, so identical for any range
            lam += (g[:, j] * merchant_w[j])[:, None] * self.affinity[j][None, :]
        self.add_bursts(lam, start_frame)
        return lam

    def add_bursts(self, lam: np.ndarray, start_frame: int) -> None:
        """Adds, in place, the expected tasks of the calendar's bursts to ``lam``, whose rows
        are frames ``start_frame ..``. # lam: (T, num_sectors)"""
        num_frames = lam.shape[0]
        if num_frames == 0 or self.config.bursts_per_day == 0:
            return
        stop = start_frame + num_frames
        first_day = self.day_of_frame(start_frame) - 1  # bursts of the day before may spill
        for day in range(max(first_day, 0), self.day_of_frame(stop - 1) + 1):
            for first, length, sectors, per_frame in self.bursts(day):
                a, b = max(first, start_frame), min(first + length, stop)
                if a < b:
                    lam[a - start_frame : b - start_frame, sectors] += per_frame[None, :]

    def day_of_frame(self, frame: int) -> int:
        """The calendar day (0 = the day of frame 0) that frame ``frame`` starts in."""
        cfg = self.config
        t = cfg.start_epoch_s + frame * cfg.frame_s
        return int(t // _DAY_S - cfg.start_epoch_s // int(_DAY_S))

    def sample_counts(
        self,
        start_frame: int,
        num_frames: int,
        rng: np.random.Generator,
        scale: float = 1.0,
    ) -> np.ndarray:
        """Draw task counts per frame and sector.

        Args:
            start_frame: First frame, ``>= 0``.
            num_frames: Number of frames, ``>= 0``.
            rng: The generator to draw from (never the global one).
            scale: Multiplier of the intensity (``>= 0``), e.g. to load a map more or less.

        Returns:
            ``(num_frames, num_sectors)`` int64 counts ``~ Poisson(scale * intensity)``, or
            gamma-Poisson with shape ``config.dispersion`` when it is finite.
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if not (is_real(scale) and math.isfinite(scale) and scale >= 0):
            raise ValueError(f"scale must be a finite number >= 0, got {scale!r}")
        lam = self.intensity(start_frame, num_frames) * scale
        k = self.config.dispersion
        if math.isfinite(k):
            lam = lam * rng.gamma(k, 1.0 / k, size=lam.shape)
        return rng.poisson(lam).astype(np.int64)


# ---------------------------------------------------------------------------------- profiles

POISSON_PROFILES: dict[str, TaskFlowConfig] = {
    # Synthetic stand-in for TG (the paper's industrial site): a large two-shift factory with
    # many merchants, 20-40 min waves, mild over-dispersion and moderate bursts.
    # Measured (seed 0, 14 days): zero share 0.688, mean 0.501 tasks per sector-frame.
    "synthetic-tg": TaskFlowConfig(
        num_sectors=24,
        num_merchants=10,
        mean_rate=0.5,
        shifts=((6.0, 14.0), (14.0, 22.0)),
        shift_weights=(1.0, 0.8),
        night_level=0.04,
        weekday_weights=(1.0, 1.0, 1.05, 1.0, 0.95, 0.45, 0.2),
        wave_period_min=(20.0, 40.0),
        wave_sharpness=2.0,
        wave_depth=0.6,
        bursts_per_day=3.0,
        burst_size=80.0,
        burst_frames=(6, 30),
        noise_share=0.05,
        dispersion=3.0,
        affinity_concentration=0.6,
    ),
    # Synthetic stand-in for JA: a mid-size day-shift site with a lunch break, few merchants,
    # sharp short waves (10-25 min), strong over-dispersion, light and rare bursts.
    # Measured (seed 0, 14 days): zero share 0.832, mean 0.299 tasks per sector-frame.
    "synthetic-ja": TaskFlowConfig(
        num_sectors=12,
        num_merchants=5,
        mean_rate=0.3,
        shifts=((7.0, 12.0), (13.0, 19.0)),
        shift_weights=(1.0, 0.9),
        night_level=0.02,
        weekday_weights=(1.0, 1.0, 1.0, 1.0, 1.1, 0.35, 0.1),
        wave_period_min=(10.0, 25.0),
        wave_sharpness=4.0,
        wave_depth=0.8,
        bursts_per_day=1.5,
        burst_size=30.0,
        burst_frames=(4, 16),
        noise_share=0.03,
        dispersion=2.0,
        affinity_concentration=0.5,
    ),
    # Synthetic stand-in for BB: a small, busy round-the-clock site (three shifts, the night one
    # lighter) with a handful of merchants, slow waves (30-40 min) and frequent large bursts.
    # Measured (seed 0, 14 days): zero share 0.529, mean 0.754 tasks per sector-frame.
    "synthetic-bb": TaskFlowConfig(
        num_sectors=6,
        num_merchants=4,
        mean_rate=0.75,
        shifts=((6.0, 14.0), (14.0, 22.0), (22.0, 30.0)),
        shift_weights=(1.0, 0.9, 0.25),
        night_level=0.05,
        weekday_weights=(1.0, 1.0, 1.0, 1.0, 1.0, 0.6, 0.3),
        wave_period_min=(30.0, 40.0),
        wave_sharpness=1.5,
        wave_depth=0.5,
        bursts_per_day=6.0,
        burst_size=60.0,
        burst_frames=(4, 20),
        noise_share=0.08,
        dispersion=math.inf,
        affinity_concentration=0.7,
    ),
}


def generate_poisson_dataset(name: str, num_frames: int, seed: int = 0) -> TaskFlowDataset:
    """A synthetic profile's data set from the legacy Poisson generator.

    Args:
        name: A name of :data:`POISSON_PROFILES`.
        num_frames: Frames to generate (> 0).
        seed: Seed of everything (merchant parameters, bursts and count draws).

    Returns:
        A data set named ``name``, starting at the profile's ``start``, without adjacency.
    """
    config = POISSON_PROFILES[name]
    seq = np.random.SeedSequence(seed)
    model_seq, sample_seq = seq.spawn(2)
    model = TaskFlowModel.from_seed(config, model_seq)
    counts = model.sample_counts(0, num_frames, np.random.default_rng(sample_seq))
    return TaskFlowDataset(
        name=name,
        counts=counts.astype(np.float32),
        interval_s=config.frame_s,
        start_time=np.datetime64(config.start, "s"),
    )
