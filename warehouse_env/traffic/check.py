"""An independent check of a traffic plan: what the robots did, tick by tick, is legal.

It reads nothing of the planner or the simulator: only the roadmap and the node of every robot
at every tick, so a bug in either cannot hide itself. A plan is legal when

* every robot stands on a node of the roadmap at every tick;
* no two robots stand on one node at one tick (a *vertex conflict*);
* from one tick to the next every robot waits or moves along one roadmap edge (directed edges
  respected);
* no two robots swap nodes along an edge between two ticks (an *edge conflict*).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warehouse_env.world.roadmap import Roadmap

CHUNK_TICKS = 2048  # ticks checked at once


class PlanError(ValueError):
    """A traffic plan breaks a rule; the message names the tick, the robots and the nodes."""


@dataclass(frozen=True)
class PlanSummary:
    """What a legal plan did.

    Attributes:
        ticks: Number of ticks (rows of the plan).
        robots: Number of robots (columns).
        moves: Robot-ticks spent moving along an edge.
        waits: Robot-ticks spent standing.
    """

    ticks: int
    robots: int
    moves: int
    waits: int


def check_plan(roadmap: Roadmap, tick_nodes: np.ndarray) -> PlanSummary:
    """Checks a plan against the rules of the module docstring.

    Args:
        roadmap: The roadmap the robots drive on.
        tick_nodes: The node of every robot at every tick. # (ticks, robots) int

    Returns:
        The plan's move and wait counts.

    Raises:
        PlanError: Naming the first broken rule: its tick, robots and nodes.
    """
    plan = np.asarray(tick_nodes)
    if plan.ndim != 2:
        raise PlanError(f"tick_nodes must be (ticks, robots); got shape {plan.shape}")
    if plan.size and not np.issubdtype(plan.dtype, np.integer):
        raise PlanError(f"tick_nodes must hold node ids (integers); got dtype {plan.dtype}")
    ticks, robots = plan.shape
    n = roadmap.num_nodes
    if plan.size:
        bad = (plan < 0) | (plan >= n)
        if bad.any():
            t, r = (int(x) for x in np.argwhere(bad)[0])
            raise PlanError(
                f"tick {t}: robot {r} stands on node {int(plan[t, r])}, not a node of the "
                f"{n}-node roadmap {roadmap.name!r}"
            )
    if ticks == 0 or robots == 0:
        return PlanSummary(ticks=ticks, robots=robots, moves=0, waits=0)
    edges = np.unique(roadmap.edge_sources.astype(np.int64) * n + roadmap.indices.astype(np.int64))
    moves = 0
    for lo in range(0, ticks, CHUNK_TICKS):  # chunks bound the memory of a long plan
        hi = min(lo + CHUNK_TICKS, ticks)
        part = plan[lo : min(hi + 1, ticks)].astype(np.int64)  # and the next chunk's first tick
        moves += _check_chunk(roadmap, part, lo, hi - lo, edges)
    transitions = (ticks - 1) * robots
    return PlanSummary(ticks=ticks, robots=robots, moves=moves, waits=transitions - moves)


def _check_chunk(
    roadmap: Roadmap, part: np.ndarray, offset: int, rows: int, edges: np.ndarray
) -> int:
    """Checks ticks ``offset .. offset + rows - 1`` of a plan (``part`` holds them and, when
    there is one, the tick after) and returns the moves out of them."""
    n = roadmap.num_nodes
    own = part[:rows]
    order = np.argsort(own, axis=1, kind="stable")
    ranked = np.take_along_axis(own, order, axis=1)
    same = ranked[:, 1:] == ranked[:, :-1]
    if same.any():
        t, j = (int(x) for x in np.argwhere(same)[0])
        a, b = sorted((int(order[t, j]), int(order[t, j + 1])))
        node = int(own[t, a])
        raise PlanError(
            f"tick {offset + t}: vertex conflict, robots {a} and {b} both on node {node} "
            f"({roadmap.describe_node(node)})"
        )
    src, dst = part[:-1], part[1:]
    if src.shape[0] == 0:
        return 0
    moved = src != dst
    t_of, r_of = np.nonzero(moved)
    code = src[moved] * n + dst[moved]
    pos = np.minimum(np.searchsorted(edges, code), max(edges.size - 1, 0))
    off_edge = edges[pos] != code if edges.size else np.ones(code.size, dtype=bool)
    if off_edge.any():
        i = int(np.flatnonzero(off_edge)[0])
        t, r = int(t_of[i]), int(r_of[i])
        raise PlanError(
            f"ticks {offset + t}->{offset + t + 1}: robot {r} jumps from node {int(src[t, r])} "
            f"to node {int(dst[t, r])}, which no roadmap edge joins in that direction"
        )
    # A swap: robot a's move (u -> v) in a tick is robot b's move (v -> u) in the same tick.
    move_key = t_of * (n * n) + code
    reverse_key = t_of * (n * n) + dst[moved] * n + src[moved]
    hit = np.isin(reverse_key, move_key)
    if hit.any():
        i = int(np.flatnonzero(hit)[0])
        j = int(np.flatnonzero(move_key == reverse_key[i])[0])
        t = int(t_of[i])
        a, b = sorted((int(r_of[i]), int(r_of[j])))
        raise PlanError(
            f"ticks {offset + t}->{offset + t + 1}: edge conflict, robots {a} and {b} swap nodes "
            f"{int(src[t, a])} and {int(src[t, b])}"
        )
    return int(moved.sum())
