"""The real-task matcher of Hybrid-KM, shared by ``allocators`` and the residual environment.

Hybrid-KM (``allocators.hybrid_km``) matches robots to real and predicted tasks in one Hungarian
assignment. Its real-task part is what ``null-km`` (Hybrid-KM with a zero forecast: no predicted
tasks) amounts to, and the residual environment (:mod:`warehouse_env.envs.residual`) serves real
tasks with exactly that matcher while an agent decides where robots are held. The environment
may not import ``allocators``, so the piece both need lives here:

* :func:`real_task_costs`, the cost of each candidate robot for each open real task (Hybrid-KM's
  ``cost_matrix`` calls it for its real-task columns);
* :class:`RealTaskMatcher`, ``null-km``'s decision on an
  :class:`~warehouse_env.sim.allocation.AllocationView`: the same candidates, the same "nothing new
  since the last matching" skip, the same cost with one stay column per robot, the same
  ``linear_sum_assignment``. A test checks that it gives ``null-km``'s episode bit for bit.

The cost of robot ``j`` for real task ``i`` (Hybrid-KM's ``C_ij`` with ``alpha = 0``)::

    C_ij = beta * d(r_j, T_i) / scale + sigma * eta_S(T_i) - real_task_bonus
           - age_weight * age_i * speed / scale
           - hysteresis                          (the task robot j is fetching now)
           + leave_weight * beta * pending_m_j / scale + leave_bonus_share * real_task_bonus
                                                 (a robot whose trip so far served another
                                                  sector than T_i's: that trip becomes misguided)

``d`` from the robot once free (the node it reaches next), ``scale`` the largest
centre-to-centre sector distance; loaded robots cannot take a real task (``BIG``).

**Solving it** (:func:`match_or_stay`, also Hybrid-KM's): every robot may keep its plan at cost
0 instead of taking a column. Up to :data:`EXACT_TIES_UP_TO` candidate robots this is one
Hungarian assignment with one stay column per robot, as the recorded episodes were made. Above
it the same problem is solved in a *reduced form* with the same optimal cost, about twice as
fast at 500 robots: the stay block is dropped (costs clamped at 0), and when every robot that
may take a real task prefers each real task to anything else and there are at least as many real
tasks as such robots, the real tasks and the rest are two separate assignments. Among optima of
equal cost the reduced form may pick another one (idle robots on one station node are ties).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from warehouse_env.sim.allocation import AllocationView, AssignKind, Assignment
from warehouse_env.types import RobotState
from warehouse_env.world.warehouse import Warehouse

BIG = 1.0e9  # a forbidden pair
EXACT_TIES_UP_TO = 200  # candidate robots up to which match_or_stay keeps the stay-column form
TO_PICKUP, PREPOSITIONING, LOADED = (
    int(RobotState.TO_PICKUP),
    int(RobotState.PREPOSITIONING),
    int(RobotState.LOADED),
)


@dataclass(frozen=True)
class RealTaskWeights:
    """The weights of the real-task cost (module docstring); defaults are Hybrid-KM's.

    Attributes:
        beta: Weight of the normalised distance.
        sigma: Weight of the sector completion rate ``eta_S``.
        real_task_bonus: Subtracted from every real-task cost (real tasks before staying).
        age_weight: Metres of detour worth one second of a task's age.
        hysteresis: Discount of the task a robot is fetching now (nothing oscillates).
        leave_weight: Weight of a pre-positioning trip that leaving its sector makes misguided.
        leave_bonus_share: Share of ``real_task_bonus`` added on leaving.
        sector_lock: Held robots take only their sector's tasks (Hybrid-KM v0).
        completion_window_s: Window of ``eta_S``.
        rematch: Robots heading to a real task take part in every matching.
    """

    beta: float = 1.0
    sigma: float = 0.05
    real_task_bonus: float = 10.0
    age_weight: float = 0.0
    hysteresis: float = 0.05
    leave_weight: float = 10.0
    leave_bonus_share: float = 0.0
    sector_lock: bool = False
    completion_window_s: float = 600.0
    rematch: bool = True

    def __post_init__(self) -> None:
        for name in ("beta", "sigma", "real_task_bonus", "age_weight", "hysteresis"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"RealTaskWeights.{name} must be >= 0; got {getattr(self, name)}")
        if not self.leave_weight >= 0:
            raise ValueError(f"RealTaskWeights.leave_weight must be >= 0; got {self.leave_weight}")
        if not self.completion_window_s > 0:
            raise ValueError("RealTaskWeights.completion_window_s must be > 0")


def distance_scale(warehouse: Warehouse) -> float:
    """The largest finite centre-to-centre sector distance (1 when there is none)."""
    distance = warehouse.sectors.distance
    finite = distance[np.isfinite(distance)]
    return float(finite.max()) if finite.size and finite.max() > 0 else 1.0


def real_task_costs(
    view: AllocationView,
    robots: np.ndarray,
    node: np.ndarray,
    delay_m: np.ndarray,
    eta: np.ndarray,
    scale: float,
    weights: RealTaskWeights,
) -> tuple[np.ndarray, np.ndarray]:
    """The cost of each candidate robot for each open real task it may take.

    Args:
        view: The allocation view.
        robots: Candidate robots. # (robots,)
        node: Where each is next free (``view.robot_positions(robots)``). # (robots,)
        delay_m: ``speed * (ready - now)+`` of each. # (robots,)
        eta: Completion rate per sector (``view.recent_completion``). # (λ,)
        scale: :func:`distance_scale` of the map.
        weights: The weights.

    Returns:
        The cost # (robots, real) and the real tasks' ids # (real,): every open task when every
        robot not carrying one is a candidate, else the unassigned ones and those held by a
        candidate.
    """
    w = weights
    held_by = view.open_robot
    if robots.size >= np.count_nonzero(view.robot_state != LOADED):
        real = np.arange(held_by.size)  # every holder (fetching, not loaded) is a candidate
    else:
        candidate = np.zeros(view.robot_state.size, dtype=bool)
        candidate[robots] = True
        # held_by = -1 reads the last robot's flag, but is taken anyway.
        real = np.flatnonzero((held_by < 0) | candidate[held_by])
    real_tasks = view.open_tasks[real]
    real_sector = view.open_sector[real]
    n_real = real.size
    # Loaded robots cannot take a real task: only the others' costs are computed.
    cost_all = np.full((robots.size, n_real), BIG)
    free = np.flatnonzero(view.robot_state[robots] != LOADED)
    robots, node, delay_m = robots[free], node[free], delay_m[free]
    speed = view.speed_mps
    d_real = view.warehouse.distances.matrix(node, view.open_pickup[real]) + delay_m[:, None]
    age = view.now_s - view.open_publish_s[real]
    cost = (
        w.beta * d_real / scale
        + w.sigma * eta[real_sector][None, :]
        - w.real_task_bonus
        - w.age_weight * age[None, :] * speed / scale
    )
    task = view.robot_task[robots]
    fetching = np.flatnonzero((task >= 0) & (view.robot_state[robots] == TO_PICKUP))
    if fetching.size:
        col = np.searchsorted(real_tasks, task[fetching])
        cost[fetching, col] -= w.hysteresis
    holding = (view.robot_state[robots] == PREPOSITIONING) & (view.robot_sector[robots] >= 0)
    serving = view.robot_pending_sector[robots]  # the sector a trip so far was for
    if (serving >= 0).any() and n_real:
        rows = np.flatnonzero(serving >= 0)
        away = (real_sector[None, :] != serving[rows][:, None]) & (
            view.open_pickup[real][None, :] != view.robot_target_node[robots][rows][:, None]
        )
        if w.sector_lock:  # v0: a held robot takes only its sector's tasks
            leave = np.where(holding[rows], BIG, 0.0)[:, None]
        else:  # what leaving loses: the trip so far becomes misguided
            leave = w.leave_weight * w.beta * view.robot_pending_m[robots][rows] / scale
            leave = leave[:, None] + w.leave_bonus_share * w.real_task_bonus
        cost[np.ix_(rows, np.arange(n_real))] += np.where(away, leave, 0.0)
    cost_all[free] = cost
    return cost_all, real_tasks


def match_or_stay(
    cost: np.ndarray, n_real: int = 0, exact_ties_up_to: int = EXACT_TIES_UP_TO
) -> tuple[np.ndarray, np.ndarray]:
    """The least-cost matching of rows to columns where every row may also stay (cost 0).

    Args:
        cost: The cost of each row (robot) for each column (task, slot); ``BIG`` forbids a pair.
            # (rows, columns)
        n_real: The first ``n_real`` columns are real tasks (lets the reduced form split them
            off, module docstring).
        exact_ties_up_to: Up to this many rows, one assignment with a stay column per row (the
            tie order of the recorded episodes); above, the reduced form of the same problem.

    Returns:
        The matched rows # (matched,), ascending, and their columns # (matched,): the pairs of
        an optimal matching, rows that stay left out.
    """
    n_rows, n_cols = cost.shape
    if n_rows <= exact_ties_up_to:
        full = np.zeros((n_rows, n_cols + n_rows))
        full[:, :n_cols] = cost
        stay = np.full((n_rows, n_rows), BIG)
        np.fill_diagonal(stay, 0.0)
        full[:, n_cols:] = stay
        rows, cols = linear_sum_assignment(full)
        keep = (cols < n_cols) & (full[rows, cols] < BIG / 2)
        return rows[keep], cols[keep]
    split = _real_task_split(cost, n_real)
    if split is None:
        return _clamped_matching(cost)
    takers, rest = split  # every taker takes a real task in every optimum
    rows, cols = linear_sum_assignment(cost[takers, :n_real])
    other_rows, other_cols = _clamped_matching(cost[np.ix_(rest, np.arange(n_real, n_cols))])
    rows = np.concatenate([takers[rows], rest[other_rows]])
    cols = np.concatenate([cols, other_cols + n_real])
    order = np.argsort(rows, kind="stable")
    return rows[order], cols[order]


def _clamped_matching(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`match_or_stay` without the stay block: costs clamped at 0, rows and columns with
    nothing below 0 left out (they stay, they are not taken). A matching of that matrix covering
    its shorter side is an optimal partial one of the original: its pairs below 0 (a pair at or
    above 0 is never better than staying), and with every cost at most 0 any partial matching
    grows into one covering the shorter side at no extra cost. With more rows than columns the
    assignment is solved that way round (the columns matched), never padded with stay columns:
    identical zero columns made it about 3x slower at 500 robots."""
    negative = cost < 0
    rows = np.flatnonzero(negative.any(axis=1))
    cols = np.flatnonzero(negative.any(axis=0))
    if rows.size == 0:
        return rows, cols[:0]
    sub = np.minimum(cost[np.ix_(rows, cols)], 0.0)
    r, c = linear_sum_assignment(sub)  # rows ascending, as match_or_stay returns them
    keep = sub[r, c] < 0
    return rows[r[keep]], cols[c[keep]]


def _real_task_split(cost: np.ndarray, n_real: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The rows that take a real task in every optimum and the others, when that is provable.

    The takers are the rows allowed any real task. When each of them may take every real task,
    likes each better than staying and than any other column, and the real tasks are at least as
    many as the takers, a taker left without a real task would leave one open that it prefers:
    no optimum does that, so the takers and the real tasks form an assignment of their own.
    None when any condition fails.
    """
    if n_real == 0:
        return None
    real = cost[:, :n_real]
    allowed = real < BIG / 2
    takers_mask = allowed.any(axis=1)
    takers = np.flatnonzero(takers_mask)
    if takers.size == 0 or takers.size > n_real or not allowed[takers].all():
        return None
    worst_real = real[takers].max(axis=1)
    if cost.shape[1] > n_real:
        best_other = np.minimum(cost[takers, n_real:].min(axis=1), 0.0)
    else:
        best_other = np.zeros(takers.size)
    if not (worst_real < best_other).all():
        return None
    return takers, np.flatnonzero(~takers_mask)


def decision_signature(view: AllocationView, frame: int, robots: np.ndarray) -> tuple[int, ...]:
    """What a matching decision depends on beyond robots moving closer to their targets: the
    frame, the open tasks (count and newest), those unassigned, the idle robots, the candidates
    and the robots serving a sector. The same signature twice in a frame means the last matching
    still stands (null-km's and Hybrid-KM's skip)."""
    state = view.robot_state
    return (
        frame,
        int(view.open_tasks.size),
        int(view.open_tasks[-1]) if view.open_tasks.size else -1,
        int(np.count_nonzero(view.open_robot < 0)),
        int(np.count_nonzero(state == int(RobotState.IDLE))),
        int(robots.size),
        int(np.count_nonzero(view.robot_sector >= 0)),
    )


class RealTaskMatcher:
    """``null-km``'s decision: Hybrid-KM's matcher over real tasks only (module docstring).

    Stateful like the allocator: it remembers the frame (a new frame is a new round) and the
    signature of the last matching, and skips a step where nothing changed.

    Args:
        weights: The cost weights (Hybrid-KM's defaults when None).
        exact_ties_up_to: :func:`match_or_stay`'s switch to the reduced form.
    """

    name = "real-task-matcher"

    def __init__(
        self, weights: RealTaskWeights | None = None, exact_ties_up_to: int = EXACT_TIES_UP_TO
    ) -> None:
        self.weights = weights or RealTaskWeights()
        self.exact_ties_up_to = exact_ties_up_to
        self._scale = 1.0
        self._frame = -1
        self._signature: tuple[int, ...] = ()

    def reset(self, warehouse: Warehouse, num_robots: int) -> None:
        """Forgets the last round before a new episode."""
        self._scale = distance_scale(warehouse)
        self._frame = -1
        self._signature = ()

    def __call__(self, view: AllocationView) -> Assignment:
        frame = int(np.floor(view.now_s / view.frame_s))
        new_round = frame != self._frame
        self._frame = frame
        state = view.robot_state
        if self.weights.rematch or new_round:  # every robot not carrying a task
            robots = np.flatnonzero(state != LOADED)
        else:
            robots = np.flatnonzero((state == int(RobotState.IDLE)) | (state == PREPOSITIONING))
        signature = decision_signature(view, frame, robots)
        unchanged = signature == self._signature
        self._signature = signature
        if robots.size == 0 or (unchanged and not new_round):
            return Assignment.empty()
        if robots.size * 2 >= state.size:  # most robots: read them off everyone's, which the
            every_node, every_ready = view.robot_positions()  # filling of held targets reuses
            node, ready = every_node[robots], every_ready[robots]
        else:
            node, ready = view.robot_positions(robots)
        delay_m = np.maximum(0.0, ready - view.now_s) * view.speed_mps  # (robots,)
        eta = view.recent_completion(self.weights.completion_window_s)
        real_cost, real_tasks = real_task_costs(
            view, robots, node, delay_m, eta, self._scale, self.weights
        )
        rows, cols = match_or_stay(real_cost, real_tasks.size, self.exact_ties_up_to)
        task_r, task_t = robots[rows], real_tasks[cols]
        changed = view.robot_task[task_r] != task_t
        task_r, task_t = task_r[changed], task_t[changed]
        if task_r.size == 0:
            return Assignment.empty()
        return Assignment(
            task_r,
            np.full(task_r.size, AssignKind.TASK, dtype=np.int8),
            task_t,
            np.full(task_r.size, np.inf),
            np.full(task_r.size, -1, dtype=np.int64),
        )
