"""Where idle robots dwell: home-position quotas per sector from the task flow's history.

The classic idle-vehicle-positioning rule of AGV and AS/RS practice (Egbelu & Wu 1993;
Gademann & van de Velde 2000; Roy et al. 2015): an idle vehicle waits at a **home position**
chosen from where demand has come from, so the next request is near. ``dwell-km``
(:mod:`allocators.dwell_km`) holds robots at such homes; this module says how many per sector
(the *quota*) from the expected tasks per sector ``m_s`` over the next ``horizon_frames``
frames. Where inside a sector is :func:`warehouse_env.world.placement.sector_anchors` (weighted
medians of past pickup nodes).

**Quota rules** (:func:`dwell_quotas`), ``D`` robots in all (``round(fleet_share * R)`` of a
fleet of ``R``, or ``round(per_sector * λ)`` when ``fleet_share`` is None), at most
``max_per_sector`` per sector:

* ``constant``: ``K = per_sector`` robots in every sector, whatever the flow (the residual env's
  constant hold);
* ``proportional``: ``D`` shared in proportion to ``m_s`` (largest remainders, capped);
* ``sqrt``: ``D`` shared in proportion to ``sqrt(m_s)`` (the square-root rule of facility
  sizing: fewer robots where demand is high, more where it is thin, than proportional);
* ``poisson``: the ``k``-th robot of sector ``s`` is worth ``P(N_s >= k)``, ``N_s ~ Poisson(m_s)``:
  the chance it gets a task of its sector within the window; the ``D`` most valuable
  (sector, k) pairs are held.

**Calendars** (:func:`calendar_table`): ``m_s`` comes from the mean tasks per frame of the
history, in one bin (``static``), per hour of the day (``hour_of_day``) or per hour of the week
(``hour_of_week``): the time-of-day variants change the plan with the hour. A bin without
history falls back to the static mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.stats import poisson

from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.types import Forecast

DwellRule = Literal["constant", "proportional", "sqrt", "poisson"]
Calendar = Literal["static", "hour_of_day", "hour_of_week"]
DWELL_RULES: tuple[str, ...] = ("constant", "proportional", "sqrt", "poisson")
CALENDARS: tuple[str, ...] = ("static", "hour_of_day", "hour_of_week")


@dataclass(frozen=True)
class DwellConfig:
    """How ``dwell-km`` plans its home positions (module docstring).

    Attributes:
        rule: The quota rule: ``constant``, ``proportional``, ``sqrt`` or ``poisson``.
        fleet_share: The plan holds ``D = round(fleet_share * R)`` robots of a fleet of ``R``
            (None: ``per_sector`` sets it). Ignored by the ``constant`` rule.
        per_sector: Robots held per sector on average when ``fleet_share`` is None
            (``constant``: in every sector, a whole number): ``D = round(per_sector * λ)``.
        max_per_sector: Homes per sector: the most robots a sector holds.
        calendar: ``static``, ``hour_of_day`` or ``hour_of_week``: the bins of the history's
            mean rate.
        horizon_frames: The window, in frames, of the expected tasks ``m_s`` a quota is made
            from (and the ``poisson`` rule's window).
        placement: ``pickups`` (homes are the greedy p-median of past pickups) or ``uniform``
            (of the sector's storage nodes, as the residual env places its robots).
        release_margin: A sector gives up held robots only when its quota falls more than this
            below the robots it holds: a plan that moves with a forecast does not pull robots
            away at every small change (each one pulled is a misguided trip).
        share_margin: When set, replaces ``release_margin`` by a margin on the sector's
            unrounded share of ``D``: it keeps up to ``floor(share + share_margin)`` of the
            robots it holds (:func:`share_margin_targets`). 0 is ``release_margin`` 0 and 1
            about ``release_margin`` 1; between them a sector whose share is near 0 lets its
            robot go, which a whole-robot margin never does when the quota is 0 or 1.
            ``proportional`` and ``sqrt`` rules only (the others have no share).
    """

    rule: DwellRule = "proportional"
    fleet_share: float | None = 0.4
    per_sector: float = 1.0
    max_per_sector: int = 4
    calendar: Calendar = "static"
    horizon_frames: int = 10
    placement: Literal["pickups", "uniform"] = "pickups"
    release_margin: int = 1
    share_margin: float | None = None

    def __post_init__(self) -> None:
        if self.rule not in DWELL_RULES:
            raise ValueError(f"DwellConfig.rule must be one of {DWELL_RULES}; got {self.rule!r}")
        if self.calendar not in CALENDARS:
            raise ValueError(
                f"DwellConfig.calendar must be one of {CALENDARS}; got {self.calendar!r}"
            )
        if self.placement not in ("pickups", "uniform"):
            raise ValueError(
                f"DwellConfig.placement must be 'pickups' or 'uniform'; got {self.placement!r}"
            )
        k = self.per_sector
        if isinstance(k, bool) or not isinstance(k, int | float) or not 0 <= k < math.inf:
            raise ValueError(f"DwellConfig.per_sector must be a number >= 0; got {k!r}")
        if self.rule == "constant" and k != int(k):
            raise ValueError(
                f"DwellConfig.per_sector must be a whole number for the constant rule; got {k}"
            )
        share = self.fleet_share
        if share is not None and (
            isinstance(share, bool) or not isinstance(share, int | float) or not 0 <= share <= 1
        ):
            raise ValueError(
                f"DwellConfig.fleet_share must lie in [0, 1] or be None; got {share!r}"
            )
        for name in ("max_per_sector", "horizon_frames"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"DwellConfig.{name} must be a positive integer; got {value!r}")
        margin = self.release_margin
        if isinstance(margin, bool) or not isinstance(margin, int) or margin < 0:
            raise ValueError(f"DwellConfig.release_margin must be an integer >= 0; got {margin!r}")
        share_margin = self.share_margin
        if share_margin is not None:
            if (
                isinstance(share_margin, bool)
                or not isinstance(share_margin, int | float)
                or not 0 <= share_margin < math.inf
            ):
                raise ValueError(
                    f"DwellConfig.share_margin must be a number >= 0 or None; got {share_margin!r}"
                )
            if self.rule not in ("proportional", "sqrt"):
                raise ValueError(
                    "DwellConfig.share_margin needs the proportional or sqrt rule (a share of "
                    f"D per sector); the {self.rule} rule has none"
                )


def capped_shares(weights: np.ndarray, total: int, cap: int) -> np.ndarray:
    """``total`` whole robots shared in proportion to ``weights``, at most ``cap`` each.

    Shares above ``cap`` are fixed at it and the rest shared again among the others
    (:func:`share_values`); then each sector gets the floor of its share and the largest
    remainders get one more (ties to the lower index). All-zero weights share evenly.
    # (λ,) int64

    Raises:
        ValueError: Negative or non-finite weights.
    """
    return round_shares(share_values(weights, total, cap), total, cap)


def round_shares(share: np.ndarray, total: int, cap: int) -> np.ndarray:
    """The whole robots of :func:`capped_shares` from its unrounded ``share`` (of
    :func:`share_values`): the floor of each, then one more for the largest remainders (ties to
    the lower index) until ``total`` (at most ``cap`` a sector) is reached. # (λ,) int64"""
    lam = share.size
    total = min(int(total), lam * cap)
    if total <= 0 or lam == 0:
        return np.zeros(lam, dtype=np.int64)
    quota = np.minimum(np.floor(share + 1e-9), cap).astype(np.int64)
    remainder = np.where(quota < cap, share - quota, -np.inf)
    short = total - int(quota.sum())
    if short > 0:
        order = np.lexsort((np.arange(lam), -remainder))  # largest remainder, lower index first
        quota[order[:short]] += 1
    return quota


def share_values(weights: np.ndarray, total: int, cap: int) -> np.ndarray:
    """The unrounded shares of ``total`` robots in proportion to ``weights``, at most ``cap``
    each: the shares above ``cap`` fixed at it and the rest shared again. # (λ,) float64

    Raises:
        ValueError: Negative or non-finite weights.
    """
    w = np.asarray(weights, dtype=np.float64)
    if not np.isfinite(w).all() or (w < 0).any():
        raise ValueError(f"quota weights must be finite and >= 0; got {w}")
    lam = w.size
    total = min(int(total), lam * cap)
    if total <= 0 or lam == 0:
        return np.zeros(lam, dtype=np.float64)
    if w.sum() <= 0:
        w = np.ones(lam)
    share = np.zeros(lam)
    fixed = np.zeros(lam, dtype=bool)
    while True:  # fix the sectors whose share passes the cap, share the rest again
        left = total - cap * int(fixed.sum())
        free_w = np.where(fixed, 0.0, w)
        if free_w.sum() <= 0:
            free_w = (~fixed).astype(np.float64)
        share = np.where(fixed, float(cap), left * free_w / free_w.sum())
        over = ~fixed & (share > cap)
        if not over.any():
            break
        fixed |= over
    return share


def poisson_quotas(mean: np.ndarray, total: int, cap: int) -> np.ndarray:
    """The ``total`` most valuable (sector, k) pairs, ``k <= cap``, by ``P(N_s >= k)``,
    ``N_s ~ Poisson(mean_s)``; ties to the lower sector, then the lower ``k``. # (λ,) int64"""
    m = np.asarray(mean, dtype=np.float64)
    if not np.isfinite(m).all() or (m < 0).any():
        raise ValueError(f"expected counts must be finite and >= 0; got {m}")
    lam = m.size
    total = min(int(total), lam * cap)
    if total <= 0:
        return np.zeros(lam, dtype=np.int64)
    k = np.arange(1, cap + 1)
    value = poisson.sf(k[None, :] - 1, m[:, None])  # (λ, cap) P(N >= k)
    sector = np.repeat(np.arange(lam), cap)
    order = np.lexsort((np.tile(k, lam), sector, -value.ravel()))
    return np.bincount(sector[order[:total]], minlength=lam).astype(np.int64)


def held_total(config: DwellConfig, num_sectors: int, num_robots: int) -> int:
    """``D``, the robots the plan holds in all (module docstring)."""
    if config.rule == "constant":
        return min(int(config.per_sector), config.max_per_sector) * num_sectors
    if config.fleet_share is not None:
        return round(config.fleet_share * num_robots)
    return round(config.per_sector * num_sectors)


def dwell_quotas(expected: np.ndarray, config: DwellConfig, num_robots: int) -> np.ndarray:
    """Robots to hold per sector, from the expected tasks per sector over the window, for a
    fleet of ``num_robots``. # (λ,) int64 (module docstring)."""
    m = np.asarray(expected, dtype=np.float64)
    lam, cap = m.size, config.max_per_sector
    if config.rule == "constant":
        return np.full(lam, min(int(config.per_sector), cap), dtype=np.int64)
    total = held_total(config, lam, num_robots)
    if config.rule == "poisson":
        return poisson_quotas(m, total, cap)
    return round_shares(dwell_shares(m, config, num_robots), total, cap)


def dwell_shares(expected: np.ndarray, config: DwellConfig, num_robots: int) -> np.ndarray:
    """The unrounded shares :func:`dwell_quotas` rounds (``proportional`` and ``sqrt``).
    # (λ,) float64

    Raises:
        ValueError: Another rule (it has no share).
    """
    if config.rule not in ("proportional", "sqrt"):
        raise ValueError(f"the {config.rule} rule has no share of D per sector")
    m = np.asarray(expected, dtype=np.float64)
    weights = np.sqrt(np.maximum(m, 0.0)) if config.rule == "sqrt" else m
    return share_values(weights, held_total(config, m.size, num_robots), config.max_per_sector)


def dwell_quotas_and_shares(
    expected: np.ndarray, config: DwellConfig, num_robots: int
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`dwell_quotas` and the unrounded shares it rounds, computed once
    (``proportional`` and ``sqrt``; what ``DwellConfig.share_margin`` needs). # (λ,) each"""
    share = dwell_shares(expected, config, num_robots)
    total = held_total(config, share.size, num_robots)
    return round_shares(share, total, config.max_per_sector), share


def share_margin_targets(
    quota: np.ndarray, share: np.ndarray, held_now: np.ndarray, margin: float, cap: int
) -> np.ndarray:
    """The held targets in force under a margin on the unrounded share
    (``DwellConfig.share_margin``): ``quota``, except that a sector keeps up to ``floor(share +
    margin)`` of the robots it holds, at most ``cap``. # (λ,) int64

    Args:
        quota: The plan's robots per sector (the rounded ``share``). # (λ,)
        share: The unrounded share of each sector. # (λ,)
        held_now: Robots held per sector now (heading to a home or waiting there). # (λ,)
        margin: Robots, fractional, a sector may hold above its share.
        cap: Homes per sector.
    """
    keep = np.minimum(held_now, np.floor(share + margin + 1e-9).astype(np.int64))
    return np.minimum(np.maximum(quota, keep), cap)


def margin_targets(quota: np.ndarray, held_now: np.ndarray, margin: int, cap: int) -> np.ndarray:
    """The held targets in force: ``quota``, except that a sector keeps the robots it holds until
    its quota falls more than ``margin`` below them (``DwellConfig.release_margin``), at most
    ``cap`` (its homes). With ``margin`` 0 the quota itself. # (λ,) int64

    Args:
        quota: The plan's robots per sector. # (λ,)
        held_now: Robots held per sector now (heading to a home or waiting there). # (λ,)
        margin: Robots a sector may hold above its quota before it gives one up.
        cap: Homes per sector.
    """
    if not margin:
        return quota
    keep = np.minimum(held_now, quota + margin)
    return np.minimum(np.maximum(quota, keep), cap)


def _seconds(time: np.datetime64) -> np.datetime64:
    """``time`` at 1 s resolution."""
    return np.datetime64(time).astype("datetime64[s]")


def _bins(start: np.datetime64, interval_s: float, frames: np.ndarray, calendar: str) -> np.ndarray:
    """The calendar bin of each frame index counted from ``start``. # (frames,) int64"""
    if calendar == "static":
        return np.zeros(frames.size, dtype=np.int64)
    # Seconds since Monday 1970-01-05 00:00 (1970-01-01 was a Thursday).
    monday = np.datetime64("1970-01-05T00:00:00", "s")
    offset = float((_seconds(start) - monday) / np.timedelta64(1, "s"))
    seconds = offset + frames.astype(np.float64) * interval_s
    hour = np.floor(seconds / 3600.0).astype(np.int64)
    return hour % 24 if calendar == "hour_of_day" else hour % (24 * 7)


@dataclass(frozen=True, eq=False)
class CalendarRates:
    """The history's mean tasks per frame in each calendar bin (:func:`calendar_table`).

    Attributes:
        table: Mean tasks per frame per bin and sector. # (bins, λ)
        calendar: Which bins.
        start_time: Time of the history's frame 0.
        interval_s: Frame length, seconds.
    """

    table: np.ndarray  # (bins, λ)
    calendar: str
    start_time: np.datetime64
    interval_s: float

    def rates(self, first_time: np.datetime64, frames: int) -> np.ndarray:
        """Mean tasks per frame of the ``frames`` frames from ``first_time`` on. # (λ, frames)"""
        offset = (_seconds(first_time) - _seconds(self.start_time)) / np.timedelta64(1, "s")
        first = round(float(offset) / self.interval_s)
        index = np.arange(first, first + frames)
        bins = _bins(self.start_time, self.interval_s, index, self.calendar)
        return np.ascontiguousarray(self.table[bins].T)


def frame_time(history: TaskFlowDataset, frame: int) -> np.datetime64:
    """The time of frame ``frame`` counted from ``history``'s start (it may lie past its end)."""
    return _seconds(history.start_time) + np.timedelta64(round(frame * history.interval_s), "s")


def calendar_expected(
    calendar: CalendarRates, past: TaskFlowDataset, frame: int, horizon_frames: int
) -> np.ndarray:
    """Expected tasks per sector over the ``horizon_frames`` frames from the episode's frame
    ``frame`` on (frame 0 is the first after ``past``), by the calendar: the ``m_s`` a quota is
    made from. # (λ,)"""
    first = frame_time(past, past.num_frames + frame)
    return calendar.rates(first, horizon_frames).sum(axis=1)


def calendar_table(history: TaskFlowDataset, calendar: str) -> CalendarRates:
    """Per-bin mean counts of ``history`` (module docstring); an empty bin has the static mean."""
    if calendar not in CALENDARS:
        raise ValueError(f"calendar must be one of {CALENDARS}; got {calendar!r}")
    counts = np.asarray(history.counts, dtype=np.float64)  # (T, λ)
    counts = counts.reshape(counts.shape[0], -1)[:, : history.num_sectors]
    frames = counts.shape[0]
    if frames == 0:
        raise ValueError("a calendar needs at least one frame of history")
    bins = _bins(history.start_time, history.interval_s, np.arange(frames), calendar)
    size = {"static": 1, "hour_of_day": 24, "hour_of_week": 168}[calendar]
    sums = np.zeros((size, counts.shape[1]))
    np.add.at(sums, bins, counts)
    n = np.bincount(bins, minlength=size).astype(np.float64)
    static = counts.mean(axis=0)
    table = np.where(n[:, None] > 0, sums / np.maximum(n, 1.0)[:, None], static[None, :])
    return CalendarRates(table, calendar, history.start_time, float(history.interval_s))


class CalendarForecaster:
    """Forecasts the history's calendar: the mean of the bin of each coming frame.

    What ``dwell-km`` plans from, as a forecaster: a forecast-driven plan fed this forecast is
    ``dwell-km``'s plan. Made of the pre-episode past only; ``predict`` forecasts the frames
    after the end of the history it is given, by their time.

    Args:
        past: The history the calendar is made of.
        calendar: ``static``, ``hour_of_day`` or ``hour_of_week``.
        horizon: Frames forecast.
    """

    name = "calendar"

    def __init__(self, past: TaskFlowDataset, calendar: str = "static", horizon: int = 10) -> None:
        self.calendar = calendar_table(past, calendar)
        self.horizon = horizon

    def predict(self, history: TaskFlowDataset) -> Forecast:
        mean = self.calendar.rates(frame_time(history, history.num_frames), self.horizon)
        return Forecast(
            mean, np.zeros_like(mean), frame=history.num_frames, frame_s=history.interval_s
        )
