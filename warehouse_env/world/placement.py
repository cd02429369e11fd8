"""Where in a sector a robot should wait for the tasks to come: anchor nodes per sector.

A robot pre-positioned for a sector serves the sector's next task from where it waits, so the
best place is where the sector's pickups are likely. :func:`sector_anchors` picks, per sector,
``per_sector`` storage nodes by **greedy p-median** over the sector's pickup distribution: the
first anchor is the node ``c`` minimising ``sum_i w_i d(c -> i)`` over the sector's storage
nodes ``i`` (``w_i`` the share of the sector's pickups at ``i``); each next anchor is the node that
most lowers ``sum_i w_i min_a d(a -> i)`` given the anchors before it. So the ``k``-th robot of a
sector goes to the ``k``-th anchor, and the first ``k`` anchors are a good set for ``k`` robots.

The weights come from **history**, never from the episode: pass the pickup counts per node of past
tasks (:meth:`warehouse_env.sim.scenario.Scenario.history_pickups`), or none for a uniform
distribution over the sector's storage nodes (which is how the synthetic generator draws pickups).
Deterministic: ties go to the lower node index.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warehouse_env.world.warehouse import Warehouse


@dataclass(frozen=True, eq=False)
class SectorAnchors:
    """Anchor nodes of every sector and what a robot waiting at one can expect.

    Attributes:
        nodes: Anchor nodes, best first; a sector with fewer storage nodes than ``per_sector``
            repeats its last anchor. # (λ, per_sector) int64
        residual_m: Mean distance from each anchor to the sector's next pickup (weighted by the
            pickup distribution). # (λ, per_sector) float64
        station_m: Mean distance to the sector's next pickup from the stations nearest it (the
            quarter of the stations nearest each pickup, at least one): what a task waits for
            when it is served by a free robot standing at a station, where robots stand after
            delivering. # (λ,) float64
    """

    nodes: np.ndarray  # (λ, per_sector)
    residual_m: np.ndarray  # (λ, per_sector)
    station_m: np.ndarray  # (λ,)

    @property
    def per_sector(self) -> int:
        return int(self.nodes.shape[1])


def sector_anchors(
    warehouse: Warehouse, per_sector: int = 4, pickup_counts: np.ndarray | None = None
) -> SectorAnchors:
    """Greedy p-median anchors of every sector (module docstring).

    Args:
        warehouse: The warehouse.
        per_sector: Anchors per sector.
        pickup_counts: Past pickups per node (any non-negative numbers); None = uniform over
            each sector's storage nodes. A sector with no past pickup falls back to uniform.
            # (num_nodes,)

    Raises:
        ValueError: ``per_sector`` < 1, or ``pickup_counts`` of the wrong shape, negative or
            not finite.
    """
    if not isinstance(per_sector, int | np.integer) or per_sector < 1:
        raise ValueError(f"per_sector must be a positive integer; got {per_sector!r}")
    roadmap = warehouse.roadmap
    if pickup_counts is not None:
        pickup_counts = np.asarray(pickup_counts, dtype=np.float64)
        if pickup_counts.shape != (roadmap.num_nodes,):
            raise ValueError(
                f"pickup_counts must have one entry per node ({roadmap.num_nodes},); got shape "
                f"{pickup_counts.shape}"
            )
        if not np.isfinite(pickup_counts).all() or (pickup_counts < 0).any():
            raise ValueError("pickup_counts must be finite and >= 0")
    lam = warehouse.sectors.num_sectors
    distances = warehouse.distances
    stations = roadmap.station_nodes
    nodes = np.zeros((lam, per_sector), dtype=np.int64)
    residual = np.zeros((lam, per_sector))
    station_m = np.zeros(lam)
    storage = roadmap.storage_nodes
    for s in range(lam):
        members = np.sort(storage[roadmap.sector[storage] == s])
        w = np.ones(members.size) if pickup_counts is None else pickup_counts[members]
        if w.sum() <= 0:
            w = np.ones(members.size)
        w = w / w.sum()
        d = distances.matrix(members, members)  # (candidate anchor, pickup) = d(anchor -> pickup)
        best = np.full(members.size, np.inf)
        chosen: list[int] = []
        for _ in range(min(per_sector, members.size)):
            score = (w[None, :] * np.minimum(best[None, :], d)).sum(axis=1)
            score[chosen] = np.inf
            c = int(np.argmin(score))
            chosen.append(c)
            best = np.minimum(best, d[c])
        chosen += [chosen[-1]] * (per_sector - len(chosen))
        nodes[s] = members[chosen]
        residual[s] = (d[chosen] * w[None, :]).sum(axis=1)
        from_stations = np.sort(distances.matrix(stations, members), axis=0)  # (stations, pickups)
        near = max(1, round(stations.size / 4))
        station_m[s] = float((from_stations[:near].mean(axis=0) * w).sum())
    return SectorAnchors(nodes=nodes, residual_m=residual, station_m=station_m)
