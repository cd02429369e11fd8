"""clairvoyant-km: node-level perfect foresight, never beyond its lookahead."""

from __future__ import annotations

import numpy as np
import pytest

import allocators
from tests.allocators.test_hybrid_km import corridor_sim
from warehouse_env.sim.allocation import AssignKind
from warehouse_env.sim.simulator import Simulator
from warehouse_env.types import RobotState


def test_clairvoyant_km__waits_at_the_pickup_node_and_takes_the_task_at_publish() -> None:
    sim = corridor_sim([100.0], [4], [0])
    result = sim.run(allocators.make("clairvoyant-km", lookahead_s=300.0))
    assert result.trace.task_pickup_s[0] == pytest.approx(100.0)  # pickup time 0
    assert result.metrics.mpt_min == 0.0
    assert result.metrics.mtr == 0.0


def test_clairvoyant_km__never_sees_a_task_earlier_than_its_lookahead(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: list[float] = []
    original = Simulator.future_tasks

    def spy(self: Simulator, horizon_s: float):
        future = original(self, horizon_s)
        seen.extend((future.publish_s - self.now_s).tolist())
        return future

    monkeypatch.setattr(Simulator, "future_tasks", spy)
    sim = corridor_sim([1000.0], [4], [0])
    policy = allocators.make("clairvoyant-km", lookahead_s=300.0)
    policy.reset(sim.warehouse, 1)
    first_move = None
    while not sim.done:
        a = policy(sim.view())
        if first_move is None and (a.kind == AssignKind.NODE).any():
            first_move = sim.now_s
        sim.step(a)
    assert seen and max(seen) <= 300.0
    assert first_move is not None and first_move >= 700.0
    assert sim.task_pickup_s[0] == pytest.approx(1000.0)


def test_clairvoyant_km__rejects_a_non_positive_lookahead() -> None:
    with pytest.raises(ValueError, match="lookahead_s > 0"):
        allocators.make("clairvoyant-km", lookahead_s=0.0)


def test_clairvoyant_km__robots_stay_idle_without_future_tasks() -> None:
    sim = corridor_sim([0.0], [2], [0, 3])
    policy = allocators.make("clairvoyant-km")
    policy.reset(sim.warehouse, 2)
    a = policy(sim.view())
    assert a.kind.tolist() == [AssignKind.TASK]
    sim.step(a)
    assert (sim.robot_state == RobotState.PREPOSITIONING).sum() == 0
    assert np.isfinite(sim.task_assign_s[0])
