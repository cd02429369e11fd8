"""The slot columns of Hybrid-KM's cost matrix: the saving gate and its reach, the v0 gate, holds.

:meth:`HybridKMAllocator.cost_matrix <allocators.hybrid_km.HybridKMAllocator.cost_matrix>` puts
the real tasks' columns (:func:`warehouse_env.sim.matching.real_task_costs`) beside one column
per slot, computed here from the robots' distances to the slots' nodes:

* :func:`saving_gated_costs`: a robot is sent only where its expected saving, less
  ``t_w * (d - D_S)``, is positive (:func:`~allocators.hybrid_terms.expected_saving`); the pairs
  at or beyond the slot's reach (:func:`slot_reach_m`) save nothing and are forbidden without
  being computed;
* :func:`stay_gated_costs`: the paper's first version, sent when the cost is below
  ``stay_cost``;
* :func:`held_robot_costs`: the rules of robots already held for a sector (locked, committed to
  their target, or paying for leaving it; the current choice discounted by ``hysteresis``).

It is separate from :mod:`allocators.hybrid_km` (the policy: rounds, candidates, matching,
assignments) because these are the pure array arithmetic of one matrix block, the hot path at
hundreds of robots; every operation is kept in the order the policy always did it, so the costs
are the same to the bit.
"""

from __future__ import annotations

import numpy as np

from allocators.hybrid_config import HybridKMConfig
from allocators.hybrid_terms import expected_saving, saving_reach_m
from allocators.slots import Slots
from warehouse_env.sim.allocation import AllocationView
from warehouse_env.sim.matching import BIG

__all__ = ["held_robot_costs", "saving_gated_costs", "slot_reach_m", "stay_gated_costs"]


def slot_reach_m(
    view: AllocationView,
    d_node: np.ndarray,
    slots: Slots,
    station_m: np.ndarray,
    confidence: np.ndarray,
    config: HybridKMConfig,
) -> np.ndarray:
    """:func:`~allocators.hybrid_terms.saving_reach_m` of each slot, with a tolerance of 1e-9
    times the magnitudes the saving is computed from (millions of times its rounding; the
    absolute time included, since the arrival is ``now + d / speed``).

    Args:
        view: This step's view (now, speed).
        d_node: Distance of each candidate robot to each slot node. # (robots, nodes)
        slots: The slots.
        station_m: ``D_S`` of each slot's sector. # (slots,)
        confidence: ``q`` of each slot. # (slots,)
        config: The policy's weights.

    Returns:
        # (slots,)
    """
    cfg = config
    farthest = float(np.max(d_node, where=np.isfinite(d_node), initial=0.0))
    magnitude = 1.0 + np.abs(station_m - slots.residual_m) + station_m + farthest
    magnitude += np.abs(slots.due_s - view.now_s) * view.speed_mps
    magnitude += abs(view.now_s) * view.speed_mps
    weights = 1.0 + cfg.misguide_weight + cfg.slack_weight + cfg.travel_weight
    return saving_reach_m(
        slots.due_s,
        view.now_s,
        view.speed_mps,
        station_m,
        slots.residual_m,
        confidence,
        cfg.misguide_weight,
        cfg.slack_weight,
        cfg.travel_weight,
        1e-9 * weights * magnitude,
    )


def saving_gated_costs(
    view: AllocationView,
    d_node: np.ndarray,
    where: np.ndarray,
    reach_m: np.ndarray,
    column: np.ndarray,
    slots: Slots,
    station_m: np.ndarray,
    confidence: np.ndarray,
    scale: float,
    config: HybridKMConfig,
) -> np.ndarray:
    """Slot costs where the expected saving is positive, ``BIG`` (forbidden) elsewhere.

    ``cost = alpha * u + sigma * eta - beta * saving / scale`` with ``saving`` the expected
    saving less ``t_w * (d - D_S)``. Only the pairs nearer than the slot's reach are computed
    (about 1 in 7 at 500 robots); the others are forbidden, as they would be once computed.

    Args:
        view: This step's view (now, speed).
        d_node: Distance of each candidate robot to each slot node. # (robots, nodes)
        where: The node of each slot, as a column of ``d_node``. # (slots,)
        reach_m: :func:`slot_reach_m`. # (slots,)
        column: ``alpha * u + sigma * eta`` of each slot. # (slots,)
        slots: The slots.
        station_m: ``D_S`` of each slot's sector. # (slots,)
        confidence: ``q`` of each slot. # (slots,)
        scale: The distance scale (largest centre-to-centre distance).
        config: The policy's weights.

    Returns:
        # (robots, slots)
    """
    cfg = config
    speed = view.speed_mps
    block = np.full((d_node.shape[0], len(slots)), BIG)
    d_slot = np.take(d_node, where, axis=1)  # (robots, slots)
    pair = np.flatnonzero(d_slot < reach_m)
    d, k = np.take(d_slot, pair), pair % len(slots)  # (pairs,) each
    arrival = d / speed
    arrival += view.now_s
    saving = expected_saving(
        d,
        arrival,
        slots.due_s[k],
        station_m[k],
        slots.residual_m[k],
        confidence[k],
        speed,
        cfg.misguide_weight,
        cfg.slack_weight,
    )
    # In place, each operation as in: saving -= t_w * (d - D_S);
    # cost = where(saving > 0, alpha * u + sigma * eta - beta * saving / scale, BIG).
    extra = np.subtract(d, station_m[k], out=arrival)
    extra *= cfg.travel_weight
    saving -= extra
    gain = np.multiply(saving, cfg.beta, out=extra)
    gain /= scale
    value = np.subtract(column[k], gain, out=gain)
    sent = saving > 0
    np.put(block, pair[sent], value[sent])
    return block


def stay_gated_costs(
    d_node: np.ndarray, where: np.ndarray, column: np.ndarray, scale: float, config: HybridKMConfig
) -> np.ndarray:
    """The v0 slot costs: the paper's cost less ``stay_cost`` where it is below ``stay_cost``,
    ``BIG`` elsewhere. # (robots, slots)

    Args:
        d_node: Distance of each candidate robot to each slot node. # (robots, nodes)
        where: The node of each slot, as a column of ``d_node``. # (slots,)
        column: ``alpha * u + sigma * eta`` of each slot. # (slots,)
        scale: The distance scale.
        config: The policy's weights.
    """
    cfg = config
    block = column[None, :] + cfg.beta * np.take(d_node, where, axis=1) / scale
    gated: np.ndarray = np.where(block < cfg.stay_cost, block - cfg.stay_cost, BIG)
    return gated


def held_robot_costs(
    block: np.ndarray,
    view: AllocationView,
    robots: np.ndarray,
    rows: np.ndarray,
    slots: Slots,
    scale: float,
    config: HybridKMConfig,
) -> None:
    """Apply the rules of held robots to their rows of ``block``, in place.

    A held robot that may not retarget keeps to its own target's slots; with ``sector_lock``
    (v0) to its sector's slots, else moving to serve another sector costs ``leave_weight * beta
    * pending_m / scale`` (its trip so far becomes misguided); its current target is discounted
    by ``hysteresis``.

    Args:
        block: The slot costs. # (robots, slots)
        view: This step's view.
        robots: The candidate robots. # (robots,)
        rows: The rows of the held ones (pre-positioning, serving a sector). # (held,)
        slots: The slots.
        scale: The distance scale.
        config: The policy's rules.
    """
    cfg = config
    sector = view.robot_sector[robots]
    same = slots.sector[None, :] == sector[rows][:, None]
    if not cfg.retarget:  # committed: only its own target's slots
        mine = slots.node[None, :] == view.robot_target_node[robots][rows][:, None]
        block[rows] = np.where(mine, block[rows], BIG)
    if cfg.sector_lock:  # v0: a held robot keeps to its sector's slots
        block[rows] = np.where(same, block[rows], BIG)
    else:  # moving to serve another sector makes the trip so far misguided
        switch = cfg.leave_weight * cfg.beta * view.robot_pending_m[robots][rows] / scale
        block[rows] += np.where(same, 0.0, switch[:, None])
    here = same & (slots.node[None, :] == view.robot_target_node[robots][rows][:, None])
    block[rows] -= np.where(here, cfg.hysteresis, 0.0)
