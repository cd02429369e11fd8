"""The merchants' calendar, drawn from a seed: :class:`TaskFlowModel`.

The paper traces the task flow of a robotic warehouse to the **orders of several merchants** plus
some anomalous orders. Both task flows draw those merchants the same way, from the parameters of
a :class:`~warehouse_env.flow.merchant_config.TaskFlowConfig`; the wave flow
(:mod:`warehouse_env.flow.waves`) reads the calendar and the bursts of this model, the legacy
Poisson flow (:mod:`warehouse_env.flow.poisson`) samples its :meth:`TaskFlowModel.intensity`.
It lives apart from both flows so that the default one does not depend on the legacy one.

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

Everything is a pure function of the seed: the merchants' parameters come from one child of the
seed's ``SeedSequence`` and the bursts of calendar day ``d`` from the child with spawn key
``(..., 1, d)``, so ``intensity`` over any frame range is deterministic and the same frame has the
same value whichever range it is asked in. No global RNG is used.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.special import expit, i0e

from warehouse_env.flow.common import DAY_S, MONDAY_EPOCH_S, WEEK_S, check_range, is_real
from warehouse_env.flow.merchant_config import TaskFlowConfig

__all__ = ["TaskFlowModel"]

_BURST_SPLIT_TWO = 0.4  # probability that a burst covers two sectors instead of one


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
        wave_period_s = DAY_S / waves_per_day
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
        hours = np.mod(week_s, DAY_S) / 3600.0
        weekday = (week_s // DAY_S).astype(np.int64) % 7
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
        offset = float((cfg.start_epoch_s - MONDAY_EPOCH_S) % int(WEEK_S))
        return np.mod(offset + (frames + 0.5) * cfg.frame_s, WEEK_S)

    def order_profile(self, times_s: np.ndarray) -> np.ndarray:
        """Each merchant's temporal profile ``g_j`` (weekly mean 1) at times. # (T, M)

        Args:
            times_s: Seconds after frame 0. # (T,)
        """
        cfg = self.config
        offset = float((cfg.start_epoch_s - MONDAY_EPOCH_S) % int(WEEK_S))
        week_s = np.mod(offset + np.asarray(times_s, dtype=np.float64), WEEK_S)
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
        day_start_s = (cfg.start_epoch_s // int(DAY_S) + day) * DAY_S - cfg.start_epoch_s
        weekday = int((cfg.start_epoch_s // int(DAY_S) + day + 3) % 7)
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
        return int(t // DAY_S - cfg.start_epoch_s // int(DAY_S))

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
