"""The parameters of the wave-released task flow: :class:`WaveFlowConfig`, checked when built.

A wave flow's configuration is the merchants' calendar
(:class:`~warehouse_env.flow.merchant_config.TaskFlowConfig`: shifts, weekdays, affinity, bursts,
volume) plus what the WMS adds to it: the wave periods, how long a wave's release lasts, how
lumpy its size is, how concentrated its sector mix is, and the background noise. It lives apart
from the model (:mod:`warehouse_env.flow.waves`) because the profiles
(:mod:`warehouse_env.flow.profiles`) and scenarios build configurations without drawing a model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from warehouse_env.flow.common import FRAME_S, is_real
from warehouse_env.flow.merchant_config import TaskFlowConfig

__all__ = ["WaveFlowConfig"]


def _bad(name: str, value: Any, want: str) -> ValueError:
    return ValueError(f"WaveFlowConfig.{name} must be {want}, got {value!r}")


@dataclass(frozen=True)
class WaveFlowConfig:
    """Parameters of the wave-released task flow (see :mod:`warehouse_env.flow.waves`).

    Attributes:
        calendar: The merchants' order calendar and bursts: shifts, weekday weights, jitter,
            sector affinity, burst rate, size and length, ``num_sectors``, ``frame_s``,
            ``num_merchants``, ``mean_rate``, ``start`` (a legacy config; its ``wave_*``,
            ``noise_share`` and ``dispersion`` fields are not used here).
        wave_period_min: ``(low, high)`` minutes between a merchant's waves (0 < low <= high
            <= 1440); each merchant's is drawn uniformly and rounded to divide a day.
        wave_duration: ``(low, high)`` share of the period a wave's release lasts
            (0 < low <= high <= 1).
        wave_size_shape: Gamma shape of a wave's size factor (> 0); ``inf``: Poisson sizes.
        wave_concentration: Dirichlet concentration ``c`` of a wave's sector mix around the
            merchant's affinity (> 0); smaller means fewer sectors per wave.
        noise_share: Share of the regular volume that is Poisson background noise, ``[0, 1)``.
    """

    calendar: TaskFlowConfig
    wave_period_min: tuple[float, float] = (10.0, 30.0)
    wave_duration: tuple[float, float] = (0.7, 1.0)
    wave_size_shape: float = 4.0
    wave_concentration: float = 0.3
    noise_share: float = 0.05

    def __post_init__(self) -> None:
        if not isinstance(self.calendar, TaskFlowConfig):
            raise _bad("calendar", self.calendar, "a TaskFlowConfig")
        for name, high in (("wave_period_min", 1440.0), ("wave_duration", 1.0)):
            pair = getattr(self, name)
            ok = isinstance(pair, (tuple, list)) and len(pair) == 2
            ok = ok and all(is_real(x) and math.isfinite(x) for x in pair)
            if not ok or not 0 < pair[0] <= pair[1] <= high:
                raise _bad(name, pair, f"(low, high) with 0 < low <= high <= {high:g}")
            object.__setattr__(self, name, (float(pair[0]), float(pair[1])))
        shape = self.wave_size_shape
        if not (is_real(shape) and not math.isnan(shape) and shape > 0):
            raise _bad("wave_size_shape", shape, "a number > 0 (inf for Poisson sizes)")
        conc = self.wave_concentration
        if not (is_real(conc) and math.isfinite(conc) and conc > 0):
            raise _bad("wave_concentration", conc, "a finite number > 0")
        noise = self.noise_share
        if not (is_real(noise) and math.isfinite(noise) and 0 <= noise < 1):
            raise _bad("noise_share", noise, "a finite number in [0, 1)")

    @classmethod
    def for_sectors(
        cls, num_sectors: int, frame_s: float = FRAME_S, **overrides: Any
    ) -> WaveFlowConfig:
        """The default wave flow over ``num_sectors`` sectors (what a scenario uses)."""
        return cls(calendar=TaskFlowConfig(num_sectors=num_sectors, frame_s=frame_s), **overrides)

    @property
    def num_sectors(self) -> int:
        return self.calendar.num_sectors

    @property
    def frame_s(self) -> float:
        return float(self.calendar.frame_s)

    @property
    def mean_rate(self) -> float:
        return float(self.calendar.mean_rate)

    @property
    def frames_per_day(self) -> float:
        return self.calendar.frames_per_day

    @property
    def start(self) -> str:
        return self.calendar.start
