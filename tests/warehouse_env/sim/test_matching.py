"""match_or_stay: the stay-column form and the reduced form find the same optimal cost."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from warehouse_env.sim.matching import BIG, _real_task_split, match_or_stay

EXACT, REDUCED = 10**9, 0  # exact_ties_up_to: always the stay-column form / always reduced


def brute_force_optimum(cost: np.ndarray) -> float:
    """The least total cost over every partial matching (a row may stay at cost 0)."""
    n_rows, n_cols = cost.shape
    best = 0.0
    options = [[-1, *range(n_cols)]] * n_rows
    for choice in itertools.product(*options):
        taken = [c for c in choice if c >= 0]
        if len(taken) != len(set(taken)):
            continue
        total = sum(cost[r, c] for r, c in enumerate(choice) if c >= 0)
        best = min(best, total)
    return best


def total(cost: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> float:
    return float(cost[rows, cols].sum())


def test_match_or_stay__by_hand() -> None:
    # Robot 0 may take task 0 (-3) or task 1 (-1); robot 1 only task 0 (-5); robot 2 has
    # nothing worth doing (a positive cost) and stays. Best: robot 1 -> 0, robot 0 -> 1: -6.
    cost = np.array([[-3.0, -1.0], [-5.0, BIG], [2.0, 4.0]])
    for limit in (EXACT, REDUCED):
        rows, cols = match_or_stay(cost, n_real=2, exact_ties_up_to=limit)
        assert rows.tolist() == [0, 1] and cols.tolist() == [1, 0]


def test_match_or_stay__by_hand_when_the_real_tasks_split_off() -> None:
    # Two free robots, three real tasks (each about -10) and a slot; a loaded robot may only
    # take the slot. Free robots take real tasks whatever the slot offers: robot 0 -> task 1
    # and robot 1 -> task 0 (-10 - 10 = -20 against -19.5 the other way); the slot goes to the
    # loaded robot. Total -20.7.
    cost = np.array(
        [
            [-9.5, -10.0, -9.0, -0.9],
            [-10.0, -9.8, -9.9, -0.5],
            [BIG, BIG, BIG, -0.7],
        ]
    )
    assert _real_task_split(cost, 3) is not None
    for limit in (EXACT, REDUCED):
        rows, cols = match_or_stay(cost, n_real=3, exact_ties_up_to=limit)
        assert rows.tolist() == [0, 1, 2] and cols.tolist() == [1, 0, 3]
        assert total(cost, rows, cols) == pytest.approx(-20.7)


def test_match_or_stay__forbidden_pairs_and_staying_rows_are_left_out() -> None:
    cost = np.array([[BIG, BIG], [BIG, -1.0]])
    for limit in (EXACT, REDUCED):
        rows, cols = match_or_stay(cost, exact_ties_up_to=limit)
        assert rows.tolist() == [1] and cols.tolist() == [1]
    empty_rows, empty_cols = match_or_stay(np.full((3, 2), 5.0), exact_ties_up_to=REDUCED)
    assert empty_rows.size == 0 and empty_cols.size == 0


def test_match_or_stay__reduced_form_with_more_robots_than_columns() -> None:
    # Four robots, two slots (no real task): the reduced form solves it with the columns matched
    # (no stay columns padded in). Robots 1 and 2 tie for slot 0 at -2; robot 3 is best for
    # slot 1 (-4); robot 0 only likes slot 1. Optimum -6; robot 0 and one of 1, 2 stay.
    cost = np.array([[BIG, -1.0], [-2.0, -0.5], [-2.0, 0.5], [3.0, -4.0]])
    for limit in (EXACT, REDUCED):
        rows, cols = match_or_stay(cost, exact_ties_up_to=limit)
        assert total(cost, rows, cols) == -6.0
        assert cols[rows == 3].tolist() == [1] and rows.size == 2 and 0 not in rows


@settings(max_examples=120, deadline=None, derandomize=True)
@given(
    st.integers(1, 4),
    st.integers(1, 4),
    st.integers(0, 4),
    st.integers(0, 2**31 - 1),
)
def test_match_or_stay__both_forms_reach_the_brute_force_optimum(
    n_rows: int, n_cols: int, n_real: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    # Small integers: many ties (robots on one node) and exact sums.
    cost = rng.integers(-6, 4, size=(n_rows, n_cols)).astype(float)
    cost[rng.random(cost.shape) < 0.25] = BIG
    n_real = min(n_real, n_cols)
    best = brute_force_optimum(cost)
    for limit in (EXACT, REDUCED):
        rows, cols = match_or_stay(cost, n_real=n_real, exact_ties_up_to=limit)
        assert len(set(cols.tolist())) == cols.size and len(set(rows.tolist())) == rows.size
        assert (cost[rows, cols] < BIG / 2).all()
        assert total(cost, rows, cols) == best
        assert (np.diff(rows) > 0).all()


def hybrid_like_round(rng: np.random.Generator, free: int, loaded: int, real: int, slots: int):
    """A round shaped like Hybrid-KM's at scale: free robots may take every real task (about
    -10, a bonus) or a slot (-1..0); loaded robots only some slots; ties from shared nodes."""
    cost = np.full((free + loaded, real + slots), BIG)
    cost[:free, :real] = -10 + rng.integers(0, 40, size=(free, real)) / 20
    shape = (free + loaded, slots)
    cost[:, real:] = np.where(rng.random(shape) < 0.4, -rng.integers(0, 10, shape) / 10, BIG)
    return cost[rng.permutation(free + loaded)]


@pytest.mark.parametrize(
    ("free", "loaded", "real", "slots", "splits"),
    [(60, 140, 90, 70, True), (150, 100, 80, 90, False)],
)
def test_match_or_stay__reduced_form_has_the_optimal_cost_at_scale(
    free: int, loaded: int, real: int, slots: int, splits: bool
) -> None:
    rng = np.random.default_rng(free)
    cost = hybrid_like_round(rng, free, loaded, real, slots)
    assert (_real_task_split(cost, real) is not None) == splits
    exact = match_or_stay(cost, n_real=real, exact_ties_up_to=EXACT)
    reduced = match_or_stay(cost, n_real=real, exact_ties_up_to=REDUCED)
    assert total(cost, *reduced) == pytest.approx(total(cost, *exact), abs=1e-9)
    rows, cols = reduced
    takers = np.flatnonzero((cost[:, :real] < BIG / 2).any(axis=1))
    if splits:  # every robot that may take a real task takes one
        assert set(rows[cols < real].tolist()) == set(takers.tolist())


def test_real_task_split__only_when_every_taker_provably_takes_a_real_task() -> None:
    base = np.array(
        [
            [-10.0, -9.0, -0.5],  # free robot: both real tasks beat the slot
            [-9.5, -10.0, BIG],  # free robot
            [BIG, BIG, -0.2],  # loaded robot: the slot only
        ]
    )
    takers, rest = _real_task_split(base, 2)
    assert takers.tolist() == [0, 1] and rest.tolist() == [2]
    assert _real_task_split(base[:, [0, 2]], 1) is None  # fewer real tasks than takers
    forbidden = base.copy()
    forbidden[0, 1] = BIG  # a taker barred from a real task (a locked sector)
    assert _real_task_split(forbidden, 2) is None
    cheap_slot = base.copy()
    cheap_slot[0, 2] = -9.5  # a slot preferred to a real task
    assert _real_task_split(cheap_slot, 2) is None
    positive = base.copy()
    positive[1, 0] = 0.5  # a real task worse than staying
    assert _real_task_split(positive, 2) is None
    assert _real_task_split(base, 0) is None


def test_real_task_matcher__reduced_form_drives_a_whole_episode() -> None:
    from warehouse_env.sim.matching import RealTaskMatcher
    from warehouse_env.sim.scenario import ScenarioConfig, build_scenario
    from warehouse_env.world.warehouse import Warehouse

    config = ScenarioConfig(robots=12, tasks=150, arrival_window_s=1200.0)
    scenario = build_scenario(Warehouse.from_preset("small"), config, seed=0)
    exact = scenario.simulator().run(RealTaskMatcher()).metrics
    reduced = scenario.simulator().run(RealTaskMatcher(exact_ties_up_to=0)).metrics
    assert exact.tasks_delivered == reduced.tasks_delivered == 150
    # Other optima among ties, the same policy: MPT 0.407 against 0.409 min.
    assert reduced.mpt_min == pytest.approx(exact.mpt_min, rel=0.1)
