"""clairvoyant-km: node-level perfect foresight, the bound of all pre-scheduling (DESIGN 6).

It is Hybrid-KM's matcher (:mod:`allocators.hybrid_km`) with the predicted tasks replaced by
the **true future tasks** of the next ``lookahead_s`` seconds (privileged:
:meth:`~warehouse_env.sim.allocation.AllocationView.future_tasks`): each is a slot due at its
publish time and served at its pickup node, certain (``q = 1``, ``u = 0``). A robot matched to one
drives to the pickup node and waits; the simulator gives it the task the moment it is published. So
its gain over ``null-km`` (the same matcher with no foresight) is what knowing every task, where and
when, ``lookahead_s`` ahead can buy: no predictor, sector-level or not, can do better with this
matcher. It never sees a task earlier than ``lookahead_s`` before its publish time.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from allocators.hybrid_km import HybridKMAllocator
from allocators.registry import register
from allocators.slots import Slots, slots_from_future
from warehouse_env.sim.allocation import AllocationView


class ClairvoyantKMAllocator(HybridKMAllocator):
    """Hybrid-KM over the true future tasks (module docstring).

    Args:
        lookahead_s: How far ahead the true tasks are seen.
        **overrides: :class:`~allocators.hybrid_km.HybridKMConfig` fields.
    """

    name = "clairvoyant-km"

    def __init__(self, lookahead_s: float = 300.0, **overrides: Any) -> None:
        if not lookahead_s > 0:
            raise ValueError(f"clairvoyant-km needs lookahead_s > 0; got {lookahead_s}")
        overrides.pop("forecaster", None)
        overrides.pop("past", None)
        # A bound on pickup time: leaving a target costs nothing but the detour (MTR is not its
        # objective), so it re-plans freely as the true tasks come into view.
        overrides.setdefault("leave_weight", 0.0)
        super().__init__(forecaster=None, oracle=True, **overrides)
        self.name = "clairvoyant-km"
        self.lookahead_s = float(lookahead_s)

    def _new_round(self, view: AllocationView) -> None:
        self._round.new = True  # no forecast: the future tasks are read every step
        self.rounds += 1

    def slots(self, view: AllocationView) -> Slots:
        future = view.future_tasks(self.lookahead_s)
        return slots_from_future(future.publish_s, future.pickup, future.sector)

    def slot_terms(self, slots: Slots) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(len(slots)), np.ones(len(slots))


register("clairvoyant-km", ClairvoyantKMAllocator)
