"""Predicted tasks ("slots") placed in time and space, for Hybrid-KM and its bounds.

A **slot** is one task expected to be published: in a sector, at an expected time, to be served
from a node of that sector. Hybrid-KM turns a forecast into slots (:func:`slots_from_forecast`);
``clairvoyant-km`` turns the true future tasks into slots (:func:`slots_from_future`).

**In time.** The forecast gives expected tasks per sector and frame, frame 0 being the frame in
progress. The part of frame 0 still to come is its expected count minus the tasks of the sector
already published in it (never below 0), spread evenly over the rest of the frame; the next
frames follow. The ``k``-th slot of a sector (``k = 1, 2, ...``) is due when the cumulative expected
count reaches ``k - 1/2`` (linear within a frame), and a sector has ``floor(E + 1/2)`` slots for
``E`` expected tasks over the horizon (at most ``cap``). So a slot needed in 30 s comes before
one needed in 5 minutes, and the matching can tell them apart.

**In space.** The ``k``-th slot of a sector is served from the sector's ``k``-th anchor node
(:mod:`warehouse_env.world.placement`; cycling when there are more slots than anchors), or from its
centre. ``residual_m`` is the expected distance from that node to the sector's next pickup
(:func:`centre_residual_m` for the centres).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from warehouse_env.world.warehouse import Warehouse


@dataclass(frozen=True, eq=False)
class Slots:
    """Predicted tasks of one matching round.

    Attributes:
        sector: # (k,) int64
        due_s: Expected publish time, absolute seconds. # (k,) float64
        node: Node the serving robot waits at. # (k,) int64
        residual_m: Expected distance from ``node`` to the pickup. # (k,) float64
        rank: Position of the slot among its sector's slots (0 = due first). # (k,) int64
        expected: Tasks the sector still expects over the horizon (its slots' count before
            rounding). # (k,) float64
    """

    sector: np.ndarray
    due_s: np.ndarray
    node: np.ndarray
    residual_m: np.ndarray
    rank: np.ndarray
    expected: np.ndarray

    def __len__(self) -> int:
        return int(self.sector.shape[0])

    @classmethod
    def empty(cls) -> Slots:
        none = np.zeros(0, dtype=np.int64)
        return cls(none, np.zeros(0), none, np.zeros(0), none, np.zeros(0))


def slot_times(
    mean: np.ndarray,
    now_s: float,
    frame_start_s: float,
    frame_s: float,
    published: np.ndarray,
    cap: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sector, rank and due time of every slot of a forecast (module docstring, "in time").

    Args:
        mean: Expected tasks per sector and frame, frame 0 in progress. # (λ, H)
        now_s: Now.
        frame_start_s: Start of frame 0 (``<= now_s``).
        frame_s: Frame length.
        published: Tasks of each sector already published in frame 0. # (λ,)
        cap: Most slots per sector.

    Returns:
        ``sector``, ``rank`` and ``due_s`` of the slots, by sector then rank # (k,) each, and
        the expected tasks of each sector still to come over the horizon # (λ,).
    """
    mean = np.asarray(mean, dtype=np.float64)
    lam, horizon = mean.shape
    counts = mean.copy()
    counts[:, 0] = np.maximum(0.0, mean[:, 0] - np.asarray(published, dtype=np.float64))
    starts = frame_start_s + frame_s * np.arange(horizon, dtype=np.float64)
    starts[0] = min(max(now_s, frame_start_s), frame_start_s + frame_s)
    ends = frame_start_s + frame_s * np.arange(1, horizon + 1, dtype=np.float64)
    cum_end = np.cumsum(counts, axis=1)  # (λ, H)
    total = cum_end[:, -1]
    per_sector = np.minimum(np.floor(total + 0.5).astype(np.int64), cap)
    per_sector = np.maximum(per_sector, 0)
    sector = np.repeat(np.arange(lam), per_sector)
    rank = np.arange(sector.size) - np.repeat(np.cumsum(per_sector) - per_sector, per_sector)
    if sector.size == 0:
        return sector, rank, np.zeros(0), total
    level = rank + 0.5
    rows = cum_end[sector]  # (k, H)
    h = np.minimum((rows < level[:, None]).sum(axis=1), horizon - 1)
    before = np.where(h > 0, rows[np.arange(sector.size), np.maximum(h - 1, 0)], 0.0)
    inside = counts[sector, h]
    share = np.divide(level - before, inside, out=np.ones_like(level), where=inside > 0)
    due = starts[h] + np.clip(share, 0.0, 1.0) * (ends[h] - starts[h])
    return sector, rank, due, total


def slots_from_forecast(
    mean: np.ndarray,
    now_s: float,
    frame_start_s: float,
    frame_s: float,
    published: np.ndarray,
    anchors: np.ndarray,
    residual_m: np.ndarray,
    cap: int,
) -> Slots:
    """The slots of a forecast, placed in time and at the anchors (module docstring).

    Args:
        anchors: Nodes per sector, best first (a single column for centres). # (λ, P)
        residual_m: Expected distance from each anchor to the next pickup. # (λ, P)
        (the rest as :func:`slot_times`)
    """
    sector, rank, due, total = slot_times(mean, now_s, frame_start_s, frame_s, published, cap)
    column = rank % anchors.shape[1]
    return Slots(
        sector=sector,
        due_s=due,
        node=anchors[sector, column].astype(np.int64),
        residual_m=residual_m[sector, column].astype(np.float64),
        rank=rank,
        expected=total[sector],
    )


def slots_from_future(publish_s: np.ndarray, pickup: np.ndarray, sector: np.ndarray) -> Slots:
    """One slot per future task: due at its publish time, served at its pickup node."""
    sector = np.asarray(sector, dtype=np.int64)
    order = np.lexsort((np.asarray(publish_s), sector))
    sorted_sector = sector[order]
    starts = np.searchsorted(sorted_sector, sorted_sector, side="left")
    rank = np.empty(sector.size, dtype=np.int64)
    rank[order] = np.arange(sector.size) - starts
    return Slots(
        sector=sector,
        due_s=np.asarray(publish_s, dtype=np.float64),
        node=np.asarray(pickup, dtype=np.int64),
        residual_m=np.zeros(sector.size),
        rank=rank,
        expected=np.ones(sector.size) * np.inf,
    )


def centre_residual_m(warehouse: Warehouse) -> np.ndarray:
    """Mean distance from each sector centre to the sector's storage nodes: the ``residual_m``
    of a slot served from its sector's centre. # (λ,)"""
    roadmap = warehouse.roadmap
    storage = roadmap.storage_nodes
    out = np.zeros(warehouse.sectors.num_sectors)
    for s in range(out.size):
        members = storage[roadmap.sector[storage] == s]
        centre = warehouse.sectors.centre[s : s + 1]
        out[s] = float(warehouse.distances.matrix(centre, members).mean())
    return out
