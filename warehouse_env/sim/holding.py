"""Filling held targets: idle robots sent to wait at a sector's home nodes, surplus ones freed.

What the residual environment (:mod:`warehouse_env.envs.residual`) and ``dwell-km``
(:mod:`allocators.dwell_km`) share. Each sector ``s`` has ``H`` home nodes, best first (a greedy
p-median of its past pickups, :mod:`warehouse_env.world.placement`), and a target of held robots
``0 .. H``. At a decision step, after the real-task matcher has decided:

* a sector short of its target gets robots sent, empty, to its free home nodes (the ``k``-th
  held robot waits at the ``k``-th home), chosen among the idle robots the matcher left free by
  a min-cost matching (``linear_sum_assignment`` on the distance once free), held until told
  otherwise;
* a sector over its target gives up the robots at its last homes first; they may fill another
  sector in the same matching, or are released.

With every target 0 and no robot held, nothing is assigned.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from warehouse_env.sim.allocation import AllocationView, AssignKind, Assignment
from warehouse_env.sim.matching import BIG
from warehouse_env.types import RobotState

__all__ = ["fill_held_targets", "held_per_sector"]

IDLE, PREPOSITIONING = int(RobotState.IDLE), int(RobotState.PREPOSITIONING)
NODE, RELEASE = int(AssignKind.NODE), int(AssignKind.RELEASE)


def fill_held_targets(
    view: AllocationView, real: Assignment, homes: np.ndarray, target: np.ndarray
) -> Assignment:
    """The assignment that brings every sector to its held target (module docstring).

    Args:
        view: The allocation view of this decision step.
        real: The real-task assignment decided at this step (its robots are not free).
        homes: Home nodes of every sector, best first. # (λ, H) int64
        target: Held robots wanted per sector, ``0 .. H``. # (λ,) int64

    Returns:
        Node assignments (held until told otherwise) and releases; empty when every target is
        met.
    """
    state, sector = view.robot_state, view.robot_sector
    num_robots = state.size
    taken = np.zeros(num_robots, dtype=bool)  # (R,) given a real task now
    taken[real.robot] = True
    held = (state == PREPOSITIONING) & (sector >= 0) & ~taken  # (R,)
    if not target.any() and not held.any():
        return Assignment.empty()
    held_ids = np.flatnonzero(held)
    count = np.bincount(sector[held_ids], minlength=homes.shape[0])  # (λ,) held now
    # Nothing to give up, and every target met or no idle robot to send: nothing changes.
    nothing_to_fill = not (count < target).any() or not ((state == IDLE) & ~taken).any()
    if not (count > target).any() and nothing_to_fill:
        return Assignment.empty()
    h = homes.shape[1]
    target_node = view.robot_target_node
    # Rank of each held robot's node among its sector's homes (h: not a home).
    held_sector = sector[held_ids]
    hits = homes[held_sector] == target_node[held_ids][:, None]  # (held, H)
    held_rank = np.where(hits.any(axis=1), hits.argmax(axis=1), h)  # (held,)
    # Over target: the robots at the last homes go first. Held robots by sector, then rank,
    # then id; each sector keeps its first `target` of them.
    order = np.lexsort((held_ids, held_rank, held_sector))
    by_sector = held_sector[order]
    place = np.arange(order.size) - np.searchsorted(by_sector, by_sector)  # (held,) within it
    excess = held_ids[order][place >= target[by_sector]]
    # Under target: the sector's first free homes, as many as it is short.
    occupied = np.zeros((homes.shape[0], h + 1), dtype=bool)  # (λ, H + 1); column H: no home
    occupied[held_sector, held_rank] = True
    free = ~occupied[:, :h]
    short = np.maximum(0, target - count)  # (λ,)
    take = free & (np.cumsum(free, axis=1) <= short[:, None])  # (λ, H)
    slot_sector, slot_j = np.nonzero(take)  # sector by sector, homes best first
    slot_node = homes[slot_sector, slot_j]
    idle = np.flatnonzero((state == IDLE) & ~taken)
    pool = np.concatenate([idle, excess])
    sent_r = np.zeros(0, dtype=np.int64)
    sent_k = np.zeros(0, dtype=np.int64)
    if pool.size and slot_node.size:
        node, ready = view.robot_positions(pool)
        cost = view.warehouse.distances.matrix(node, slot_node)
        cost += np.maximum(0.0, ready - view.now_s)[:, None] * view.speed_mps
        cost = np.where(np.isfinite(cost), cost, BIG)
        rows, cols = linear_sum_assignment(cost)
        ok = cost[rows, cols] < BIG / 2
        sent_r, sent_k = pool[rows[ok]], cols[ok]
    released = np.setdiff1d(excess, sent_r) if excess.size else excess
    if sent_r.size == 0 and released.size == 0:
        return Assignment.empty()
    # Node entries (held until told otherwise), then releases: one Assignment, built once.
    n_sent, n_released = sent_r.size, released.size
    return Assignment(
        np.concatenate([sent_r, released]),
        np.repeat(np.array([NODE, RELEASE], dtype=np.int8), [n_sent, n_released]),
        np.concatenate([slot_node[sent_k], np.full(n_released, -1)]),
        np.full(n_sent + n_released, np.inf),
        np.concatenate([slot_sector[sent_k], np.full(n_released, -1)]),
    )


def held_per_sector(view: AllocationView) -> np.ndarray:
    """Robots held per sector now: pre-positioning for it (heading to a home or waiting there).
    # (λ,) int64"""
    held = (view.robot_state == PREPOSITIONING) & (view.robot_sector >= 0)
    lam = view.warehouse.sectors.num_sectors
    return np.bincount(view.robot_sector[held], minlength=lam).astype(np.int64)
