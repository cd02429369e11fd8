"""dwell-km and hybrid-km episodes bit for bit as recorded, with and without traffic.

``golden_episodes.json`` (``test_golden_episodes.py``) predates ``dwell-km`` and holds no
hybrid-km or traffic case; this file pins those, the policies the holding code
(:func:`~warehouse_env.sim.holding.fill_held_targets`) and the slots drive. It was recorded on
commit fceeb8e, before the env speed work of issue 30, and is rewritten only on purpose, by a
change that means to alter results (say so in its commit)::

    python -m tests.allocators.test_golden_dwell_episodes --write
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from benchmarks.runs import prescheduling_policy
from tests.golden import exact_hex, trace_sha256
from warehouse_env.sim.scenario import preset_scenario
from warehouse_env.sim.simulator import SimConfig

GOLDEN = Path(__file__).with_name("golden_dwell_episodes.json")
SHORT = {"tasks": 300, "arrival_window_s": 1200.0}
# (case name, preset, seed, policy, predictor, options, traffic)
CASES: tuple[tuple[str, str, int, str, str | None, dict[str, Any], str], ...] = (
    ("dwell-small-0", "small", 0, "dwell-km", None, {}, "none"),
    ("dwell-margin0-small-1", "small", 1, "dwell-km", None, {"release_margin": 0}, "none"),
    ("dwell-share-middle-0", "middle", 0, "dwell-km", None, {"share_margin": 0.5}, "none"),
    ("hybrid-ha-small-0", "small", 0, "hybrid-km", "historical-average", {}, "none"),
    (
        "hybrid-ha-slots-small-1",
        "small",
        1,
        "hybrid-km",
        "historical-average",
        {"floor": "none"},
        "none",
    ),
    ("dwell-small-pibt-0", "small", 0, "dwell-km", None, {}, "pibt"),
)


def fingerprint(
    preset: str, seed: int, policy: str, predictor: str | None, options: dict, traffic: str
) -> dict[str, Any]:
    """Steps, every metric (exact) and a hash of the whole trace of one episode."""
    scenario = preset_scenario(preset, seed=seed, **SHORT)
    allocator, _ = prescheduling_policy(
        policy, scenario, predictor, 10, 7.0, 1, False, dict(options)
    )
    result = scenario.simulator(SimConfig(traffic=traffic)).run(allocator)
    metrics = {
        f.name: exact_hex(getattr(result.metrics, f.name))
        for f in dataclasses.fields(result.metrics)
    }
    return {"steps": result.steps, "metrics": metrics, "trace_sha256": trace_sha256(result.trace)}


@pytest.mark.parametrize(
    "case,preset,seed,policy,predictor,options,traffic", CASES, ids=[c[0] for c in CASES]
)
def test_golden_dwell_episodes__bit_for_bit_as_recorded(
    case: str,
    preset: str,
    seed: int,
    policy: str,
    predictor: str | None,
    options: dict,
    traffic: str,
) -> None:
    golden = json.loads(GOLDEN.read_text())[case]
    got = fingerprint(preset, seed, policy, predictor, options, traffic)
    assert got["steps"] == golden["steps"]
    assert got["metrics"] == golden["metrics"]
    assert got["trace_sha256"] == golden["trace_sha256"]


def test_golden_dwell_episodes__the_cases_hold_robots_and_the_traffic_case_blocks() -> None:
    """The cases exercise what they pin: robots held (pre-positioning time), and robots that
    wait for each other under traffic."""
    golden = json.loads(GOLDEN.read_text())
    for case, *_ in CASES:
        assert float.fromhex(golden[case]["metrics"]["prepositioning_share"]) > 0, case
    assert float.fromhex(golden["dwell-small-pibt-0"]["metrics"]["blocked_share"]) > 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description="Rewrites golden_dwell_episodes.json (on purpose)."
    )
    parser.add_argument("--write", action="store_true", help="write the file (else: print)")
    args = parser.parse_args()
    recorded = {case: fingerprint(*rest) for case, *rest in CASES}
    text = json.dumps(recorded, indent=1, sort_keys=True) + "\n"
    if args.write:
        GOLDEN.write_text(text)
    else:
        print(text)
