"""Hybrid-KM: allocate real and predicted tasks together (paper section IV-B, DESIGN 6).

**Rounds.** Whenever a new 30 s frame starts, the forecaster's ``predict(history)`` gives the
expected tasks per sector over the next ``horizon_frames`` frames (``oracle-km``: the true
counts; ``null-km``: zeros; :mod:`allocators.hybrid_rounds`). Every decision step the forecast
becomes **predicted tasks** (*slots*, :mod:`allocators.slots`): placed in time (the ``k``-th task
of a sector is due when its cumulative expected count reaches ``k - 1/2``; tasks of the frame
already published are taken off) and in space (the ``k``-th slot of a sector is served from its
``k``-th anchor node, a greedy p-median of the sector's past pickups,
:mod:`warehouse_env.world.placement`; or its centre).

**Cost.** The matching (``scipy.optimize.linear_sum_assignment``) is over the candidate robots
(every robot not carrying a task; and, for slots only, loaded robots from their drop-off once
free: a slot matched to one is reserved, nothing is sent) against the open real tasks, the slots
and one "stay" option per robot (cost 0: keep the current plan). It runs at every step where
something changed (a task published, a robot freed, a new round).
(:func:`warehouse_env.sim.matching.match_or_stay` solves it: above 200 candidate robots in a reduced
form with the same optimal cost.) The paper's cost, for robot
``j`` and task ``i``::

    C_ij = alpha * u(T_i) + beta * d_h(r_j, T_i) + sigma * eta_S(T_i)    (alpha = 0 for real tasks)
    u(T) = mu * Con(T) - (1 - mu) * EnScore(X_raw)

keeps every element, and here is what each does:

* ``d_h``, distance in units of the largest centre-to-centre distance. For a real task it is the
  distance from the robot (once free, from the node it reaches next) to the pickup: the cost.
  For a slot it enters through the **expected saving** (metres of pickup distance)::

      saving = q * max(0, D_S - rho - late) - (1 - q) * kappa * d - tau * slack
               - t_w * (d - D_S)

  ``d`` the distance to the slot's node; ``late`` how far behind the slot's due time the robot
  arrives (``(arrival - due)+ * speed``); ``slack`` how early (``(due - arrival)+ * speed``:
  a robot sent now to a task needed in five minutes is tied up for nothing, and another can go
  later); ``D_S`` the distance a task of the sector waits for when a robot comes from the
  stations (where robots stand after delivering), ``rho`` the distance still to drive from the
  slot's node; ``q`` the chance that the sector gets at least ``k`` more tasks over the horizon
  for its ``k``-th slot (:meth:`HybridKMAllocator.slot_terms`); ``kappa`` the weight of a
  misguided trip; ``t_w`` the weight of driving farther than a robot from the stations would.
  The slot's cost is ``- beta * saving / scale``, and **a robot is sent only when its expected
  saving is positive** (otherwise the pair is forbidden and it stays). The slot columns of the
  matrix are computed in :mod:`allocators.slot_costs`.
* ``u``: ``Con`` is the forecast's relative uncertainty ``sqrt(sum_h std^2) / (E + sqrt(sum_h
  std^2))`` in [0, 1); ``EnScore`` the normalised entropy of the sector's recent counts (a
  steady history makes a forecast more trustworthy). ``alpha * u`` shifts a slot's cost.
* ``eta_S``: the sector's completion rate over the last ``completion_window_s``: well-served
  sectors are dearer, lagging ones cheaper, on real tasks and slots alike.
* Real tasks also get ``- real_task_bonus`` (served first, as many as classic-km would serve)
  and ``- age_weight * age * speed / scale`` (older tasks first when robots are short).

**Holding.** A robot matched to a slot pre-positions at the slot's node, serving its sector, held
for ``hold_s`` (its own setting; renewed at each round while it keeps a slot of that sector).
It is **not locked** in the sector: it may take any real task, or move to serve another sector,
at ``+ leave_weight * beta * pending_m / scale`` (``pending_m`` the distance of its trip so far:
what leaving loses, since that trip becomes misguided). It is released when its hold ends (the
prediction was false). A robot heading empty
to a real task may switch to a cheaper one (``rematch``); a robot's current choice is discounted
by ``hysteresis`` so that nothing oscillates. A robot waiting at a node takes a task published
there at publish (the simulator's rule).

**The paper's first version** (kept for the ablation, each change its own flag): held robots
locked into their sector (``sector_lock``), held for the forecast horizon and released when the
next round does not support them (``hold_s=None``), slots all due now (``slot_timing=False``) at
the sector centre (``placement="centre"``), sent when ``C < stay_cost`` (``saving_gate=False``),
with robots free now only (``plan_loaded=False``). ``benchmarks/tables/ablation.py`` measures each.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.special import ndtr

from allocators.hybrid_config import HybridKMConfig
from allocators.hybrid_rounds import Forecaster, PredictionRound, round_forecast, round_terms
from allocators.registry import register
from allocators.slot_costs import (
    held_robot_costs,
    saving_gated_costs,
    slot_reach_m,
    stay_gated_costs,
)
from allocators.slots import Slots, centre_residual_m, slots_from_forecast
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.sim.allocation import AllocationView, AssignKind, Assignment
from warehouse_env.sim.matching import (
    RealTaskWeights,
    decision_signature,
    distance_scale,
    match_or_stay,
    real_task_costs,
)
from warehouse_env.types import Forecast, RobotState
from warehouse_env.world.distances import NodeDistances
from warehouse_env.world.placement import sector_anchors
from warehouse_env.world.warehouse import Warehouse

IDLE, TO_PICKUP, PREPOSITIONING, LOADED = (int(s) for s in RobotState)


class HybridKMAllocator:
    """Hybrid-KM over real and predicted tasks (module docstring).

    Args:
        forecaster: Any object with ``predict(history) -> Forecast``; ``None`` with
            ``oracle=True`` reads the episode's true future counts instead.
        past: The task-flow history before the episode (for forecasters that need more than the
            episode's own frames, e.g. a day back); none = the episode's frames only.
        config: Weights and rules; keyword arguments override single fields.
        oracle: Use the true future flow (``oracle-km``).
        pickup_counts: Past pickups per node, for the anchor nodes (history, never the
            episode); None = uniform over each sector's storage nodes. # (num_nodes,)
    """

    name = "hybrid-km"

    def __init__(
        self,
        forecaster: Forecaster | None = None,
        past: TaskFlowDataset | None = None,
        config: HybridKMConfig | None = None,
        oracle: bool = False,
        pickup_counts: np.ndarray | None = None,
        **overrides: Any,
    ) -> None:
        if forecaster is None and not oracle:
            raise ValueError(
                "hybrid-km needs a forecaster (any object with predict(history) -> Forecast); "
                "use oracle-km for the true future flow, null-km for none"
            )
        self.forecaster = forecaster
        self.past = past
        self.oracle = oracle
        self.pickup_counts = pickup_counts
        base = config or HybridKMConfig()
        self.config = HybridKMConfig(**{**base.__dict__, **overrides}) if overrides else base
        if oracle:
            self.name = "oracle-km"
        if past is not None and past.num_frames > self.config.past_frames:
            self.past = past.slice_frames(
                past.num_frames - self.config.past_frames, past.num_frames
            )
        self._round = PredictionRound()
        self.last_forecast: Forecast | None = None
        self.rounds = 0
        self._signature: tuple[int, ...] = ()
        self._anchors_for: Warehouse | None = None

    def reset(self, warehouse: Warehouse, num_robots: int) -> None:
        cfg = self.config
        self._round = PredictionRound()
        self.last_forecast = None
        self.rounds = 0
        self._signature = ()
        self._scale = distance_scale(warehouse)
        self._lam = warehouse.sectors.num_sectors
        if warehouse is not self._anchors_for:  # anchors depend on the map and the past only
            anchors = sector_anchors(warehouse, cfg.anchors_per_sector, self.pickup_counts)
            self._station_m = anchors.station_m
            if cfg.placement == "centre":
                centre = warehouse.sectors.centre.astype(np.int64)
                self._nodes = centre[:, None]
                self._residual = centre_residual_m(warehouse)[:, None]
            else:
                self._nodes, self._residual = anchors.nodes, anchors.residual_m
            self._to_slot_nodes = NodeDistances(warehouse.distances, self._nodes)
            self._anchors_for = warehouse

    # ------------------------------------------------------------------ forecasts
    def _new_round(self, view: AllocationView) -> None:
        cfg = self.config
        forecast = round_forecast(
            view,
            self.forecaster,
            self.past,
            oracle=self.oracle,
            horizon_frames=cfg.horizon_frames,
            num_sectors=self._lam,
        )
        self.last_forecast = forecast
        mean, self._round.u, self._round.spread = round_terms(forecast, view, cfg)
        self._round.mean = mean
        if not cfg.slot_timing:  # v0: round(E_S) slots per sector for the whole round, due now
            self._round.slots = self._place(
                np.zeros(0), view.now_s, view.now_s, view.frame_s, mean, timed=False
            )
        self._round.new = True
        self.rounds += 1

    def _place(
        self,
        published: np.ndarray,
        now_s: float,
        frame_start_s: float,
        frame_s: float,
        mean: np.ndarray,
        timed: bool,
    ) -> Slots:
        cfg = self.config
        if not timed:
            total = mean.sum(axis=1, keepdims=True)
            mean, published, frame_start_s, frame_s = total, np.zeros(self._lam), now_s, 1e-9
        return slots_from_forecast(
            mean,
            now_s,
            frame_start_s,
            frame_s,
            published if published.size else np.zeros(self._lam),
            self._nodes,
            self._residual,
            cfg.max_predicted_per_sector,
        )

    def slots(self, view: AllocationView) -> Slots:
        """This step's predicted tasks (module docstring); clairvoyant-km overrides it."""
        if not self.config.slot_timing:
            return self._round.slots
        start = self._round.frame * view.frame_s
        return self._place(
            view.published_since(start), view.now_s, start, view.frame_s, self._round.mean, True
        )

    def slot_terms(self, slots: Slots) -> tuple[np.ndarray, np.ndarray]:
        """``u`` and confidence ``q`` of each slot. # (slots,) each

        ``q`` of the ``k``-th slot of a sector is the chance that the sector gets at least ``k``
        more tasks over the horizon, under a normal law of mean the expected count and standard
        deviation ``sqrt(sum_h std^2)`` (1 for a certain forecast): the first slots of a busy
        sector are near certain, the last ones a toss-up.
        """
        spread = self._round.spread[slots.sector]
        margin = slots.expected - (slots.rank + 0.5)
        q = np.where(spread > 0, ndtr(margin / np.maximum(spread, 1e-12)), (margin >= 0) * 1.0)
        return self._round.u[slots.sector], q

    # ------------------------------------------------------------------ matching
    def _candidates(self, view: AllocationView, new_round: bool) -> np.ndarray:
        state = view.robot_state
        cfg = self.config
        full = cfg.rematch or new_round
        if cfg.plan_loaded and self._has_slots:
            return np.arange(state.size)
        if full:  # every robot not carrying a task
            return np.flatnonzero(state != LOADED)
        return np.flatnonzero((state == IDLE) | (state == PREPOSITIONING))

    def __call__(self, view: AllocationView) -> Assignment:
        frame = int(np.floor(view.now_s / view.frame_s))
        if frame != self._round.frame:
            self._round.frame = frame
            self._new_round(view)
        new_round = self._round.new
        self._round.new = False
        slots = self.slots(view)
        self._has_slots = len(slots) > 0
        robots = self._candidates(view, new_round)
        # Nothing new since the last matching (same round, same open tasks, same free robots):
        # it still stands, and robots only got closer to their targets.
        signature = decision_signature(view, frame, robots)
        unchanged = signature == self._signature
        self._signature = signature
        if robots.size == 0 or (unchanged and not new_round):
            return Assignment.empty()
        cost, real_tasks = self.cost_matrix(view, robots, slots)
        rows, cols = match_or_stay(cost, real_tasks.size, self.config.exact_ties_up_to)
        return self._to_assignment(view, robots, rows, cols, real_tasks, slots, new_round)

    def real_task_weights(self) -> RealTaskWeights:
        """The real-task part of the config, for
        :func:`~warehouse_env.sim.matching.real_task_costs`."""
        cfg = self.config
        return RealTaskWeights(
            beta=cfg.beta,
            sigma=cfg.sigma,
            real_task_bonus=cfg.real_task_bonus,
            age_weight=cfg.age_weight,
            hysteresis=cfg.hysteresis,
            leave_weight=cfg.leave_weight,
            leave_bonus_share=cfg.leave_bonus_share,
            sector_lock=cfg.sector_lock,
            completion_window_s=cfg.completion_window_s,
            rematch=cfg.rematch,
        )

    def cost_matrix(
        self, view: AllocationView, robots: np.ndarray, slots: Slots
    ) -> tuple[np.ndarray, np.ndarray]:
        """The cost of every candidate robot against the real tasks and the slots.

        Staying (keeping the current plan) costs 0 and is added by
        :func:`~warehouse_env.sim.matching.match_or_stay`.

        Returns:
            The cost # (robots, real + slots) and the real tasks' ids # (real,).
        """
        cfg = self.config
        scale, speed = self._scale, view.speed_mps
        node, ready = view.robot_positions(robots)
        delay_m = np.maximum(0.0, ready - view.now_s) * speed  # (robots,)
        eta = view.recent_completion(cfg.completion_window_s)
        # Real tasks: the matcher null-km is, shared with the residual env (warehouse_env).
        real_cost, real_tasks = real_task_costs(
            view, robots, node, delay_m, eta, scale, self.real_task_weights()
        )
        n_real, n_slot, n_rob = real_tasks.size, len(slots), robots.size
        cost = np.zeros((n_rob, n_real + n_slot))
        cost[:, :n_real] = real_cost
        sector = view.robot_sector[robots]
        holding = (view.robot_state[robots] == PREPOSITIONING) & (sector >= 0)
        # Slots.
        if n_slot:
            uniq, where = np.unique(slots.node, return_inverse=True)
            d_node = self._to_slot_nodes.matrix(node, uniq) + delay_m[:, None]  # (robots, nodes)
            u, confidence = self.slot_terms(slots)
            column = cfg.alpha * u + cfg.sigma * eta[slots.sector]  # (slots,)
            station = self._station_m[slots.sector]  # (slots,)
            if cfg.saving_gate:
                reach = self._reach(view, d_node, slots, station, confidence)  # (slots,)
                block = saving_gated_costs(
                    view, d_node, where, reach, column, slots, station, confidence, scale, cfg
                )
            else:
                block = stay_gated_costs(d_node, where, column, scale, cfg)
            if holding.any():
                held_robot_costs(block, view, robots, np.flatnonzero(holding), slots, scale, cfg)
            cost[:, n_real:] = block
        return cost, real_tasks

    def _reach(
        self,
        view: AllocationView,
        d_node: np.ndarray,
        slots: Slots,
        station: np.ndarray,
        confidence: np.ndarray,
    ) -> np.ndarray:
        """:func:`~allocators.slot_costs.slot_reach_m` of each slot at this policy's weights
        (``station``: its sector's station distance). # (slots,)"""
        return slot_reach_m(view, d_node, slots, station, confidence, self.config)

    def _to_assignment(
        self,
        view: AllocationView,
        robots: np.ndarray,
        rows: np.ndarray,
        cols: np.ndarray,
        real_tasks: np.ndarray,
        slots: Slots,
        new_round: bool,
    ) -> Assignment:
        cfg = self.config
        n_real = real_tasks.size
        hold_s = cfg.hold_s if cfg.hold_s is not None else cfg.horizon_frames * view.frame_s
        hold_until = view.now_s + hold_s
        state = view.robot_state
        robot = robots[rows]
        free = state[robot] != LOADED  # a loaded robot's match is a reservation: nothing is sent
        robot, cols = robot[free], cols[free]
        matched = np.zeros(robots.size, dtype=bool)  # to a real task or a slot (not staying)
        matched[rows[free]] = True
        real = cols < n_real
        task_r, task_t = robot[real], real_tasks[cols[real]]
        changed = view.robot_task[task_r] != task_t
        task_r, task_t = task_r[changed], task_t[changed]
        pre = cols >= n_real
        node_r, k = robot[pre], cols[pre] - n_real
        node_s, node_n = slots.sector[k], slots.node[k]
        kept = (
            (state[node_r] == PREPOSITIONING)
            & (view.robot_sector[node_r] == node_s)
            & (view.robot_target_node[node_r] == node_n)
        )
        if not new_round:  # a kept target is renewed once per round
            node_r, node_n, node_s = node_r[~kept], node_n[~kept], node_s[~kept]
        releases = np.zeros(0, dtype=np.int64)
        if cfg.hold_s is None and new_round:  # v0: a round that does not support a hold ends it
            releases = robots[~matched & (state[robots] == PREPOSITIONING)]
        n_t, n_n, n_x = task_r.size, node_r.size, releases.size
        if n_t + n_n + n_x == 0:
            return Assignment.empty()
        kind = np.repeat(
            np.array([AssignKind.TASK, AssignKind.NODE, AssignKind.RELEASE], dtype=np.int8),
            [n_t, n_n, n_x],
        )
        return Assignment(
            np.concatenate([task_r, node_r, releases]),
            kind,
            np.concatenate([task_t, node_n, np.full(n_x, -1, dtype=np.int64)]),
            np.concatenate([np.full(n_t, np.inf), np.full(n_n, hold_until), np.full(n_x, np.inf)]),
            np.concatenate([np.full(n_t, -1), node_s, np.full(n_x, -1)]).astype(np.int64),
        )


def _make_hybrid(floor: str = "dwell", **kwargs: Any) -> Any:
    """``hybrid-km``: by default (``floor="dwell"``) dwell-km's home plan made from the
    forecast (:func:`allocators.dwell_km.make_dwell_hybrid`), so that its floor is the best
    policy without foresight; ``floor="none"``: the paper's slots (this module)."""
    if _floor(floor) == "dwell":
        from allocators.dwell_km import make_dwell_hybrid

        if kwargs.get("config") is not None:
            raise ValueError(
                "config (a HybridKMConfig) sets the slot formulation: pass floor='none' with it; "
                "the dwell floor takes DwellConfig fields as options"
            )
        kwargs.pop("config", None)
        return make_dwell_hybrid(**kwargs)
    return HybridKMAllocator(**kwargs)


def _make_oracle(floor: str = "none", **kwargs: Any) -> Any:
    if _floor(floor) == "dwell":
        from allocators.dwell_km import make_dwell_hybrid

        kwargs.pop("forecaster", None)
        return make_dwell_hybrid(None, oracle=True, **kwargs)
    return HybridKMAllocator(forecaster=None, oracle=True, **kwargs)


def _floor(floor: str) -> str:
    if floor not in ("none", "dwell"):
        raise ValueError(f"hybrid-km's floor must be 'none' or 'dwell'; got {floor!r}")
    return floor


register("hybrid-km", _make_hybrid)
register("oracle-km", _make_oracle)
