"""The parameters of the merchants' calendar and the legacy Poisson flow: :class:`TaskFlowConfig`.

Both task flows read the same calendar: shifts, weekday weights, merchant jitter, sector affinity,
bursts, the volume (``mean_rate``), the frame length and the start time. The wave flow
(:class:`~warehouse_env.flow.wave_config.WaveFlowConfig`) holds one of these as its ``calendar``;
the legacy Poisson flow also reads its ``wave_*``, ``noise_share`` and ``dispersion`` fields. The
configuration and its validation live here, apart from the model drawn from it
(:mod:`warehouse_env.flow.merchants`), because a profile is a configuration and needs no model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from warehouse_env.flow.common import DAY_S, FRAME_S, is_real

__all__ = ["TaskFlowConfig"]


def _bad(name: str, value: Any, want: str) -> ValueError:
    return ValueError(f"TaskFlowConfig.{name} must be {want}, got {value!r}")


@dataclass(frozen=True)
class TaskFlowConfig:
    """Parameters of the merchants' calendar and of the legacy Poisson flow.

    The model they parametrise is described in :mod:`warehouse_env.flow.merchants`.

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
        day_frames = DAY_S / float(self.frame_s)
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
        return DAY_S / self.frame_s

    @property
    def burst_rate(self) -> float:
        """Expected burst tasks per sector-frame over a week."""
        return self.bursts_per_day * self.burst_size / (self.frames_per_day * self.num_sectors)

    @property
    def start_epoch_s(self) -> int:
        """Time of frame 0 in seconds since the Unix epoch."""
        return int(np.datetime64(self.start, "s").astype(np.int64))
