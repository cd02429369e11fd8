"""The environments bit for bit as recorded: speed work on the envs (issue 30) must change no
observation, reward or metric.

``env_golden.json`` holds, for fixed scenarios, floors and seeded random actions, a SHA-256 of
every observation (each key, in order), reward and ``terminated``/``truncated`` flag of the first
steps, and the episode's metrics when it ends within them. Rewrite it only on purpose, by a
change that means to alter what an env shows (say so in its commit)::

    python -m tests.warehouse_env.envs.test_env_golden --write
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import warehouse_env  # noqa: F401  (registers the ids)
from tests.golden import exact_hex

GOLDEN = Path(__file__).with_name("env_golden.json")
SMALL = {"tasks": 300, "arrival_window_s": 900.0}
# (case name, env id, make kwargs, steps)
CASES: tuple[tuple[str, str, dict[str, Any], int], ...] = (
    ("sectors-null-wait", "warehouse_env/PreScheduleSectors-small-v0", {}, 80),
    ("sectors-dwell-wait", "warehouse_env/PreScheduleSectors-small-v0", {"floor": "dwell"}, 80),
    (
        "sectors-dwell-vs-floor",
        "warehouse_env/PreScheduleSectors-small-v0",
        {"floor": "dwell", "reward": "vs_floor_episode"},
        60,
    ),
    # A short scenario, so that the episode ends inside the steps and its metrics are compared.
    (
        "sectors-dwell-ends",
        "warehouse_env/PreScheduleSectors-small-v0",
        {"floor": "dwell", **SMALL},
        400,
    ),
    ("robots-small", "warehouse_env/PreSchedule-small-v0", {}, 300),
    ("robots-large", "warehouse_env/PreSchedule-large-v0", {}, 200),
)


def _action(env: gym.Env, obs: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
    """A seeded random valid action: a code per sector, or a valid candidate per robot."""
    if "action_mask" in obs:
        weights = rng.random(obs["action_mask"].shape) * obs["action_mask"]
        return np.argmax(weights, axis=-1).astype(np.int64)
    return rng.integers(0, env.action_space.nvec)  # type: ignore[attr-defined]


def _update(digest: Any, obs: dict[str, np.ndarray]) -> None:
    for key in obs:
        digest.update(key.encode())
        digest.update(np.ascontiguousarray(obs[key]).tobytes())


def fingerprint(env_id: str, kwargs: dict[str, Any], steps: int) -> dict[str, Any]:
    """A hash of what the env shows over ``steps`` seeded random steps, and its end metrics."""
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(7)
    obs, _ = env.reset(seed=3)
    digest = hashlib.sha256()
    _update(digest, obs)
    metrics: dict[str, Any] | None = None
    played = 0
    for played in range(1, steps + 1):  # noqa: B007  (played is reported)
        obs, reward, term, trunc, info = env.step(_action(env, obs, rng))
        _update(digest, obs)
        digest.update(float(reward).hex().encode() + bytes([term, trunc]))
        if term or trunc:
            metrics = {k: exact_hex(v) for k, v in sorted(info["metrics"].items())}
            break
    env.close()
    return {"steps": played, "sha256": digest.hexdigest(), "metrics": metrics}


@pytest.mark.parametrize("case,env_id,kwargs,steps", CASES, ids=[c[0] for c in CASES])
def test_env_golden__observations_rewards_and_metrics_are_bit_for_bit_as_recorded(
    case: str, env_id: str, kwargs: dict[str, Any], steps: int
) -> None:
    golden = json.loads(GOLDEN.read_text())[case]
    assert fingerprint(env_id, kwargs, steps) == golden


def test_env_golden__an_episode_case_ends_inside_its_steps() -> None:
    """The ``-ends`` case compares end metrics, so it must reach the episode's end."""
    golden = json.loads(GOLDEN.read_text())
    assert golden["sectors-dwell-ends"]["metrics"] is not None
    assert golden["sectors-dwell-ends"]["steps"] < 400


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="Rewrites env_golden.json (on purpose).")
    parser.add_argument("--write", action="store_true", help="write the file (else: print)")
    args = parser.parse_args()
    recorded = {case: fingerprint(env_id, kw, n) for case, env_id, kw, n in CASES}
    text = json.dumps(recorded, indent=1, sort_keys=True) + "\n"
    if args.write:
        GOLDEN.write_text(text)
    else:
        print(text)
