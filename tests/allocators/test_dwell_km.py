"""dwell-km: null-km's matcher plus idle robots held at homes planned from history only."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import allocators
import warehouse_env  # noqa: F401  (registers the environments)
from allocators.dwell_km import DwellKMAllocator, make_dwell_hybrid
from benchmarks.runs import run_policy
from warehouse_env.sim.allocation import AllocationView, Assignment
from warehouse_env.sim.dwell_plan import CalendarForecaster
from warehouse_env.sim.scenario import ScenarioConfig, build_scenario, preset_scenario
from warehouse_env.sim.simulator import Simulator
from warehouse_env.types import RobotState, TaskSet
from warehouse_env.world.warehouse import Warehouse

SMALL = {"tasks": 300, "arrival_window_s": 900.0}
SMALL_MAP = Warehouse.from_preset("small")


class Recording:
    """Wraps a dwell-km policy and records its quota at every decision step."""

    def __init__(self, policy: DwellKMAllocator) -> None:
        self.policy, self.name = policy, policy.name
        self.quotas: list[np.ndarray] = []
        self.held: list[np.ndarray] = []
        self.by_frame: dict[int, np.ndarray] = {}

    def reset(self, warehouse, num_robots: int) -> None:  # type: ignore[no-untyped-def]
        self.policy.reset(warehouse, num_robots)

    def __call__(self, view: AllocationView) -> Assignment:
        out = self.policy(view)
        self.quotas.append(self.policy.quota.copy())
        self.by_frame.setdefault(int(view.now_s // view.frame_s), self.policy.quota.copy())
        held = (view.robot_state == int(RobotState.PREPOSITIONING)) & (view.robot_sector >= 0)
        self.held.append(np.bincount(view.robot_sector[held], minlength=self.policy.quota.size))
        return out


def test_dwell_km__constant_hold_is_the_residual_env_constant_action_bit_for_bit() -> None:
    env = gym.make("warehouse_env/PreScheduleSectors-small-v0", **SMALL)
    env.reset(options={"scenario_seed": 4})
    done, info = False, {}
    while not done:
        _, _, term, trunc, info = env.step(np.ones(6, dtype=np.int64))
        done = term or trunc
    policy = allocators.make(
        "dwell-km", rule="constant", per_sector=1, placement="uniform", max_per_sector=2
    )
    scenario = preset_scenario("small", seed=4, **SMALL)
    metrics = scenario.simulator().run(policy).metrics.to_dict()
    assert info["metrics"]["prepositioning_share"] > 0
    assert info["metrics"] == {key: metrics[key] for key in info["metrics"]}


def test_dwell_km__plan_depends_only_on_history() -> None:
    config = ScenarioConfig(robots=12, tasks=400, arrival_window_s=3 * 3600.0)
    scenario = build_scenario(SMALL_MAP, config, seed=5)
    past, pickups = scenario.history(2.0), scenario.history_pickups(2.0)
    other = build_scenario(SMALL_MAP, config, seed=6)  # other future tasks

    def plan(tasks: TaskSet) -> dict[int, np.ndarray]:
        sim = Simulator(SMALL_MAP, tasks, scenario.robot_start)
        policy = Recording(
            DwellKMAllocator(
                past=past,
                pickup_counts=pickups,
                rule="sqrt",
                fleet_share=0.5,
                calendar="hour_of_day",
            )
        )
        sim.run(policy)
        return policy.by_frame

    mine, theirs = plan(scenario.tasks), plan(other.tasks)
    frames = sorted(set(mine) & set(theirs))
    assert len(frames) > 300
    for frame in frames:
        np.testing.assert_array_equal(mine[frame], theirs[frame])
    first = mine[frames[0]]
    assert any((mine[f] != first).any() for f in frames)  # the hourly calendar moves the plan


def test_dwell_km__never_holds_more_than_its_quota_and_sums_to_it() -> None:
    scenario = preset_scenario("small", seed=7, **SMALL)
    policy = Recording(
        DwellKMAllocator(
            past=scenario.history(2.0),
            pickup_counts=scenario.history_pickups(2.0),
            rule="poisson",
            fleet_share=0.3,
        )
    )
    result = scenario.simulator().run(policy)
    assert result.metrics.tasks_delivered == 300
    for quota in policy.quotas:
        assert quota.sum() == 9  # round(0.3 * 30 robots)
    # The robots held at a step were placed by the quota of the step before (or released).
    for before, held in zip(policy.quotas[:-1], policy.held[1:], strict=True):
        assert (held <= before).all()
    assert result.metrics.prepositioning_share > 0


def test_hybrid_km_on_a_dwell_floor__with_the_calendar_forecast_is_dwell_km() -> None:
    scenario = preset_scenario("small", seed=8, **SMALL)
    past, pickups = scenario.history(2.0), scenario.history_pickups(2.0)
    settings = {"rule": "sqrt", "per_sector": 2, "calendar": "hour_of_day"}
    dwell = DwellKMAllocator(past=past, pickup_counts=pickups, **settings)
    calendar = CalendarForecaster(past, "hour_of_day", horizon=10)
    hybrid = make_dwell_hybrid(calendar, past=past, pickup_counts=pickups, **settings)
    expected = scenario.simulator().run(dwell)
    got = scenario.simulator().run(hybrid)
    assert hybrid.name == "hybrid-km"
    np.testing.assert_array_equal(expected.trace.task_pickup_s, got.trace.task_pickup_s)
    assert expected.metrics.to_dict() == got.metrics.to_dict()


def test_dwell_km__is_registered_and_runs_through_simulate() -> None:
    assert "dwell-km" in allocators.available()
    out = run_policy("small", "dwell-km", 1, tasks=200, window_h=0.25)
    assert out["policy"] == "dwell-km" and out["tasks_delivered"] == 200
    assert out["prepositioning_share"] > 0


def test_dwell_km__unknown_option_is_named() -> None:
    with pytest.raises(ValueError, match=r"unknown dwell-km option\(s\) \['per_sectr'\]"):
        allocators.make("dwell-km", per_sectr=2)


class FlipForecaster:
    """Forecasts all the flow in sector 0 on even frames and in sector 1 on odd ones."""

    name = "flip"

    def predict(self, history):  # type: ignore[no-untyped-def]
        from warehouse_env.types import Forecast

        mean = np.full((6, 10), 0.01)
        mean[history.num_frames % 2] = 5.0
        return Forecast(mean, np.zeros_like(mean), frame=history.num_frames)


def test_hybrid_km_on_a_dwell_floor__release_margin_keeps_robots_through_a_flip() -> None:
    scenario = preset_scenario("small", seed=9, **SMALL)
    metrics = {}
    for margin in (0, 1):
        policy = make_dwell_hybrid(FlipForecaster(), fleet_share=0.2, release_margin=margin)
        metrics[margin] = scenario.simulator().run(policy).metrics
    # Without a margin every flip pulls the held robots to the other sector: misguided trips
    # (measured MTR 3.2 % against 2.4 % with a margin of one robot per sector).
    assert metrics[1].mtr < 0.85 * metrics[0].mtr
    assert metrics[1].tasks_delivered == metrics[0].tasks_delivered == 300


def test_hybrid_km_on_a_dwell_floor__share_margin_spans_release_margins_0_and_1() -> None:
    scenario = preset_scenario("small", seed=9, **SMALL)
    runs = {}
    for name, options in {
        "margin 0": {"release_margin": 0},
        "share 0": {"share_margin": 0.0},
        "share 0.5": {"share_margin": 0.5},
        "margin 1": {"release_margin": 1},
    }.items():
        policy = make_dwell_hybrid(FlipForecaster(), fleet_share=0.2, **options)
        runs[name] = scenario.simulator().run(policy).metrics
    # A share margin of 0 keeps nothing above the quota: release margin 0, bit for bit.
    assert runs["share 0"].to_dict() == runs["margin 0"].to_dict()
    # 0.2 of 30 = 6 held; the flipping sector's share is its 4 homes, each other's 0.4. When
    # it flips away its share falls to 0.4: half a robot of margin keeps floor(0.9) = 0 above
    # the quota, a whole robot keeps quota + 1, so the share margin pulls more robots.
    assert runs["share 0.5"].mtr > runs["margin 1"].mtr
    assert runs["share 0.5"].tasks_delivered == 300


def test_dwell_km__release_margin_leaves_a_static_plan_unchanged() -> None:
    scenario = preset_scenario("small", seed=9, **SMALL)
    past = scenario.history(2.0)
    runs = [
        scenario.simulator().run(DwellKMAllocator(past=past, release_margin=m)).metrics.to_dict()
        for m in (0, 1)
    ]
    assert runs[0] == runs[1]


def test_hybrid_km__a_slot_config_on_the_dwell_floor_is_refused() -> None:
    from allocators.hybrid_config import HybridKMConfig

    with pytest.raises(ValueError, match="pass floor='none' with it"):
        allocators.make("hybrid-km", forecaster=FlipForecaster(), config=HybridKMConfig())
    slots = allocators.make("hybrid-km", forecaster=FlipForecaster(), config=HybridKMConfig(),
                            floor="none")  # fmt: skip
    assert type(slots).__name__ == "HybridKMAllocator"
