"""Episodes bit for bit as recorded: speed work on the simulator, the distance tables and the
matchers must not change a result.

``golden_episodes.json`` holds, for fixed scenarios and policies, the episode's step count, every
metric (as ``float.hex``) and a SHA-256 of the whole trace. It was written before the 500-robot
speed work of issue 14 and is only rewritten on purpose, by a change that means to alter results
(say so in its commit)::

    python -m tests.allocators.test_golden_episodes --write
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import allocators
from tests.golden import exact_hex, trace_sha256
from warehouse_env.sim.scenario import Scenario, ScenarioConfig, build_scenario, preset_scenario
from warehouse_env.world.warehouse import Warehouse

GOLDEN = Path(__file__).with_name("golden_episodes.json")
HORIZON = 10
# Fields added with the traffic model (issue 27): they stay out of the fingerprint, which was
# recorded before them, and must be zero without traffic (checked in fingerprint).
TRAFFIC_TRACE_FIELDS = ("seg_blocked_s", "stuck_events")
TRAFFIC_METRICS = ("blocked_share", "stuck_events")

ALL = ("greedy", "classic-km", "null-km", "oracle-km", "clairvoyant-km")
# (case name, scenario kind, seed, the policies run on it)
CASES: tuple[tuple[str, str, int, tuple[str, ...]], ...] = (
    ("small-moderate-0", "small", 0, ALL),
    ("small-heavy-1", "small-heavy", 1, ("classic-km", "null-km")),
    ("middle-moderate-0", "middle", 0, ("greedy", "classic-km")),
    ("large-moderate-0", "large", 0, ("classic-km",)),
    ("warehouse_small-40r-500t-0", "warehouse_small", 0, ALL),
    ("warehouse_large-100r-400t-0", "warehouse_large", 0, ALL),
)


def _scenario(
    kind: str, seed: int, cache: Path | None, warehouse: Warehouse | None = None
) -> Scenario:
    if kind in ("small", "middle", "large"):
        return preset_scenario(kind, seed=seed, cache_dir=cache)
    if kind == "small-heavy":
        return preset_scenario("small", seed=seed, load="heavy", cache_dir=cache)
    robots, tasks, window = (40, 500, 3600.0) if kind == "warehouse_small" else (100, 400, 1800.0)
    warehouse = warehouse or Warehouse.from_file(kind, cache_dir=cache)
    config = ScenarioConfig(robots=robots, tasks=tasks, arrival_window_s=window)
    return build_scenario(warehouse, config, seed=seed)


def _policy(name: str, scenario: Scenario) -> Any:
    if name == "null-km":
        return allocators.make("null-km", horizon_frames=HORIZON)
    if name == "oracle-km":
        pickups = scenario.history_pickups(7.0)
        return allocators.make("oracle-km", horizon_frames=HORIZON, pickup_counts=pickups)
    if name == "clairvoyant-km":
        return allocators.make("clairvoyant-km", lookahead_s=HORIZON * scenario.config.frame_s)
    return allocators.make(name)


def fingerprint(scenario: Scenario, policy: str) -> dict[str, Any]:
    """Steps, every metric (exact) and a hash of the whole trace of one episode."""
    result = scenario.simulator().run(_policy(policy, scenario))
    assert not np.asarray(result.trace.seg_blocked_s).any() and result.trace.stuck_events == 0
    assert all(getattr(result.metrics, name) == 0 for name in TRAFFIC_METRICS)
    metrics = {
        f.name: exact_hex(getattr(result.metrics, f.name))
        for f in dataclasses.fields(result.metrics)
        if f.name not in TRAFFIC_METRICS
    }
    trace = trace_sha256(result.trace, skip=TRAFFIC_TRACE_FIELDS)
    return {"steps": result.steps, "metrics": metrics, "trace_sha256": trace}


def record(cache: Path) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for case, kind, seed, policies in CASES:
        scenario = _scenario(kind, seed, cache)
        out[case] = {policy: fingerprint(scenario, policy) for policy in policies}
    return out


@pytest.mark.parametrize("case,kind,seed,policies", CASES, ids=[c[0] for c in CASES])
def test_golden_episodes__every_policy_is_bit_for_bit_as_recorded(
    case: str,
    kind: str,
    seed: int,
    policies: tuple[str, ...],
    bundled_warehouse: Callable[[str], Warehouse],
) -> None:
    golden = json.loads(GOLDEN.read_text())[case]
    assert sorted(golden) == sorted(policies)
    # Presets use the suite's private cache (tests/conftest.py); maps the session's warehouse.
    warehouse = bundled_warehouse(kind) if kind.startswith("warehouse_") else None
    scenario = _scenario(kind, seed, None, warehouse)
    for policy in policies:
        got = fingerprint(scenario, policy)
        assert got["steps"] == golden[policy]["steps"], policy
        assert got["metrics"] == golden[policy]["metrics"], policy
        assert got["trace_sha256"] == golden[policy]["trace_sha256"], policy


if __name__ == "__main__":
    import tempfile

    parser = argparse.ArgumentParser(description="Rewrites golden_episodes.json (on purpose).")
    parser.add_argument("--write", action="store_true", help="write the file (else: print)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        recorded = record(Path(tmp))
    text = json.dumps(recorded, indent=1, sort_keys=True) + "\n"
    if args.write:
        GOLDEN.write_text(text)
    else:
        print(text)
