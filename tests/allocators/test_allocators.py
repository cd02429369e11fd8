"""greedy and classic-km: the registry, hand examples, and Hungarian against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import allocators
from warehouse_env.sim.allocation import Assignment
from warehouse_env.sim.simulator import Simulator
from warehouse_env.types import TaskSet
from warehouse_env.world.warehouse import Warehouse


def test_registry__lists_and_makes_the_builtin_policies() -> None:
    assert {"greedy", "classic-km"} <= set(allocators.available())
    assert allocators.make("greedy").name == "greedy"
    assert allocators.make("classic-km").name == "classic-km"


def test_registry__unknown_name_lists_the_known_ones() -> None:
    with pytest.raises(ValueError, match=r"available: .*classic-km"):
        allocators.make("no-such-policy")


@pytest.mark.parametrize("name", ["greedy", "classic-km", "null-km", "oracle-km", "clairvoyant-km"])
def test_registry__an_option_the_policy_does_not_take_is_a_value_error_naming_it(name: str) -> None:
    """``simulate --option foo=1`` ended in a TypeError traceback; the CLI reports ValueErrors."""
    with pytest.raises(ValueError, match=rf"^{name}: invalid options \['foo'\]: "):
        allocators.make(name, foo=1)


def test_registry__refuses_a_second_policy_under_a_taken_name() -> None:
    with pytest.raises(ValueError, match="already registered"):
        allocators.register("greedy", lambda: None)  # type: ignore[arg-type,return-value]


def corridor_tasks(publish: list[float], pickup: list[int]) -> TaskSet:
    return TaskSet(
        publish_s=np.array(publish),
        pickup=np.array(pickup),
        dropoff=np.zeros(len(pickup), dtype=np.int64),
        sector=np.array([0 if p == 2 else 1 for p in pickup]),
    )


def test_greedy__oldest_task_takes_its_nearest_idle_robot(corridor: Warehouse) -> None:
    # Task 0 (older) at node 4, task 1 at node 2. Robots at nodes 3 and 1.
    # Greedy: task 0 takes robot 0 (at node 3, 10 m), task 1 takes robot 1 (node 1, 10 m).
    sim = Simulator(corridor, corridor_tasks([0.0, 0.0], [4, 2]), np.array([3, 1]))
    policy = allocators.make("greedy")
    policy.reset(corridor, 2)
    a = policy(sim.view())
    assert dict(zip(a.target.tolist(), a.robot.tolist(), strict=False)) == {0: 0, 1: 1}
    # With one robot at node 2 and one at node 4, the older task 0 (node 4) takes the robot on it.
    sim = Simulator(corridor, corridor_tasks([0.0, 0.0], [4, 2]), np.array([0, 4]))
    a = policy(sim.view())
    assert dict(zip(a.target.tolist(), a.robot.tolist(), strict=False)) == {0: 1, 1: 0}


def test_greedy__first_come_first_served_when_robots_are_short(corridor: Warehouse) -> None:
    # One idle robot at node 3; the older task (node 2) gets it even though task 1 is nearer.
    sim = Simulator(corridor, corridor_tasks([0.0, 0.0], [2, 4]), np.array([3]))
    a = allocators.make("greedy")(sim.view())
    assert a.robot.tolist() == [0] and a.target.tolist() == [0]


def test_classic_km__picks_the_minimum_total_distance(corridor: Warehouse) -> None:
    # Same case: classic-km sends the one robot to the nearest task... both are 10 m away; with
    # the robot at node 4, it takes task 1 (node 4, 0 m) rather than the older task 0 (20 m).
    sim = Simulator(corridor, corridor_tasks([0.0, 0.0], [2, 4]), np.array([4]))
    a = allocators.make("classic-km")(sim.view())
    assert a.robot.tolist() == [0] and a.target.tolist() == [1]


@pytest.fixture(scope="module")
def small_warehouse() -> Warehouse:
    return Warehouse.from_preset("small")


@pytest.mark.parametrize("seed", range(12))
def test_classic_km__equals_brute_force_on_small_random_instances(
    small_warehouse: Warehouse, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    robots = int(rng.integers(1, 5))
    tasks = int(rng.integers(1, 6))
    storage = small_warehouse.roadmap.storage_nodes
    pickup = rng.choice(storage, tasks, replace=False)
    start = rng.choice(np.flatnonzero(small_warehouse.roadmap.core_mask), robots, replace=False)
    task_set = TaskSet(
        publish_s=np.zeros(tasks),
        pickup=pickup,
        dropoff=np.full(tasks, small_warehouse.roadmap.station_nodes[0]),
        sector=small_warehouse.roadmap.sector[pickup],
    )
    sim = Simulator(small_warehouse, task_set, start)
    a = allocators.make("classic-km")(sim.view())
    cost = small_warehouse.distances.matrix(start, pickup)  # (robots, tasks)
    chosen = cost[a.robot, a.target].sum()
    k = min(robots, tasks)
    assert len(a) == k
    best = min(
        sum(cost[r, t] for r, t in zip(rs, ts, strict=False))
        for rs in itertools.permutations(range(robots), k)
        for ts in itertools.combinations(range(tasks), k)
    )
    assert chosen == pytest.approx(best)
    assert len(set(a.target.tolist())) == k and len(set(a.robot.tolist())) == k


def test_allocators__leave_busy_robots_alone(corridor: Warehouse) -> None:
    sim = Simulator(corridor, corridor_tasks([0.0, 0.0], [2, 4]), np.array([1, 3]))
    sim.step(Assignment.tasks([0], [0]))  # robot 0 busy; task 1 waits; robot 1 idle
    for name in ("greedy", "classic-km"):
        a = allocators.make(name)(sim.view())
        assert a.robot.tolist() == [1] and a.target.tolist() == [1]


def starving_sim(corridor: Warehouse) -> Simulator:
    """One robot at the station; a far task (node 4) at 0 s and a near one (node 2) every 30 s
    for 20 minutes: the robot's 60 s round trips always find a near task waiting."""
    near = np.arange(0, 40) * 30.0
    publish = np.concatenate([[0.0], near])
    pickup = np.concatenate([[4], np.full(near.size, 2)])
    tasks = TaskSet(
        publish_s=publish,
        pickup=pickup,
        dropoff=np.zeros(publish.size, dtype=np.int64),
        sector=np.where(pickup == 2, 0, 1),
    )
    return Simulator(corridor, tasks, np.array([0]))


def test_classic_km__age_term_serves_every_task_on_an_overloaded_stream(
    corridor: Warehouse,
) -> None:
    plain = starving_sim(corridor).run(allocators.make("classic-km")).trace
    aged = starving_sim(corridor).run(allocators.make("classic-km", age_weight=0.5)).trace
    # Without the age term the far task waits for the stream to end. With it, at 60 s the
    # 30 s-old near task still wins (20 - 15 < 40 - 30 m), at 120 s the far one does
    # (40 - 60 < 20 - 30 m): picked up at 160 s.
    assert plain.task_pickup_s[0] > 1200.0
    assert aged.task_pickup_s[0] == pytest.approx(160.0)
    assert np.isfinite(aged.task_delivered_s).all() and np.isfinite(plain.task_delivered_s).all()


def test_classic_km__rematch_lets_a_moving_robot_switch_to_a_clearly_cheaper_task(
    corridor: Warehouse,
) -> None:
    # Robot 0 at node 0 heads to task 0 (node 4, 40 m); at 5 s a task at node 2 is open, 10 m
    # from where it stands next: with rematch it switches, without it keeps its task.
    def second_decision(**options) -> Assignment:
        tasks = TaskSet(
            publish_s=np.array([0.0, 4.0]),
            pickup=np.array([4, 2]),
            dropoff=np.zeros(2, dtype=np.int64),
            sector=np.array([1, 0]),
        )
        sim = Simulator(corridor, tasks, np.array([0]))
        policy = allocators.make("classic-km", **options)
        sim.step(policy(sim.view()))
        return policy(sim.view())

    switched = second_decision(rematch=True)
    assert switched.robot.tolist() == [0] and switched.target.tolist() == [1]
    assert len(second_decision()) == 0
    assert allocators.make("classic-km", rematch=True, age_weight=0.5).label == (
        "classic-km (rematch, age 0.5)"
    )
    with pytest.raises(ValueError, match="age_weight"):
        allocators.make("classic-km", age_weight=-1.0)
