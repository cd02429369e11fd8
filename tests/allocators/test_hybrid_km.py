"""Hybrid-KM: its terms by hand, the pre-scheduling rules in scripted scenarios, the controls."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import allocators
from allocators.clairvoyant_km import ClairvoyantKMAllocator
from allocators.hybrid_config import HybridKMConfig
from allocators.hybrid_km import HybridKMAllocator
from allocators.hybrid_terms import (
    confidence_term,
    entropy_score,
    expected_saving,
    saving_reach_m,
    uncertainty_cost,
)
from tests.conftest import corridor_warehouse
from warehouse_env.sim.allocation import AssignKind
from warehouse_env.sim.matching import BIG, match_or_stay
from warehouse_env.sim.metrics import SegmentKind, compute_metrics
from warehouse_env.sim.scenario import ScenarioConfig, build_scenario
from warehouse_env.sim.simulator import Simulator
from warehouse_env.types import Forecast, RobotState, TaskSet
from warehouse_env.world.warehouse import Warehouse


class FrameForecaster:
    """Predicts the same expected counts per sector and frame every round."""

    name = "frames"

    def __init__(self, mean: list[list[float]], std: float = 0.0) -> None:
        self.mean = np.asarray(mean, dtype=float)
        self.std, self.calls = std, 0

    def predict(self, history):
        self.calls += 1
        return Forecast(self.mean, np.full_like(self.mean, self.std), frame=history.num_frames)


def spread(per_sector: list[float], horizon: int = 10) -> list[list[float]]:
    """``per_sector`` tasks spread evenly over ``horizon`` frames."""
    return [[e / horizon] * horizon for e in per_sector]


def test_terms__confidence_entropy_and_u_by_hand() -> None:
    mean = np.array([[1.0, 1.0], [0.0, 0.0]])
    std = np.array([[0.3, 0.4], [0.0, 0.0]])
    # spread sqrt(0.09 + 0.16) = 0.5; expected 2 -> 0.5 / 2.5 = 0.2; the empty sector -> 0.
    np.testing.assert_allclose(confidence_term(mean, std), [0.2, 0.0])
    counts = np.array([[1, 4, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0]], dtype=float)  # (frames, λ)
    # sector 0: four equal frames -> entropy log 4 / log 4 = 1; sector 1: one frame -> 0;
    # sector 2: nothing -> 0.
    np.testing.assert_allclose(entropy_score(counts), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(uncertainty_cost([0.2, 0.0], [1.0, 0.0], mu=0.5), [-0.4, 0.0])


def test_expected_saving__by_hand() -> None:
    # Robot 0: 30 m away, arrives at 30 s for a slot due at 50 s (20 m early). Robot 1: 60 m
    # away, arrives at 60 s (10 m late). D_S = 40 m, rho = 5 m, q = 0.8, kappa 2, tau 0.5.
    distance = np.array([[30.0], [60.0]])
    arrival = np.array([[30.0], [60.0]])
    saving = expected_saving(
        distance,
        arrival,
        np.array([50.0]),
        np.array([40.0]),
        np.array([5.0]),
        np.array([0.8]),
        1.0,
        2.0,
        0.5,
    )
    # 0.8 * (40 - 5 - 0) - 0.2 * 2 * 30 - 0.5 * 20 = 28 - 12 - 10 = 6
    # 0.8 * (40 - 5 - 10) - 0.2 * 2 * 60 - 0 = 20 - 24 = -4
    np.testing.assert_allclose(saving, [[6.0], [-4.0]])


def reach_of(q, station, residual, due, kappa=2.0, tau=0.5, t_w=0.1, tol=1e-9):
    """saving_reach_m of one slot, now = 0 and 1 m/s."""
    one = [np.array([v], dtype=float) for v in (due, station, residual, q)]
    return float(saving_reach_m(one[0], 0.0, 1.0, *one[1:], kappa, tau, t_w, tol)[0])


def gain_of(d, q, station, residual, due, kappa=2.0, tau=0.5, t_w=0.1):
    """g(d) = saving - t_w * (d - D_S) of one robot at d m, arriving at d s (now = 0, 1 m/s)."""
    at = np.array([d], dtype=float)
    one = [np.array([v], dtype=float) for v in (due, station, residual, q)]
    return float(expected_saving(at, at, *one, 1.0, kappa, tau)[0] - t_w * (d - station))


def test_saving_reach__by_hand() -> None:
    # q = 0.8, D_S = 40 m, rho = 5 m (c = 35), kappa 2, tau 0.5, t_w 0.1, due in 50 m (E = 50):
    # B = 0.2 * 2 + 0.1 = 0.5, K = 0.1 * 40 = 4. Late side: h1 = 0.8 * (85 - d) - 0.5 d + 4
    # is 0 at d = 72 / 1.3 = 55.38 m; h2 = 4 - 0.5 d at 8 m. Early side: g = 28 + 4 - 25 + 0 * d
    # = 7 > 0 on [0, 50). So the reach is 55.38 m.
    reach = reach_of(0.8, 40.0, 5.0, 50.0)
    assert reach == pytest.approx(72.0 / 1.3, rel=1e-9)
    assert gain_of(55.0, 0.8, 40.0, 5.0, 50.0) > 0 > gain_of(55.5, 0.8, 40.0, 5.0, 50.0)
    # Due in 500 m (far ahead): g = 32 - 250 + 0 * d < 0 on the early side, and the late side's
    # root, (0.8 * 535 + 4) / 1.3 = 332 m, lies before 500 m: no robot saves anything.
    far = reach_of(0.8, 40.0, 5.0, 500.0)
    assert far == -np.inf
    assert max(gain_of(d, 0.8, 40.0, 5.0, 500.0) for d in np.linspace(0, 600, 61)) < 0
    # A certain slot with t_w = 0: h2 = tol > 0 at every distance, so no reach.
    assert np.isinf(reach_of(1.0, 40.0, 5.0, 50.0, t_w=0.0))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    st.floats(0.0, 1.0),
    st.floats(0.0, 500.0),
    st.floats(0.0, 500.0),
    st.floats(-300.0, 900.0),
    st.floats(0.0, 10.0),
    st.floats(0.0, 2.0),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
)
def test_saving_reach__nothing_is_saved_from_the_reach_on(
    q: float,
    station: float,
    residual: float,
    due: float,
    kappa: float,
    tau: float,
    t_w: float,
    beyond: float,
) -> None:
    # Hybrid-KM skips the pairs at or beyond the reach: their saving must not be positive, early
    # or late, and the reach is tight (just below it something is saved, when it is finite and
    # not set by the early side's end).
    reach = reach_of(q, station, residual, due, kappa, tau, t_w)
    if reach == np.inf:  # every distance may save something: nothing to prune
        return
    if reach == -np.inf:  # no distance saves anything, early or late
        for d in (0.0, max(due, 0.0) * beyond, max(due, 0.0), max(due, 0.0) + beyond * 1000):
            assert gain_of(d, q, station, residual, due, kappa, tau, t_w) <= 0.0
        return
    for d in (reach, reach * (1 + beyond) + beyond * 100):
        assert gain_of(d, q, station, residual, due, kappa, tau, t_w) <= 0.0
    if reach > 1e-3 and not np.isclose(reach, due):
        assert gain_of(reach * (1 - 1e-6), q, station, residual, due, kappa, tau, t_w) > -1e-6


def test_config__rejects_bad_weights() -> None:
    with pytest.raises(ValueError, match="mu"):
        HybridKMConfig(mu=1.5)
    with pytest.raises(ValueError, match="alpha"):
        HybridKMConfig(alpha=-1)
    with pytest.raises(ValueError, match="travel_weight"):
        HybridKMConfig(travel_weight=-0.1)
    with pytest.raises(ValueError, match="slack_weight must be finite"):
        HybridKMConfig(slack_weight=float("inf"))
    with pytest.raises(ValueError, match="hold_s"):
        HybridKMConfig(hold_s=0.0)
    with pytest.raises(ValueError, match="placement"):
        HybridKMConfig(placement="corner")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="exact_ties_up_to"):
        HybridKMConfig(exact_ties_up_to=-1)
    with pytest.raises(ValueError, match="exact_ties_up_to"):
        HybridKMConfig(exact_ties_up_to=True)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="needs a forecaster"):
        allocators.make("hybrid-km")


def corridor_sim(
    publish: list[float], pickup: list[int], starts: list[int], frame_s: float = 30.0
) -> Simulator:
    """The corridor of tests/conftest.py: station 0, storage 2 (sector 0), storage 4 (sector 1)."""
    warehouse = corridor_warehouse()
    tasks = TaskSet(
        publish_s=np.array(publish),
        pickup=np.array(pickup),
        dropoff=np.zeros(len(pickup), dtype=np.int64),
        sector=np.array([0 if p == 2 else 1 for p in pickup]),
        frame_s=frame_s,
    )
    return Simulator(warehouse, tasks, np.array(starts))


def step_with(sim: Simulator, policy: HybridKMAllocator, steps: int) -> list:
    decisions = []
    for _ in range(steps):
        a = policy(sim.view())
        decisions.append(a)
        sim.step(a)
    return decisions


def test_rules__idle_robot_is_sent_to_an_anchor_and_takes_the_task_at_publish() -> None:
    # One robot at the station (node 0); sector 1 (node 4, 40 m away) expects one task over the
    # horizon, due at 150 s: saving 40 - 0.2 * (150 - 40) - 0 = 18 m > 0, so it goes now.
    sim = corridor_sim([60.0], [4], [0])
    policy = HybridKMAllocator(FrameForecaster(spread([0.0, 1.0])))
    policy.reset(sim.warehouse, 1)
    first = policy(sim.view())
    assert first.kind.tolist() == [AssignKind.NODE]
    assert first.target.tolist() == [4] and first.sector.tolist() == [1]
    sim.step(first)
    while not sim.done:
        sim.step(policy(sim.view()))
    trace = sim.trace()
    assert trace.task_pickup_s[0] == pytest.approx(60.0)  # waiting there: taken at publish
    assert compute_metrics(trace).mtr == 0.0


def test_rules__a_robot_is_sent_only_when_its_expected_saving_is_positive() -> None:
    # The same slot from a very uncertain forecast (std 2 per frame: q = 0.53): the risk of a
    # misguided 40 m trip outweighs the 40 m saved, so the robot stays.
    sim = corridor_sim([60.0], [4], [0])
    policy = HybridKMAllocator(FrameForecaster(spread([0.0, 1.0]), std=2.0))
    policy.reset(sim.warehouse, 1)
    assert len(policy(sim.view())) == 0


def test_rules__slots_are_placed_in_time_and_robots_leave_when_needed() -> None:
    # oracle-km, one task at 290 s (frame 9, slot due 285 s), robot 40 m away: at 0 s the slack
    # (245 m) costs more than the saving; from the 60 s round on it pays (185 m * 0.2 < 40 m).
    sim = corridor_sim([290.0], [4], [0])
    policy = allocators.make("oracle-km")
    policy.reset(sim.warehouse, 1)
    sent_at = None
    while not sim.done:
        a = policy(sim.view())
        if sent_at is None and (a.kind == AssignKind.NODE).any():
            sent_at = sim.now_s
        sim.step(a)
    assert sent_at == 60.0
    assert sim.task_pickup_s[0] == pytest.approx(290.0)


def test_rules__held_robot_may_take_another_sectors_task_unless_locked() -> None:
    # The robot waits in sector 1 for a task far ahead; at 12 s a task appears in sector 0 and no
    # other robot is free: it takes it (its trip to sector 1 becomes misguided).
    def run(**overrides) -> Simulator:
        sim = corridor_sim([12.0, 900.0], [2, 4], [3])
        policy = HybridKMAllocator(FrameForecaster(spread([0.0, 1.0])), **overrides)
        policy.reset(sim.warehouse, 1)
        step_with(sim, policy, 5)  # 25 s
        return sim

    free = run()
    assert free.task_robot[0] == 0 or free.task_pickup_s[0] > 0
    pre = free.trace().seg_kind == SegmentKind.PREPOSITION
    assert free.trace().seg_misled[pre].all()
    locked = run(sector_lock=True)
    assert locked.robot_state[0] == RobotState.PREPOSITIONING and locked.task_robot[0] == -1


def test_rules__v0_hold_ends_when_a_round_no_longer_supports_it() -> None:
    # Sector 1 is predicted at first, then the forecast drops it: with hold_s=None (the paper's
    # first version) the robot is released at the next round and its 10 m are misguided.
    sim = corridor_sim([500.0], [2], [3])

    class Fading(FrameForecaster):
        def predict(self, history):
            self.mean = np.asarray(spread([0.0, 1.0 if self.calls == 0 else 0.0]))
            return super().predict(history)

    policy = HybridKMAllocator(Fading(spread([0.0, 1.0])), hold_s=None)
    policy.reset(sim.warehouse, 1)
    decisions = step_with(sim, policy, 7)  # 35 s: round 2 started at 30 s
    kinds = [k for a in decisions for k in a.kind.tolist()]
    assert kinds == [AssignKind.NODE, AssignKind.RELEASE]
    trace = sim.trace()
    pre = trace.seg_kind == SegmentKind.PREPOSITION
    assert trace.seg_distance_m[pre].sum() == pytest.approx(10.0)
    assert trace.seg_misled[pre].all()
    # With its own hold length, the robot keeps waiting in sector 1 after the forecast drops.
    sim = corridor_sim([500.0], [2], [3])
    policy = HybridKMAllocator(Fading(spread([0.0, 1.0])), hold_s=300.0)
    policy.reset(sim.warehouse, 1)
    step_with(sim, policy, 7)
    assert sim.robot_state[0] == RobotState.PREPOSITIONING


def test_rules__robot_heading_to_a_task_switches_only_for_a_clearly_cheaper_one() -> None:
    # Robot at node 0 heads to task 0 (node 4, 40 m). At 5 s a task at node 2 is open, 10 m from
    # where the robot stands next (node 1) against 30 m to its own: clearly cheaper.
    sim = corridor_sim([0.0, 4.0], [4, 2], [0])
    policy = allocators.make("null-km", hysteresis=0.05)
    policy.reset(sim.warehouse, 1)
    first = policy(sim.view())
    assert first.target.tolist() == [0]
    sim.step(first)
    second = policy(sim.view())
    assert second.kind.tolist() == [AssignKind.TASK] and second.target.tolist() == [1]
    # With a hysteresis larger than the saving (20 m of 20 m scale: 1.0 normalised), it stays.
    sim2 = corridor_sim([0.0, 4.0], [4, 2], [0])
    sticky = allocators.make("null-km", hysteresis=2.0)
    sticky.reset(sim2.warehouse, 1)
    sim2.step(sticky(sim2.view()))
    assert len(sticky(sim2.view())) == 0
    # Without rematch, a robot heading to a task is re-matched only at a new round.
    sim3 = corridor_sim([0.0, 4.0], [4, 2], [0])
    between = allocators.make("null-km", rematch=False)
    between.reset(sim3.warehouse, 1)
    sim3.step(between(sim3.view()))
    assert len(between(sim3.view())) == 0


SMALL = Warehouse.from_preset("small")


def small_sim(seed: int = 0, tasks: int = 120, robots: int = 8) -> Simulator:
    config = ScenarioConfig(robots=robots, tasks=tasks, arrival_window_s=1200.0)
    return build_scenario(SMALL, config, seed=seed).simulator()


def test_null_km__never_prepositions() -> None:
    result = small_sim().run(allocators.make("null-km"))
    assert result.metrics.tasks_delivered == 120
    assert (result.trace.seg_kind != SegmentKind.PREPOSITION).all()
    assert result.metrics.mtr == 0.0 and result.metrics.prepositioning_share == 0.0


def test_null_km__is_hybrid_km_with_a_zero_forecast_bit_for_bit() -> None:
    null = small_sim().run(allocators.make("null-km")).trace
    zero = small_sim().run(HybridKMAllocator(FrameForecaster(np.zeros((6, 10))))).trace
    np.testing.assert_array_equal(null.task_pickup_s, zero.task_pickup_s)
    np.testing.assert_array_equal(null.seg_distance_m, zero.seg_distance_m)


def periodic_scenario(warehouse: Warehouse):
    """Waves of tasks every 5 minutes in one sector, with idle time between them."""
    config = ScenarioConfig(robots=6, tasks=240, arrival_window_s=3600.0)
    base = build_scenario(warehouse, config, seed=0)
    rng = np.random.default_rng(0)
    waves = np.repeat(np.arange(12) * 300.0, 20) + rng.uniform(0, 20, 240)
    order = np.argsort(waves)
    sector = np.full(240, 2)
    nodes = warehouse.roadmap.sector_nodes(2)
    pickup = rng.choice(nodes, 240)
    station = warehouse.roadmap.station_nodes[0]
    tasks = TaskSet(waves[order], pickup, np.full(240, station), sector, frame_s=30.0)
    return Simulator(warehouse, tasks, base.robot_start)


def test_oracle_km__acts_ahead_of_the_waves_of_a_periodic_flow() -> None:
    null = periodic_scenario(SMALL).run(allocators.make("null-km")).metrics
    oracle = periodic_scenario(SMALL).run(allocators.make("oracle-km")).metrics
    clairvoyant = periodic_scenario(SMALL).run(allocators.make("clairvoyant-km")).metrics
    assert oracle.tasks_delivered == null.tasks_delivered == clairvoyant.tasks_delivered == 240
    assert oracle.mpt_min < 0.9 * null.mpt_min  # acting ahead pays on a periodic flow
    assert clairvoyant.mpt_min < oracle.mpt_min  # node-level foresight bounds sector-level
    assert 0.0 <= oracle.mtr < 0.05  # the oracle is never misled far


@settings(max_examples=15, deadline=None)
@given(
    st.lists(st.floats(0.0, 6.0), min_size=6, max_size=6),
    st.floats(0.0, 2.0),
    st.integers(0, 3),
    st.sampled_from(["anchors", "centre"]),
)
def test_hybrid_km__never_gives_a_task_to_two_robots(
    expected: list[float], std: float, seed: int, placement: str
) -> None:
    sim = small_sim(seed=seed, tasks=60)
    policy = HybridKMAllocator(
        FrameForecaster(spread(expected), std=std), placement=placement, slack_weight=0.0
    )
    policy.reset(SMALL, 8)
    for _ in range(80):
        a = policy(sim.view())  # the simulator rejects a task given twice, or a bad node
        tasks = a.target[a.kind == AssignKind.TASK]
        assert tasks.size == np.unique(tasks).size
        sim.step(a)
        held = sim.robot_task[sim.robot_task >= 0]
        assert held.size == np.unique(held).size
    assert np.isfinite(sim.task_delivered_s).sum() == sim.delivered


class BothForms(HybridKMAllocator):
    """Hybrid-KM that solves every round in both forms and keeps the two optimal costs."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.totals: list[tuple[float, float]] = []

    def cost_matrix(self, view, robots, slots):
        cost, real_tasks = super().cost_matrix(view, robots, slots)
        pairs = [match_or_stay(cost, real_tasks.size, limit) for limit in (10**9, 0)]
        self.totals.append(tuple(float(cost[r, c].sum()) for r, c in pairs))
        return cost, real_tasks


def test_hybrid_km__reduced_matching_has_the_exact_optimal_cost_on_every_round() -> None:
    # Real rounds (ties from robots on one station node, forbidden pairs, slots, loaded robots
    # planned from their drop-off): the reduced form's optimum costs what the exact one does.
    policy = BothForms(FrameForecaster(spread([3.0, 1.0, 0.0, 2.0, 4.0, 0.5])))
    result = small_sim(robots=12, tasks=150).run(policy)
    assert result.metrics.tasks_delivered == 150
    assert len(policy.totals) > 50
    exact, reduced = np.array(policy.totals).T
    np.testing.assert_allclose(reduced, exact, rtol=0, atol=1e-9)


@pytest.mark.parametrize("policy", ["hybrid-km", "null-km", "oracle-km"])
def test_hybrid_km__reduced_matching_drives_a_whole_episode(policy: str) -> None:
    # The reduced form end to end (exact_ties_up_to=0: every round), through __call__ and
    # _to_assignment: every task delivered, none given to two robots at once.
    kwargs = {"forecaster": FrameForecaster(spread([3.0, 1.0, 0.0, 2.0, 4.0, 0.5]))}
    allocator = allocators.make(
        policy, exact_ties_up_to=0, **(kwargs if policy == "hybrid-km" else {})
    )
    sim = small_sim(robots=12, tasks=150)
    allocator.reset(SMALL, 12)
    steps = 0
    while not sim.done and steps < 20_000:
        assignment = allocator(sim.view())
        tasks = assignment.target[assignment.kind == AssignKind.TASK]
        assert tasks.size == np.unique(tasks).size
        sim.step(assignment)
        held = sim.robot_task[sim.robot_task >= 0]
        assert held.size == np.unique(held).size
        steps += 1
    assert sim.delivered == 150


def former_slot_block(policy, view, robots, slots) -> tuple[np.ndarray, int]:
    """The slot costs as Hybrid-KM computed them before the saving reach (every pair), kept
    verbatim: the pruned computation must give this matrix bit for bit. Also the number of pairs
    at or beyond the reach (those the pruned computation skips)."""
    cfg = policy.config
    scale, speed = policy._scale, view.speed_mps
    node, ready = view.robot_positions(robots)
    delay_m = np.maximum(0.0, ready - view.now_s) * speed
    eta = view.recent_completion(cfg.completion_window_s)
    sector = view.robot_sector[robots]
    holding = (view.robot_state[robots] == RobotState.PREPOSITIONING) & (sector >= 0)
    uniq, where = np.unique(slots.node, return_inverse=True)
    d_slot = (view.warehouse.distances.matrix(node, uniq) + delay_m[:, None])[:, where]
    u, confidence = policy.slot_terms(slots)
    block = cfg.alpha * u[None, :] + cfg.sigma * eta[slots.sector][None, :]
    arrival = d_slot / speed
    arrival += view.now_s
    saving = expected_saving(
        d_slot,
        arrival,
        slots.due_s,
        policy._station_m[slots.sector],
        slots.residual_m,
        confidence,
        speed,
        cfg.misguide_weight,
        cfg.slack_weight,
    )
    extra = np.subtract(d_slot, policy._station_m[slots.sector][None, :], out=arrival)
    extra *= cfg.travel_weight
    saving -= extra
    gain = np.multiply(saving, cfg.beta, out=extra)
    gain /= scale
    block = np.subtract(block, gain, out=gain)
    block[~(saving > 0)] = BIG
    reach = policy._reach(view, d_slot, slots, policy._station_m[slots.sector], confidence)
    beyond = int(np.count_nonzero(d_slot >= reach))
    if holding.any():
        rows = np.flatnonzero(holding)
        same = slots.sector[None, :] == sector[rows][:, None]
        switch = cfg.leave_weight * cfg.beta * view.robot_pending_m[robots][rows] / scale
        block[rows] += np.where(same, 0.0, switch[:, None])
        here = same & (slots.node[None, :] == view.robot_target_node[robots][rows][:, None])
        block[rows] -= np.where(here, cfg.hysteresis, 0.0)
    return block, beyond


def compared_with_former(base: type) -> type:
    """``base`` checking every round's slot costs against :func:`former_slot_block`."""

    class Compared(base):  # type: ignore[misc, valid-type]
        def cost_matrix(self, view, robots, slots):
            cost, real_tasks = super().cost_matrix(view, robots, slots)
            if len(slots):
                former, beyond = former_slot_block(self, view, robots, slots)
                np.testing.assert_array_equal(cost[:, real_tasks.size :], former)
                self.compared += 1
                self.pruned += beyond
            return cost, real_tasks

    Compared.compared = Compared.pruned = 0
    return Compared


@pytest.mark.parametrize("kind", ["hybrid-km", "clairvoyant-km"])
def test_hybrid_km__slot_costs_beyond_the_reach_are_forbidden_bit_for_bit(kind: str) -> None:
    # Uncertain forecasts (q below 1) and the true future (q = 1, clairvoyant-km); held robots,
    # loaded robots planned from their drop-off: the slot costs are the former ones, exactly.
    if kind == "hybrid-km":
        forecaster = FrameForecaster(spread([3.0, 1.0, 0.0, 2.0, 4.0, 0.5]), std=0.4)
        policy = compared_with_former(HybridKMAllocator)(forecaster)
    else:
        policy = compared_with_former(ClairvoyantKMAllocator)(lookahead_s=300.0)
    result = small_sim(robots=12, tasks=150).run(policy)
    assert result.metrics.tasks_delivered == 150
    assert policy.compared > 50
    assert policy.pruned > 0
