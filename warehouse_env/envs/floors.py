"""What the residual env's action is added to: the null floor (null-km) or the dwell floor.

The residual env (:mod:`warehouse_env.envs.residual`) lets an agent decide, per sector and frame,
how many robots are held there; real tasks always go to null-km's matcher. A *floor* turns the
agent's action into the held targets of each decision step, and is what the zero action plays:

* :class:`NullFloor` (``floor="null"``): the action **is** the target, ``0 .. H`` robots per
  sector at the sector's ``H`` anchors (uniform p-median of its storage nodes). The zero action
  holds nothing: ``null-km`` bit for bit.
* :class:`DwellFloor` (``floor="dwell"``): the target is ``dwell-km``'s quota (the plan from the
  scenario's *pre-episode history*, :mod:`warehouse_env.sim.dwell_plan`, with its default, tuned
  settings) **plus a deviation** ``-H .. H`` chosen by the agent, clipped to ``0 ..
  max_per_sector``, at ``dwell-km``'s homes (p-median of past pickups), with its release
  margin. The action codes are zigzag so that code 0 is no deviation: ``0 -> 0, 1 -> +1,
  2 -> -1, 3 -> +2, 4 -> -2, ...``. The zero action is ``dwell-km`` bit for bit, so an agent
  learns deviations from the best static plan instead of rediscovering it.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from warehouse_env.sim.allocation import AllocationView
from warehouse_env.sim.dwell_plan import (
    CalendarRates,
    DwellConfig,
    calendar_expected,
    calendar_table,
    dwell_quotas,
    margin_targets,
)
from warehouse_env.sim.holding import held_per_sector
from warehouse_env.sim.scenario import Scenario
from warehouse_env.world.placement import sector_anchors
from warehouse_env.world.warehouse import Warehouse

FLOORS = ("null", "dwell")


def zigzag_deviation(codes: np.ndarray) -> np.ndarray:
    """Action codes ``0, 1, 2, 3, 4, ...`` as deviations ``0, +1, -1, +2, -2, ...``. # like codes"""
    c = np.asarray(codes, dtype=np.int64)
    magnitude = (c + 1) // 2
    return np.where(c % 2 == 1, magnitude, -magnitude)


class HoldFloor(Protocol):
    """Turns the residual env's action into held targets (module docstring)."""

    name: str
    homes: np.ndarray  # (λ, H_homes) home nodes of every sector, best first
    codes: int  # action values per sector: 0 .. codes - 1

    def reset(self, scenario: Scenario) -> None:
        """Starts an episode of ``scenario``."""
        ...

    def targets(self, view: AllocationView, action: np.ndarray) -> np.ndarray:
        """Held robots wanted per sector at this decision step. # (λ,) int64"""
        ...

    def observe(self, now_s: float, action: np.ndarray) -> dict[str, np.ndarray]:
        """The observation keys the floor makes at ``now_s`` under ``action`` (normalised
        float32): ``target``, the target in force, and any of its own."""
        ...


class NullFloor:
    """The action is the held target (module docstring)."""

    name = "null"

    def __init__(self, warehouse: Warehouse, max_held: int) -> None:
        self.max_held = int(max_held)
        self.codes = self.max_held + 1
        self.homes = sector_anchors(warehouse, self.max_held).nodes  # (λ, H) best first

    def reset(self, scenario: Scenario) -> None:
        del scenario  # the anchors depend on the map only

    def targets(self, view: AllocationView, action: np.ndarray) -> np.ndarray:
        del view
        return action

    def observe(self, now_s: float, action: np.ndarray) -> dict[str, np.ndarray]:
        del now_s
        return {"target": (action / self.max_held).astype(np.float32)}


class DwellFloor:
    """dwell-km's quota plus the agent's deviation (module docstring).

    Args:
        warehouse: The map.
        num_robots: The fleet (the plan holds a share of it).
        max_deviation: ``H``: the agent moves a sector's quota by ``-H .. H``.
        frame_s: The prediction frame (the plan changes once a frame).
        history_days: Days of pre-episode history the plan is made of (``simulate``'s
            ``--history-days``, 7 by default).
        config: dwell-km's plan settings (its defaults, tuned on seeds 0-9, docs/dwell.md).
    """

    name = "dwell"

    def __init__(
        self,
        warehouse: Warehouse,
        num_robots: int,
        max_deviation: int,
        frame_s: float,
        history_days: float,
        config: DwellConfig,
    ) -> None:
        self.warehouse = warehouse
        self.num_robots = int(num_robots)
        self.max_deviation = int(max_deviation)
        self.codes = 2 * self.max_deviation + 1
        self.frame_s = float(frame_s)
        self.history_days = float(history_days)
        if config.share_margin is not None:
            raise ValueError(
                "the residual env's dwell floor keeps held robots by release_margin only; "
                f"got DwellConfig.share_margin={config.share_margin}"
            )
        self.config = config
        self.cap = int(config.max_per_sector)
        lam = warehouse.sectors.num_sectors
        self.homes = sector_anchors(warehouse, self.cap).nodes  # replaced at reset
        self.quota = np.zeros(lam, dtype=np.int64)  # (λ,) the plan in force
        self.base = np.zeros(lam, dtype=np.int64)  # (λ,) quota + deviation, clipped
        self._calendar: CalendarRates | None = None
        self._past_frames = 0
        self._past_start: np.datetime64 | None = None
        self._frame = -1

    def reset(self, scenario: Scenario) -> None:
        past = scenario.history(self.history_days)
        pickups = (
            scenario.history_pickups(self.history_days)
            if self.config.placement == "pickups"
            else None
        )
        self.homes = sector_anchors(self.warehouse, self.cap, pickups).nodes  # (λ, cap)
        self._calendar = calendar_table(past, self.config.calendar)
        self._past = past
        self._frame = -1
        self.base[:] = 0
        self._plan_for(0.0)

    def _plan_for(self, now_s: float) -> None:
        """Makes the quota of the frame holding ``now_s`` the plan in force (once a frame)."""
        frame = int(np.floor(now_s / self.frame_s))
        if frame != self._frame:
            self._frame = frame
            self.quota = self._quota_of(frame)

    def _quota_of(self, frame: int) -> np.ndarray:
        """dwell-km's plan for ``frame`` (as :class:`allocators.dwell_km.DwellKMAllocator`)."""
        lam = self.quota.size
        if self.config.rule == "constant":
            expected = np.zeros(lam)
        else:
            assert self._calendar is not None, "reset() first"
            horizon = self.config.horizon_frames
            expected = calendar_expected(self._calendar, self._past, frame, horizon)
        return dwell_quotas(expected, self.config, self.num_robots)

    def targets(self, view: AllocationView, action: np.ndarray) -> np.ndarray:
        self._plan_for(view.now_s)
        self.base = np.clip(self.quota + zigzag_deviation(action), 0, self.cap)
        if not self.config.release_margin:
            return self.base
        return margin_targets(
            self.base, held_per_sector(view), self.config.release_margin, self.cap
        )

    def observe(self, now_s: float, action: np.ndarray) -> dict[str, np.ndarray]:
        del action  # the target is quota + deviation of the last step, already in base
        target = (self.base / self.cap).astype(np.float32)
        self._plan_for(now_s)  # the plan of the coming frame
        return {"target": target, "quota": (self.quota / self.cap).astype(np.float32)}
