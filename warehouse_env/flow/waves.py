"""The default task flow: merchants' orders released by the WMS in paced waves.

A warehouse management system (WMS) does not publish each order as it arrives: it aggregates the
orders of a merchant into **waves** and releases each wave's tasks **paced** over minutes. So the
near future resembles the recent past (a wave in progress keeps releasing at its pace) and the
far future does not (the next wave's size and sector mix are new). The paper's Table II implies
exactly this: about 1.7-2 tasks per sector-frame, yet WMAPE about 0.20 three frames ahead, far
below what any model reaches on Poisson counts. The model, per merchant ``j = 1..M``:

* **Orders** arrive with the merchant's daily and weekly shape ``g_j(t)`` (shifts, night floor,
  weekday weights, merchant jitter) and its sector affinity ``a_j`` (clustered around a home
  sector on a map), exactly the calendar of the legacy generator
  (:class:`~warehouse_env.flow.merchants.TaskFlowModel`, whose ``order_profile`` this model reads);
  a share ``s_j`` of the regular volume is the merchant's.
* **Waves**: the WMS releases the merchant's orders every ``P_j`` (drawn per merchant from
  ``wave_period_min`` and rounded so a day holds a whole number of waves) at a fixed phase: the
  wave schedule is a calendar, known in advance. The wave starting at ``t`` holds the orders
  accumulated over ``[t - P_j, t)``: ``n ~ Poisson(E · G)`` with ``E = base_j · P_j · g_j(t -
  P_j/2)`` and a gamma factor ``G`` (shape ``wave_size_shape``, mean 1) for the lumpiness of
  real order books.
* **Sector mix**: a wave's tasks go to sectors by ``Multinomial(n, p)``, ``p ~ Dirichlet(c · N ·
  a_j)`` with ``c = wave_concentration``: on average the merchant's affinity, but each wave
  concentrates on its own few sectors (a small ``c``), which is what a calendar average misses.
* **Paced release**: a wave lasts ``D = P_j · U(wave_duration)``; the ``m`` tasks of a sector are
  released at ``t + (i + u) D / m``, ``i = 0..m-1`` with one random offset ``u`` per sector. The
  counts per frame are within one of ``m · frame_s / D``: under-dispersed, not Poisson.
* **Bursts** (anomalous large orders): those of the legacy generator (per calendar day, on one or
  two sectors, ``burst_frames`` long, about ``burst_size`` tasks), each released paced as a
  wave of its own.
* **Background noise**: a share ``noise_share`` of the regular volume, Poisson per sector-frame,
  uniform within the frame.

``mean_rate`` is the expected tasks per sector-frame over a week, bursts included. Everything is
a pure function of the seed: the calendar comes from the seed's child ``(0,)`` (the legacy
model's), the wave phases from ``(1,)`` and the realisation of calendar day ``d`` (its waves'
sizes, mixes, durations and offsets, the day's burst sizes and noise) from ``(2, d)``, so the
tasks of a frame are the same whichever range they are asked in. The flow starts at frame 0: no
wave from before it spills in.

A **flow oracle** (:meth:`WaveFlowModel.oracle_forecast`) knows the waves (and bursts) that have
started before the forecast time, so the exact remaining releases of each, and the wave
calendar; of a wave yet to start it knows only the expected size and the merchant's affinity,
and of noise and bursts yet to start only their mean rate. It is the reference of what is
predictable (the ``flow-oracle`` predictor).

Three profiles, ``synthetic-tg``, ``synthetic-ja`` and ``synthetic-bb``
(:mod:`~warehouse_env.flow.profiles`), are **synthetic stand-ins** for the paper's private
factory data sets TG, JA and BB (2 months at 30 s, 172,800 frames), calibrated to the statistics
the paper's Table II implies. They are not the real data, and numbers measured on them are not
comparable with the paper's tables.

The configuration (:class:`~warehouse_env.flow.wave_config.WaveFlowConfig`) and the records of a
realisation (:class:`~warehouse_env.flow.wave_events.Releases`,
:class:`~warehouse_env.flow.wave_events.FlowEvents`) live in modules of their own and are
re-exported here, with the model, as the wave flow's public names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from warehouse_env.flow.common import DAY_S, check_range, is_real
from warehouse_env.flow.merchants import TaskFlowModel
from warehouse_env.flow.wave_config import WaveFlowConfig
from warehouse_env.flow.wave_events import FlowEvents, Releases

__all__ = [
    "FlowEvents",
    "FlowSource",
    "Releases",
    "WaveFlowConfig",
    "WaveFlowModel",
]

_DURATION_QUANTILES = 16  # points of the wave-duration law the oracle's expectation averages


@dataclass(frozen=True, eq=False)
class WaveFlowModel:
    """One realisation of the wave flow's parameters, drawn from a seed (:meth:`from_seed`).

    Attributes:
        config: The generator's parameters.
        orders: The merchants' calendar, affinity and bursts (the legacy model of the seed).
        wave_period_s: Seconds between a merchant's waves; divides a day. # (M,)
        wave_phase_s: Start of a merchant's first wave after midnight, ``[0, period)``. # (M,)
        entropy: Entropy of the seed's SeedSequence (for the per-day realisations).
        spawn_key: Spawn key of the seed's SeedSequence.
    """

    config: WaveFlowConfig
    orders: TaskFlowModel
    wave_period_s: np.ndarray  # (M,)
    wave_phase_s: np.ndarray  # (M,)
    entropy: int | tuple[int, ...] = field(repr=False, default=0)
    spawn_key: tuple[int, ...] = field(repr=False, default=())

    @classmethod
    def from_seed(
        cls,
        config: WaveFlowConfig,
        seed: int | np.random.SeedSequence,
        sector_xy: np.ndarray | None = None,
    ) -> WaveFlowModel:
        """Draw the merchants and their wave calendar from ``seed``.

        Args:
            config: Generator parameters.
            seed: An integer or a ``SeedSequence``; the model is a pure function of it.
            sector_xy: Optional sector centres in metres, ``(num_sectors, 2)``: the merchants'
                affinity is then clustered around a home sector (see the legacy model).
        """
        if not isinstance(config, WaveFlowConfig):
            raise ValueError(f"config must be a WaveFlowConfig, got {type(config).__name__}")
        seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        entropy, key = seq.entropy, tuple(seq.spawn_key)
        calendar = replace(config.calendar, wave_depth=0.0, noise_share=0.0)
        orders = TaskFlowModel.from_seed(
            calendar, np.random.SeedSequence(entropy, spawn_key=(*key, 0)), sector_xy=sector_xy
        )
        rng = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(*key, 1)))
        lo, hi = config.wave_period_min
        per_day = np.maximum(np.round(1440.0 / rng.uniform(lo, hi, calendar.num_merchants)), 1)
        period = DAY_S / per_day
        phase = rng.uniform(0.0, 1.0, calendar.num_merchants) * period
        return cls(config, orders, period, phase, entropy, key)  # type: ignore[arg-type]

    # ------------------------------------------------------------------------- volumes
    @property
    def num_sectors(self) -> int:
        return self.config.num_sectors

    @property
    def frame_s(self) -> float:
        return self.config.frame_s

    @property
    def regular_rate(self) -> float:
        """Regular (non-burst) tasks per frame over all sectors, weekly mean."""
        cal = self.config.calendar
        return (cal.mean_rate - cal.burst_rate) * cal.num_sectors

    @property
    def noise_rate(self) -> float:
        """Background tasks per sector-frame."""
        return self.regular_rate * self.config.noise_share / self.num_sectors

    def _day_start_s(self, day: int) -> float:
        """Seconds after frame 0 of the midnight that starts calendar day ``day``."""
        start = self.config.calendar.start_epoch_s
        return (start // int(DAY_S) + day) * DAY_S - start

    def waves(self, day: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The wave calendar of day ``day``: who releases when, and how much is expected.

        Returns:
            ``(start_s, merchant, expected)``: start in seconds after frame 0, the merchant, and
            the expected size at scale 1. # (W,) each, by merchant then time
        """
        day_start = self._day_start_s(day)
        merchant = np.repeat(
            np.arange(self.wave_period_s.size), np.round(DAY_S / self.wave_period_s).astype(int)
        )
        first = np.concatenate([[0], np.cumsum(np.bincount(merchant))[:-1]])
        k = np.arange(merchant.size) - first[merchant]
        period = self.wave_period_s[merchant]
        start = day_start + self.wave_phase_s[merchant] + k * period
        g = self.orders.order_profile(start - period / 2)[np.arange(merchant.size), merchant]
        base = self.regular_rate * (1.0 - self.config.noise_share) / self.frame_s  # per second
        expected = base * self.orders.share[merchant] * period * g
        return start, merchant, expected

    # ------------------------------------------------------------------------- realisation
    def day_releases(self, day: int, scale: float = 1.0) -> Releases:
        """The paced releases of the waves and bursts of calendar day ``day`` (the orders)."""
        return self._day_draws(day, scale)[0]

    def _day_draws(self, day: int, scale: float) -> tuple[Releases, np.random.Generator]:
        """Day ``day``'s waves and bursts, and its generator positioned for the noise draws."""
        cfg = self.config
        key = (*self.spawn_key, 2, day)
        rng = np.random.default_rng(np.random.SeedSequence(self.entropy, spawn_key=key))
        N = self.num_sectors
        start, merchant, expected = self.waves(day)
        W = start.size
        shape = cfg.wave_size_shape
        factor = rng.gamma(shape, 1.0 / shape, W) if math.isfinite(shape) else np.ones(W)
        size = rng.poisson(scale * expected * factor)
        alpha = cfg.wave_concentration * N * self.orders.affinity[merchant]  # (W, N)
        mix = rng.gamma(np.maximum(alpha, 1e-6))
        mix /= np.maximum(mix.sum(axis=1, keepdims=True), 1e-300)
        per_sector = rng.multinomial(size, mix)  # (W, N)
        lo, hi = cfg.wave_duration
        duration = self.wave_period_s[merchant] * rng.uniform(lo, hi, W)
        offset = rng.uniform(0.0, 1.0, (W, N))
        starts = [np.repeat(start, N)]
        durations = [np.repeat(duration, N)]
        counts = [per_sector.ravel()]
        offsets = [offset.ravel()]
        sectors = [np.tile(np.arange(N), W)]
        waves = [np.repeat(np.arange(W), N)]
        for b, (first, length, burst_sectors, per_frame) in enumerate(self.orders.bursts(day)):
            n = rng.poisson(scale * per_frame * length)
            starts.append(np.full(n.size, first * self.frame_s))
            durations.append(np.full(n.size, length * self.frame_s))
            counts.append(n)
            offsets.append(rng.uniform(0.0, 1.0, n.size))
            sectors.append(burst_sectors)
            waves.append(np.full(n.size, W + b))
        wave = np.concatenate(waves)
        releases = Releases(
            start_s=np.concatenate(starts),
            duration_s=np.concatenate(durations),
            sector=np.concatenate(sectors).astype(np.int64),
            count=np.concatenate(counts).astype(np.int64),
            offset=np.concatenate(offsets),
            wave=wave,
            burst=wave >= W,
        )
        return releases, rng

    def _day_events(self, day: int, scale: float) -> FlowEvents:
        """Every task released by the waves, bursts and noise of calendar day ``day``."""
        N = self.num_sectors
        rel, rng = self._day_draws(day, scale)
        m = rel.count
        pair = np.repeat(np.arange(m.size), m)
        i = np.arange(pair.size) - np.repeat(np.cumsum(m) - m, m)
        t0, dur = rel.start_s[pair], rel.duration_s[pair]
        wave_time = t0 + (i + rel.offset[pair]) * dur / m[pair]
        wave_sector = rel.sector[pair]
        # Background noise over the frames that start in this day.
        day_start = self._day_start_s(day)
        f0 = math.ceil(day_start / self.frame_s)
        f1 = math.ceil((day_start + DAY_S) / self.frame_s)
        noise = rng.poisson(scale * self.noise_rate, (max(f1 - f0, 0), N))
        cell = np.repeat(np.arange(noise.size), noise.ravel())
        frame, noise_sector = np.divmod(cell, N)
        noise_time = (f0 + frame + rng.uniform(0.0, 1.0, cell.size)) * self.frame_s
        return FlowEvents(
            time_s=np.concatenate([wave_time, noise_time]),
            sector=np.concatenate([wave_sector, noise_sector]).astype(np.int64),
            origin_s=np.concatenate([t0, np.full(cell.size, np.nan)]),
        )

    def events(self, start_frame: int, num_frames: int, scale: float = 1.0) -> FlowEvents:
        """Tasks released in frames ``start_frame .. start_frame + num_frames - 1``, in time order.

        A pure function of the model, the frame and ``scale`` (a multiplier of every expected
        volume: waves, bursts and noise).
        """
        check_range(start_frame, num_frames)
        if not (is_real(scale) and math.isfinite(scale) and scale >= 0):
            raise ValueError(f"scale must be a finite number >= 0, got {scale!r}")
        empty = np.zeros(0)
        if num_frames == 0:
            return FlowEvents(empty, empty.astype(np.int64), empty)
        first_day = max(
            self.orders.day_of_frame(start_frame) - 1, 0
        )  # waves of the day before spill
        last_day = self.orders.day_of_frame(start_frame + num_frames - 1)
        parts = [self._day_events(d, float(scale)) for d in range(first_day, last_day + 1)]
        time = np.concatenate([p.time_s for p in parts])
        lo, hi = start_frame * self.frame_s, (start_frame + num_frames) * self.frame_s
        keep = np.flatnonzero((time >= lo) & (time < hi))
        keep = keep[np.argsort(time[keep], kind="stable")]
        return FlowEvents(
            time_s=time[keep],
            sector=np.concatenate([p.sector for p in parts])[keep],
            origin_s=np.concatenate([p.origin_s for p in parts])[keep],
        )

    def sample_counts(self, start_frame: int, num_frames: int, scale: float = 1.0) -> np.ndarray:
        """Tasks released per frame and sector. # (num_frames, num_sectors) int64"""
        events = self.events(start_frame, num_frames, scale)
        return events.counts(start_frame, num_frames, self.num_sectors, self.frame_s)

    # ------------------------------------------------------------------------- expectations
    def _expected_by_start(self, lo: int, hi: int, depth: int) -> np.ndarray:
        """Expected releases (scale 1) at frame ``a + d`` of the waves that start in frame ``a``,
        for ``a`` in ``[lo, hi)`` and ``d < depth``. # (hi - lo, depth, N)"""
        N, fs = self.num_sectors, self.frame_s
        out = np.zeros((hi - lo, depth, N))
        first_day = max(self.orders.day_of_frame(lo) - 1, 0)
        q = (np.arange(_DURATION_QUANTILES) + 0.5) / _DURATION_QUANTILES
        d_lo, d_hi = self.config.wave_duration
        share = d_lo + (d_hi - d_lo) * q  # (Q,) duration as a share of the period
        for day in range(first_day, self.orders.day_of_frame(max(hi - 1, lo)) + 1):
            start, merchant, expected = self.waves(day)
            a = np.floor(start / fs).astype(np.int64)
            keep = (a >= lo) & (a < hi)
            start, merchant, expected, a = start[keep], merchant[keep], expected[keep], a[keep]
            if not a.size:
                continue
            dur = self.wave_period_s[merchant][:, None] * share[None, :]  # (W, Q)
            for d in range(depth):
                f0 = (a + d) * fs
                end = np.minimum((f0 + fs)[:, None], start[:, None] + dur)
                overlap = np.clip(end - np.maximum(f0, start)[:, None], 0.0, None)
                frac = (overlap / dur).mean(axis=1)  # (W,)
                weight = (expected * frac)[:, None] * self.orders.affinity[merchant]  # (W, N)
                np.add.at(out[:, d], a - lo, weight)
        return out

    def intensity(self, start_frame: int, num_frames: int, bursts: bool = True) -> np.ndarray:
        """Expected tasks per frame and sector at scale 1 (waves, bursts, noise). # (T, N)

        The bursts are those of the calendar (their timing is part of the model); ``bursts=False``
        leaves them out: the regular flow alone.
        """
        check_range(start_frame, num_frames)
        N = self.num_sectors
        lam = np.full((num_frames, N), self.noise_rate)
        if num_frames == 0:
            return lam
        longest = math.ceil(float(self.wave_period_s.max()) / self.frame_s) + 1
        lo = max(start_frame - longest, 0)
        by_start = self._expected_by_start(lo, start_frame + num_frames, longest + 1)
        for d in range(longest + 1):
            # waves starting at a contribute by_start[a - lo, d] to frame a + d
            src = by_start[:, d]
            frames = np.arange(lo, start_frame + num_frames) + d - start_frame
            ok = (frames >= 0) & (frames < num_frames)
            lam[frames[ok]] += src[ok]
        if bursts:
            self.orders.add_bursts(lam, start_frame)
        return lam

    # ------------------------------------------------------------------------- oracle
    def oracle_forecast(
        self, origins: np.ndarray, horizon: int, scale: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """The flow oracle's forecasts made at frames ``origins`` (see the module docstring).

        The forecast made at frame ``t0`` covers frames ``t0 .. t0 + horizon - 1``: the exact
        remaining releases of the waves and bursts that started before ``t0``'s start, plus
        the expected releases of the calendar's waves starting later, the noise rate and the
        mean burst rate. What a wave starting at or after ``t0`` will hold changes nothing in it.

        Args:
            origins: Forecast frames (model frames, ``>= 0``). # (W,)
            horizon: Frames forecast (``>= 1``).
            scale: The volume multiplier the flow was realised at.

        Returns:
            ``mean`` and ``std`` (the Poisson-like spread of what is not yet known, floored at
            1e-3). # (W, horizon, N) each
        """
        origins = np.asarray(origins, dtype=np.int64).ravel()
        if origins.size and origins.min() < 0:
            raise ValueError(f"forecast frames must be >= 0, got {int(origins.min())}")
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        N, H = self.num_sectors, int(horizon)
        mean = np.zeros((origins.size, H, N))
        std = np.zeros_like(mean)
        order = np.argsort(origins, kind="stable")
        chunk_frames = 4096
        i = 0
        while i < order.size:
            lo = int(origins[order[i]])
            j = int(np.searchsorted(origins[order], lo + chunk_frames, side="left"))
            sel = order[i:j]
            m, s = self._oracle_chunk(origins[sel] - lo, lo, lo + chunk_frames + H, H, scale)
            mean[sel], std[sel] = m, s
            i = j
        return mean, np.maximum(std, 1e-3)

    def _oracle_chunk(
        self, rel: np.ndarray, lo: int, hi: int, H: int, scale: float
    ) -> tuple[np.ndarray, np.ndarray]:
        N, fs = self.num_sectors, self.frame_s
        T = hi - lo
        events = self.events(lo, T, scale)
        waved = ~np.isnan(events.origin_s)
        f = np.floor(events.time_s[waved] / fs).astype(np.int64) - lo
        a = np.floor(events.origin_s[waved] / fs).astype(np.int64) - lo
        sector = events.sector[waved]
        released = np.bincount(f * N + sector, minlength=T * N).reshape(T, N).astype(np.float64)
        d = f - a
        late = (a >= 0) & (d < H)  # started inside the chunk, at most H - 1 frames before
        late_by_start = np.bincount(
            (a[late] * H + d[late]) * N + sector[late], minlength=T * H * N
        ).reshape(T, H, N)
        expected_by_start = scale * self._expected_by_start(lo, hi, H)  # (T, H, N)
        cal = self.config.calendar
        weight = self.orders.share @ self.orders.affinity * N  # (N,) mean sector weight
        prior = scale * (self.noise_rate + cal.burst_rate * weight)  # (N,)
        W = rel.size
        mean = np.zeros((W, H, N))
        unknown = np.zeros((W, H, N))
        for k in range(H):
            frame = rel + k
            known = released[frame]
            pending = np.zeros((W, N))
            for dd in range(k + 1):
                known = known - late_by_start[frame - dd, dd]
                pending += expected_by_start[frame - dd, dd]
            unknown[:, k] = pending + prior
            mean[:, k] = known + unknown[:, k]
        return mean, np.sqrt(unknown)


@dataclass(frozen=True)
class FlowSource:
    """The realisation behind a generated data set: frame ``i`` of the data set is frame
    ``first_frame + i`` of ``model`` realised at ``scale``. Privileged (``flow-oracle``)."""

    model: WaveFlowModel
    scale: float = 1.0
    first_frame: int = 0

    def shifted(self, frames: int) -> FlowSource:
        """The source of a slice that starts ``frames`` frames later."""
        return replace(self, first_frame=self.first_frame + int(frames))
