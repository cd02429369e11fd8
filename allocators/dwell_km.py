"""``dwell-km``: null-km's matcher plus idle robots held at home positions planned from history.

The strongest policy here without foresight, and the control a gain of foresight is measured
against. Real tasks are served by ``null-km``'s matcher
(:class:`~warehouse_env.sim.matching.RealTaskMatcher`, bit for bit the same decisions); the
robots it leaves idle are sent to **home positions**, a quota per sector
(:mod:`warehouse_env.sim.dwell_plan`) at the sector's greedy p-median homes of past pickups, and
held there (:func:`~warehouse_env.sim.holding.fill_held_targets`) until the matcher gives them a
real task. The quotas are made, once a frame, from the **pre-episode history only** (its calendar
rate over the next ``horizon_frames`` frames), never from the episode: changing the episode's
future tasks leaves the plan unchanged.

The same policy with a ``forecaster`` makes its quotas from the forecast instead of the
calendar (``hybrid-km`` with ``floor="dwell"``, :func:`make_dwell_hybrid`): fed a forecast equal
to the history's calendar (:class:`~warehouse_env.sim.dwell_plan.CalendarForecaster`) it is
``dwell-km``, and what it gains over ``dwell-km`` is what the forecast adds.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np

from allocators.hybrid_rounds import Forecaster, round_forecast
from allocators.registry import register
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.sim.allocation import AllocationView, Assignment
from warehouse_env.sim.dwell_plan import (
    CalendarRates,
    DwellConfig,
    calendar_expected,
    calendar_table,
    dwell_quotas,
    dwell_quotas_and_shares,
    margin_targets,
    share_margin_targets,
)
from warehouse_env.sim.holding import fill_held_targets, held_per_sector
from warehouse_env.sim.matching import EXACT_TIES_UP_TO, RealTaskMatcher, RealTaskWeights
from warehouse_env.world.placement import sector_anchors
from warehouse_env.world.warehouse import Warehouse

_DWELL_FIELDS = {f.name for f in fields(DwellConfig)}
_WEIGHT_FIELDS = {f.name for f in fields(RealTaskWeights)}


class DwellKMAllocator:
    """Real tasks by null-km's matcher, idle robots at planned homes (module docstring).

    Args:
        config: The plan's settings; keyword arguments override single fields.
        past: The task-flow history before the episode (its calendar makes the quotas); None =
            every sector alike.
        pickup_counts: Past pickups per node, for the homes (``placement="pickups"``); None =
            uniform over each sector's storage nodes. # (num_nodes,)
        forecaster: Make the quotas from this forecast (``predict(history) -> Forecast``)
            instead of the calendar.
        weights: The real-task matcher's weights (null-km's when None).
        oracle: Make the quotas from the episode's true future counts (a bound: ``oracle-km``
            with ``floor="dwell"``), not from history.
        exact_ties_up_to: The matcher's switch to the reduced matching
            (:func:`~warehouse_env.sim.matching.match_or_stay`).
        **overrides: Fields of :class:`DwellConfig` or of
            :class:`~warehouse_env.sim.matching.RealTaskWeights`.
    """

    name = "dwell-km"

    def __init__(
        self,
        config: DwellConfig | None = None,
        past: TaskFlowDataset | None = None,
        pickup_counts: np.ndarray | None = None,
        forecaster: Forecaster | None = None,
        weights: RealTaskWeights | None = None,
        oracle: bool = False,
        exact_ties_up_to: int = EXACT_TIES_UP_TO,
        **overrides: Any,
    ) -> None:
        unknown = set(overrides) - _DWELL_FIELDS - _WEIGHT_FIELDS
        if unknown:
            raise ValueError(
                f"unknown dwell-km option(s) {sorted(unknown)}; known: "
                f"{sorted(_DWELL_FIELDS | _WEIGHT_FIELDS)}"
            )
        base = config or DwellConfig()
        plan = {k: v for k, v in overrides.items() if k in _DWELL_FIELDS}
        self.config = DwellConfig(**{**base.__dict__, **plan}) if plan else base
        matcher = {k: v for k, v in overrides.items() if k in _WEIGHT_FIELDS}
        base_w = weights or RealTaskWeights()
        self.weights = RealTaskWeights(**{**base_w.__dict__, **matcher}) if matcher else base_w
        self.past = past
        self.pickup_counts = pickup_counts
        self.forecaster = forecaster
        self.oracle = oracle
        self.matcher = RealTaskMatcher(self.weights, exact_ties_up_to)
        self._calendar: CalendarRates | None = (
            calendar_table(past, self.config.calendar) if past is not None else None
        )
        self._homes = np.zeros((0, 1), dtype=np.int64)  # (λ, H)
        self._homes_for: Warehouse | None = None
        self.quota = np.zeros(0, dtype=np.int64)  # (λ,) the plan in force
        self.share = np.zeros(0, dtype=np.float64)  # (λ,) its unrounded shares (share_margin)
        self._frame = -1
        self._num_robots = 0

    def reset(self, warehouse: Warehouse, num_robots: int) -> None:
        self.matcher.reset(warehouse, num_robots)
        self._frame = -1
        lam = warehouse.sectors.num_sectors
        self.quota = np.zeros(lam, dtype=np.int64)
        self._num_robots = int(num_robots)
        if warehouse is not self._homes_for:  # homes depend on the map and the past only
            pickups = self.pickup_counts if self.config.placement == "pickups" else None
            self._homes = sector_anchors(warehouse, self.config.max_per_sector, pickups).nodes
            self._homes_for = warehouse

    def expected(self, view: AllocationView, frame: int) -> np.ndarray:
        """Expected tasks per sector over the next ``horizon_frames`` frames, from the
        calendar (or the forecaster). # (λ,)"""
        h, lam = self.config.horizon_frames, self._homes.shape[0]
        if self.oracle or self.forecaster is not None:
            forecast = round_forecast(
                view,
                self.forecaster,
                self.past,
                oracle=self.oracle,
                horizon_frames=h,
                num_sectors=lam,
            )
            return np.ascontiguousarray(forecast.mean[:, :h]).sum(axis=1)
        if self._calendar is None:
            return np.ones(lam)
        assert self.past is not None  # the calendar is made of it
        return calendar_expected(self._calendar, self.past, frame, h)

    def __call__(self, view: AllocationView) -> Assignment:
        frame = int(np.floor(view.now_s / view.frame_s))
        if frame != self._frame:
            self._frame = frame
            constant = self.config.rule == "constant"  # needs no rate
            expected = np.zeros(self.quota.size) if constant else self.expected(view, frame)
            if self.config.share_margin is not None:
                self.quota, self.share = dwell_quotas_and_shares(
                    expected, self.config, self._num_robots
                )
            else:
                self.quota = dwell_quotas(expected, self.config, self._num_robots)
        real = self.matcher(view)
        target = self.quota
        cap = self._homes.shape[1]
        if self.config.share_margin is not None:  # keep held robots up to share + margin
            target = share_margin_targets(
                self.quota, self.share, held_per_sector(view), self.config.share_margin, cap
            )
        elif self.config.release_margin:  # keep held robots until the quota falls past it
            target = margin_targets(
                self.quota, held_per_sector(view), self.config.release_margin, cap
            )
        hold = fill_held_targets(view, real, self._homes, target)
        return real if len(hold) == 0 else Assignment.concat([real, hold])


def _make_dwell(**kwargs: Any) -> DwellKMAllocator:
    kwargs.pop("forecaster", None)  # no foresight: the calendar of the history only
    return DwellKMAllocator(**kwargs)


def make_dwell_hybrid(
    forecaster: Forecaster | None = None, oracle: bool = False, **kwargs: Any
) -> DwellKMAllocator:
    """``hybrid-km`` on a dwell floor: dwell-km's plan made from ``forecaster``'s forecast
    (``oracle``: from the true future counts, ``oracle-km`` on a dwell floor)."""
    if forecaster is None and not oracle:
        raise ValueError(
            "hybrid-km needs a forecaster (any object with predict(history) -> Forecast); use "
            "oracle-km for the true future flow, dwell-km for the history's calendar"
        )
    policy = DwellKMAllocator(forecaster=forecaster, oracle=oracle, **kwargs)
    policy.name = "oracle-km" if oracle else "hybrid-km"
    return policy


register("dwell-km", _make_dwell)
