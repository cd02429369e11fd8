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

from warehouse_env.sim.allocation import AllocationView, Assignment
from warehouse_env.sim.matching import BIG
from warehouse_env.types import RobotState

__all__ = ["fill_held_targets", "held_per_sector"]

IDLE, PREPOSITIONING = int(RobotState.IDLE), int(RobotState.PREPOSITIONING)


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
    rank = np.full(num_robots, h, dtype=np.int64)  # (R,)
    hits = homes[sector[held_ids]] == target_node[held_ids][:, None]  # (held, H)
    rank[held_ids] = np.where(hits.any(axis=1), hits.argmax(axis=1), h)
    slot_node: list[int] = []
    slot_sector: list[int] = []
    excess: list[int] = []
    held_sector = sector[held_ids]
    for s in range(homes.shape[0]):
        mine = held_ids[held_sector == s]
        want = int(target[s])
        if mine.size > want:  # the robots at the last homes go first
            order = np.lexsort((mine, rank[mine]))
            excess.extend(mine[order][want:].tolist())
        elif mine.size < want:
            occupied = set(rank[mine].tolist())
            free = [j for j in range(h) if j not in occupied]
            for j in free[: want - mine.size]:
                slot_node.append(int(homes[s, j]))
                slot_sector.append(s)
    idle = np.flatnonzero((state == IDLE) & ~taken)
    pool = np.concatenate([idle, np.asarray(excess, dtype=np.int64)])
    sent_r = np.zeros(0, dtype=np.int64)
    sent_k = np.zeros(0, dtype=np.int64)
    if pool.size and slot_node:
        node, ready = view.robot_positions(pool)
        cost = view.warehouse.distances.matrix(node, np.asarray(slot_node))
        cost += np.maximum(0.0, ready - view.now_s)[:, None] * view.speed_mps
        cost = np.where(np.isfinite(cost), cost, BIG)
        rows, cols = linear_sum_assignment(cost)
        ok = cost[rows, cols] < BIG / 2
        sent_r, sent_k = pool[rows[ok]], cols[ok]
    released = np.setdiff1d(np.asarray(excess, dtype=np.int64), sent_r)
    if sent_r.size == 0 and released.size == 0:
        return Assignment.empty()
    return Assignment.concat(
        [
            Assignment.nodes(
                sent_r,
                np.asarray(slot_node, dtype=np.int64)[sent_k],
                np.inf,
                np.asarray(slot_sector, dtype=np.int64)[sent_k],
            ),
            Assignment.releases(released),
        ]
    )


def held_per_sector(view: AllocationView) -> np.ndarray:
    """Robots held per sector now: pre-positioning for it (heading to a home or waiting there).
    # (λ,) int64"""
    held = (view.robot_state == PREPOSITIONING) & (view.robot_sector >= 0)
    lam = view.warehouse.sectors.num_sectors
    return np.bincount(view.robot_sector[held], minlength=lam).astype(np.int64)
