"""PIBT: one collision-free step for every robot at once (Okumura et al., AIJ 2022).

Priority inheritance with backtracking plans one tick at a time. Robots are visited in order of
priority; each takes the best free node among its own and its out-neighbours (nearest to its goal
first), and a robot standing on the node it takes is asked, with the asker's priority, to move
out of the way first (it may not move onto the asker's node, which would be a swap). If that
robot cannot move anywhere, the asker tries its next candidate; one that finds none stays. Every
robot therefore ends on a distinct node, and no two robots swap along an edge.

What this implementation adds to the published algorithm, for the warehouse:

* **fixed robots** (loading or unloading) keep their node and cannot be asked to move;
* **robots without a goal** (idle, or waiting at their goal) prefer to stay, and when pushed
  prefer a free neighbour that is no other robot's goal;
* **edge lengths**: a move along an edge of length ``L`` needs ``L`` metres of *credit*; a robot
  gains ``step_m`` (one cell) per tick and keeps the remainder, so a diagonal of ``sqrt(2)`` m on
  an 8-connected map takes ``sqrt(2)`` ticks on average. A robot without the credit for its best
  edge does not take it this tick (it waits, and this wait is travel, not blocking); a robot asked
  to move out of the way may take any edge;
* **dead ends** (a node joined to a single other node, both ways: a storage cell off an aisle,
  a station off the lane) are entered only by a robot whose goal they are. PIBT cannot push a
  robot out of a dead end whose only exit is the pusher's own node; keeping everyone else out
  leaves the simulator one case to solve, a robot *leaving* a dead end, which it plans first;
* ties between equally near candidates are broken by staying, then by a free node, then by the
  candidate's slot in the roadmap's edge order: deterministic, no random draws.

The candidate lists are built for all robots at once with numpy (one distance-table gather);
only the priority walk itself is a Python loop, over plain lists.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from warehouse_env.world.distances import DistanceTable
from warehouse_env.world.roadmap import Roadmap

_FREE_TIE = 1e-3  # key penalty of a candidate another robot stands on: a tie-break only
_GOAL_TIE = 0.5  # key penalty, for a robot without a way to go, of another robot's goal
_CREDIT_TIE = 1e-6  # key penalty of a move not affordable yet: an equal affordable one goes first


@dataclass(frozen=True)
class PibtStep:
    """One planned tick.

    Attributes:
        next_node: Each robot's node at the next tick. # (R,) int64
        moved_m: Length of the edge each robot takes, 0 for a wait. # (R,) float64
        waits_for_credit: Robots that stay because their best move is longer than they can
            drive yet (travel, not blocking). # (R,) bool
        distance_left: Each heading robot's distance to its goal from its next node, inf for
            the others (idle, at its goal, fixed). # (R,)
    """

    next_node: np.ndarray
    moved_m: np.ndarray
    waits_for_credit: np.ndarray
    distance_left: np.ndarray


class PibtPlanner:
    """Plans the next node of every robot on a roadmap, one tick at a time.

    Args:
        roadmap: The roadmap (directed edges are respected).
        distances: Distances to every goal a robot may be given (its targets, or extra rows).
        step_m: Credit gained per tick: the distance driven in one tick.
    """

    def __init__(self, roadmap: Roadmap, distances: DistanceTable, step_m: float) -> None:
        if not step_m > 0:
            raise ValueError(f"PibtPlanner.step_m must be > 0; got {step_m}")
        self.roadmap = roadmap
        self.distances = distances
        self.step_m = float(step_m)
        heads, lengths = roadmap.padded_out_edges
        num_nodes = roadmap.num_nodes
        # Candidates of a node: itself (a wait, length 0) then its out-neighbours.
        self._cand = np.concatenate([np.arange(num_nodes, dtype=np.int64)[:, None], heads], axis=1)
        self._cand_len = np.concatenate([np.zeros((num_nodes, 1)), lengths], axis=1)
        self._occupied = np.zeros(num_nodes, dtype=bool)
        self._is_goal = np.zeros(num_nodes, dtype=bool)
        # A dead end touches one other node only, by its edges out and in (a node of a one-way
        # lane has one way out too, but others come in: it is on the way, not a dead end).
        src = roadmap.edge_sources.astype(np.int64)
        dst = roadmap.indices.astype(np.int64)
        loop = src == dst
        src, dst = src[~loop], dst[~loop]
        ends = np.concatenate([src, dst])
        other = np.concatenate([dst, src])
        pairs = np.unique(ends * num_nodes + other)
        neighbours = np.bincount(pairs // num_nodes, minlength=num_nodes)
        self.dead_end = neighbours == 1  # (num_nodes,) bool
        out_degree = np.isfinite(lengths).sum(axis=1)
        self.dead_end &= out_degree == 1  # and it can be left
        self.exit_of = np.where(self.dead_end, heads[:, 0], -1)  # (num_nodes,) its one way out

    def step(
        self,
        node: np.ndarray,
        goal: np.ndarray,
        fixed: np.ndarray,
        priority: np.ndarray,
        credit: np.ndarray,
    ) -> PibtStep:
        """The node of every robot at the next tick.

        Args:
            node: Where each robot stands; distinct. # (R,) int64
            goal: Each robot's goal node, -1 for none. # (R,) int64
            fixed: Robots that must stay (servicing). # (R,) bool
            priority: Larger goes first; ties go to the lower index. # (R,)
            credit: Metres each robot has saved towards a move longer than a tick. # (R,)

        Returns:
            The next nodes (each robot's node or an out-neighbour; all distinct, no swaps) and
            what the simulator accounts from them.
        """
        r = node.size
        if r == 0:
            empty = np.zeros(0)
            return PibtStep(node.copy(), empty, empty.astype(bool), empty)
        cand = self._cand[node]  # (R, D+1)
        length = self._cand_len[node]  # (R, D+1)
        # Robots heading somewhere rank a move to v by its length plus d(v, goal), the cost of
        # the best path through v, and the stay by d(node, goal) plus a tick's drive (a move on
        # a shortest path beats waiting, a sideways one ties with it and loses to it). A robot at
        # its goal, or with none, ranks as idle: stay 0, any move 1.
        key = np.where(np.isfinite(length), 1.0, np.inf)
        key[:, 0] = 0.0
        dist = np.full(cand.shape, np.inf)
        heading = (goal >= 0) & (goal != node) & ~fixed
        if heading.any():
            dist[heading] = self.distances.between(cand[heading], goal[heading][:, None])
            key[heading] = length[heading] + dist[heading]
            key[heading, 0] = dist[heading, 0] + self.step_m
        if (~heading).any() and heading.any():
            # Pushed aside, a robot without a way to go avoids the others' goals (it would be
            # in the way again there).
            self._is_goal[goal[heading]] = True
            idle = ~heading
            key[idle, 1:] += _GOAL_TIE * self._is_goal[cand[idle, 1:]]
            self._is_goal[goal[heading]] = False
        closed = self.dead_end[cand] & (cand != goal[:, None])
        closed[:, 0] = False
        key[closed | ~np.isfinite(length)] = np.inf
        affordable = length <= credit[:, None] + self.step_m + 1e-9
        here = node.tolist()
        occupant = dict(zip(here, range(r), strict=True))
        if len(occupant) != r:
            raise ValueError("PibtPlanner.step: two robots stand on one node")
        self._occupied[node] = True
        taken = self._occupied[cand]
        self._occupied[node] = False
        taken[:, 0] = False
        tie = np.where(taken, _FREE_TIE, 0.0) + np.where(affordable, 0.0, _CREDIT_TIE)
        order = np.argsort(key + tie, axis=1, kind="stable")
        cand = np.take_along_axis(cand, order, axis=1)
        length = np.take_along_axis(length, order, axis=1)
        dist = np.take_along_axis(dist, order, axis=1)
        valid = np.isfinite(np.take_along_axis(key, order, axis=1))
        affordable = np.take_along_axis(affordable, order, axis=1)
        # A move the robot cannot afford yet is encoded as -(node + 2): ranked better than the
        # stay it makes the robot wait for credit; it is taken only when the robot is pushed.
        coded = np.where(affordable, cand, -cand - 2)
        coded[~valid] = -1  # padding and closed dead ends: skipped
        candidates = coded.tolist()
        nxt = [-1] * r
        reserved: dict[int, int] = {}
        for i in np.flatnonzero(fixed).tolist():
            nxt[i] = here[i]
            reserved[here[i]] = i

        def pibt(i: int, parent_node: int) -> bool:
            pushed = parent_node >= 0
            for c in candidates[i]:
                if c < 0:
                    if c == -1:
                        continue
                    if not pushed:
                        break  # wait for the credit of a better move
                    c = -c - 2
                if c in reserved or c == parent_node:
                    continue
                reserved[c] = i
                nxt[i] = c
                k = occupant.get(c, -1)
                if k >= 0 and k != i and nxt[k] == -1 and not pibt(k, here[i]):
                    reserved[c] = k  # k stays where it is; try the next candidate
                    continue
                return True
            nxt[i] = here[i]
            if not pushed:
                reserved[here[i]] = i
            return False

        if sys.getrecursionlimit() < r + 100:  # a push chain is at most R robots long
            sys.setrecursionlimit(r + 100)
        for i in np.argsort(-priority, kind="stable").tolist():
            if nxt[i] == -1:
                pibt(i, -1)
        out = np.asarray(nxt, dtype=np.int64)
        rows = np.arange(r)
        pick = np.argmax(cand == out[:, None], axis=1)  # the stay precedes the padding
        # A robot's own first choice is the first valid candidate (the stay is always valid);
        # a move there it could not afford makes its stay a wait for credit, not a block.
        wanted = length[rows, np.argmax(valid, axis=1)]
        waits_for_credit = heading & (out == node) & (wanted > credit + self.step_m + 1e-9)
        return PibtStep(
            next_node=out,
            moved_m=np.where(out != node, length[rows, pick], 0.0),
            waits_for_credit=waits_for_credit,
            distance_left=np.where(heading, dist[rows, pick], np.inf),
        )
