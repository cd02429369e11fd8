"""Robot legs of a recorded episode: where each robot drove, node by node, rebuilt after the run.

The simulator's trace (:class:`~warehouse_env.sim.metrics.Trace`) lists every segment of robot-time
(driving empty to a task, pre-positioning, loaded) with its times and distance, but not its
nodes. A recording needs the nodes so that a robot's position can be interpolated at any time.
This module rebuilds them from the trace and the per-step snapshots the recorder took:

* a loaded segment goes from its task's pickup to its drop-off (the task is the robot's next
  pickup, in order);
* an empty segment that ends in a pickup heads to that task's pickup node; any other empty
  segment (pre-positioning, or a leg cut short by a re-assignment) heads to the goal the robot
  had at the first snapshot after the segment started;
* a segment starts where the robot's previous one ended (its start node for the first) and
  follows the simulator's own next-hop rule (``argmin(edge length + distance to goal)``, first
  on ties) for the distance it drove, so a cut leg ends on the node where the robot stopped.

All legs are walked together, hop by hop, with array operations; chains of cut legs (whose start
depends on where the previous one stopped) take one more round each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warehouse_env.sim.metrics import SegmentKind
from warehouse_env.types import RobotState
from warehouse_env.world.distance_rows import compute_rows
from warehouse_env.world.warehouse import Warehouse

SEG_TO_PICKUP, SEG_PREPOSITION, SEG_LOADED = (int(k) for k in SegmentKind)
TO_PICKUP, PREPOSITIONING = int(RobotState.TO_PICKUP), int(RobotState.PREPOSITIONING)


@dataclass(frozen=True, eq=False)
class Legs:
    """Every segment of an episode with its nodes, sorted by robot, then start time.

    Attributes:
        robot: # (L,) int32
        kind: :class:`~warehouse_env.sim.metrics.SegmentKind` values. # (L,) int8
        start_s: Segment start (departure; the pickup time for a loaded leg). # (L,) float64
        end_s: Segment end (arrival, stop, or end of unloading). # (L,) float64
        move_s: When the robot starts to move (start + load time for a loaded leg). # (L,)
        distance_m: Distance driven. # (L,) float32
        misled: A misguided pre-positioning leg. # (L,) bool
        task: The task of a loaded or to-pickup leg that ends in a pickup, else -1. # (L,) int32
        goal: The node the robot was heading for. # (L,) int32
        path_ptr: Leg i drove ``path_node[path_ptr[i]:path_ptr[i + 1]]``. # (L + 1,) int64
        path_node: The driven nodes of every leg, concatenated. # (P,) int32
        path_m: Distance from the leg's first node to each of its nodes. # (P,) float32
    """

    robot: np.ndarray
    kind: np.ndarray
    start_s: np.ndarray
    end_s: np.ndarray
    move_s: np.ndarray
    distance_m: np.ndarray
    misled: np.ndarray
    task: np.ndarray
    goal: np.ndarray
    path_ptr: np.ndarray
    path_node: np.ndarray
    path_m: np.ndarray


class _Fields:
    """Distances to goal nodes, from the warehouse's table or (for nodes that are not its
    targets) from rows computed here, so the shared table is never changed."""

    def __init__(self, warehouse: Warehouse, goals: np.ndarray) -> None:
        self.table = warehouse.distances
        unique = np.unique(goals)
        own = unique[self.table.row_of[unique] < 0]
        own = np.asarray([g for g in own.tolist() if not self._readable(g)], dtype=np.int64)
        self.own = {
            int(g): row
            for g, row in zip(own.tolist(), compute_rows(warehouse.roadmap, own), strict=True)
        }

    def _readable(self, node: int) -> bool:
        try:
            self.table.between(np.array([node]), np.array([node]))
        except KeyError:
            return False
        return True

    def between(self, heads: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Distance from each of ``heads`` (k, D) to the goal of its row. # (k, D) float64"""
        goals2 = np.broadcast_to(goals[:, None], heads.shape)
        if not self.own:
            return self.table.between(heads, goals2)
        mine = np.isin(goals, np.fromiter(self.own, dtype=np.int64))
        out = np.empty(heads.shape, dtype=np.float64)
        if (~mine).any():
            out[~mine] = self.table.between(heads[~mine], goals2[~mine])
        for g in np.unique(goals[mine]).tolist():
            rows = goals == g
            out[rows] = self.own[g][heads[rows]]
        return out


def _walk(
    warehouse: Warehouse, fields: _Fields, origin: np.ndarray, goal: np.ndarray, driven: np.ndarray
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Walks each leg from ``origin`` towards ``goal`` until it has covered ``driven`` metres
    (or reached the goal), by the simulator's next-hop rule.

    Returns:
        For each hop, the legs still moving, their node and their distance so far.
    """
    heads_of, lengths_of = warehouse.roadmap.padded_out_edges
    node = origin.astype(np.int64).copy()
    cum = np.zeros(origin.size)
    active = np.flatnonzero((node != goal) & (cum < driven - 1e-9))
    hops_idx, hops_node, hops_m = [], [], []
    for _ in range(warehouse.roadmap.num_nodes):
        if active.size == 0:
            break
        here = node[active]
        heads, lengths = heads_of[here], lengths_of[here]
        j = np.argmin(lengths + fields.between(heads, goal[active]), axis=1)
        pick = np.arange(active.size)
        node[active] = heads[pick, j]
        cum[active] += lengths[pick, j]
        hops_idx.append(active)
        hops_node.append(node[active].copy())
        hops_m.append(cum[active].copy())
        still = (node[active] != goal[active]) & (cum[active] < driven[active] - 1e-9)
        active = active[still]
    return hops_idx, hops_node, hops_m


def build_legs(
    warehouse: Warehouse,
    trace_arrays: dict[str, np.ndarray],
    task_pickup: np.ndarray,
    task_dropoff: np.ndarray,
    robot_start: np.ndarray,
    snapshots: dict[str, np.ndarray],
    load_s: float,
) -> Legs:
    """Rebuilds the nodes of every trace segment (see the module docstring).

    Args:
        warehouse: The episode's warehouse.
        trace_arrays: ``seg_*`` and ``task_pickup_s`` / ``task_robot`` arrays of the trace.
        task_pickup: Pickup node of each task. # (N,)
        task_dropoff: Drop-off node of each task. # (N,)
        robot_start: Start node of each robot. # (R,)
        snapshots: ``step_s`` (S,), and ``state``, ``node``, ``goal`` (S, R) after each step.
        load_s: Loading time (a loaded leg starts moving this long after its pickup).
    """
    t = trace_arrays
    rec = np.arange(t["seg_robot"].size)
    order = np.lexsort((rec, t["seg_end_s"], t["seg_start_s"], t["seg_robot"]))
    robot = t["seg_robot"][order].astype(np.int64)
    kind = t["seg_kind"][order].astype(np.int64)
    start, end = t["seg_start_s"][order], t["seg_end_s"][order]
    driven = t["seg_distance_m"][order].astype(np.float64)
    n = robot.size
    first = np.ones(n, dtype=bool)
    first[1:] = robot[1:] != robot[:-1]
    origin = np.full(n, -1, dtype=np.int64)
    goal = np.full(n, -1, dtype=np.int64)
    task = np.full(n, -1, dtype=np.int64)
    # Loaded legs, in order per robot, are the robot's pickups in order.
    loaded = np.flatnonzero(kind == SEG_LOADED)
    picked = np.flatnonzero(t["task_robot"] >= 0)
    picked = picked[np.lexsort((t["task_pickup_s"][picked], t["task_robot"][picked]))]
    if picked.size != loaded.size:  # pragma: no cover - a trace always pairs them
        raise ValueError(f"trace has {loaded.size} loaded legs but {picked.size} pickups")
    task[loaded] = picked
    origin[loaded] = task_pickup[picked]
    goal[loaded] = task_dropoff[picked]
    # Empty legs that end in a pickup head to it.
    nxt = np.arange(1, n + 1)
    ends_in_pickup = np.zeros(n, dtype=bool)
    ends_in_pickup[:-1] = (
        (kind[:-1] == SEG_TO_PICKUP)
        & (kind[1:] == SEG_LOADED)
        & (robot[1:] == robot[:-1])
        & (start[1:] == end[:-1])
    )
    hit = np.flatnonzero(ends_in_pickup)
    task[hit] = task[nxt[hit]]
    goal[hit] = task_pickup[task[hit]]
    # The others head to the goal of the first snapshot after they started.
    rest = np.flatnonzero((kind != SEG_LOADED) & ~ends_in_pickup)
    if rest.size:
        steps = snapshots["step_s"]
        k = np.minimum(np.searchsorted(steps, start[rest], side="right"), steps.size - 1)
        r = robot[rest]
        state = snapshots["state"][k, r]
        want = np.where(kind[rest] == SEG_TO_PICKUP, TO_PICKUP, PREPOSITIONING)
        seen = snapshots["goal"][k, r]
        ok = (state == want) & (seen >= 0)
        goal[rest] = np.where(ok, seen, snapshots["node"][k, r])
    origin[first & (kind != SEG_LOADED)] = robot_start[robot[first & (kind != SEG_LOADED)]]
    fields = _Fields(warehouse, goal)
    end_node = np.full(n, -1, dtype=np.int64)
    hops: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    todo = np.ones(n, dtype=bool)
    while todo.any():
        ready = np.flatnonzero(todo & (origin >= 0))
        if ready.size == 0:  # pragma: no cover - every chain starts at a known node
            raise RuntimeError("could not place the start of some recorded legs")
        idx, nodes, cums = _walk(warehouse, fields, origin[ready], goal[ready], driven[ready])
        last = origin[ready].copy()
        for i, nd, cm in zip(idx, nodes, cums, strict=True):
            last[i] = nd
            hops.append((ready[i], nd, cm))
        end_node[ready] = last
        todo[ready] = False
        follow = ready[ready + 1 < n]
        follow = follow[(robot[follow + 1] == robot[follow]) & (kind[follow + 1] != SEG_LOADED)]
        origin[follow + 1] = end_node[follow]
    # Concatenate: each leg's origin, then its hops in order.
    leg_of = np.concatenate([np.arange(n)] + [h[0] for h in hops])
    node_of = np.concatenate([origin] + [h[1] for h in hops])
    m_of = np.concatenate([np.zeros(n)] + [h[2] for h in hops])
    seq = np.concatenate([np.zeros(n)] + [np.full(h[0].size, i + 1.0) for i, h in enumerate(hops)])
    pos = np.lexsort((seq, leg_of))
    ptr = np.zeros(n + 1, dtype=np.int64)
    ptr[1:] = np.cumsum(np.bincount(leg_of, minlength=n))
    move = np.where(kind == SEG_LOADED, start + load_s, start)
    return Legs(
        robot=robot.astype(np.int32),
        kind=kind.astype(np.int8),
        start_s=start.astype(np.float64),
        end_s=end.astype(np.float64),
        move_s=move,
        distance_m=driven.astype(np.float32),
        misled=t["seg_misled"][order].astype(bool),
        task=task.astype(np.int32),
        goal=goal.astype(np.int32),
        path_ptr=ptr,
        path_node=node_of[pos].astype(np.int32),
        path_m=m_of[pos].astype(np.float32),
    )
