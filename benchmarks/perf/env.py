"""Environment steps per second with random valid actions (single env and a vector env).

``python -m benchmarks.perf.env [--presets small large] [--steps 2000] [--vector 8]``. Each robot
picks uniformly among its valid candidates (from ``action_mask``) every step; episodes are reset
when they end. Reported: median steps/s over ``--repeats`` timed runs after a warm-up, for one
env in this process and for an ``AsyncVectorEnv`` of ``--vector`` envs (steps counted per env).
A single env's rate is also given per CPU second of this process (``*_cpu``): on a shared
machine the wall-clock rate falls with the other jobs, the CPU rate much less, and it is what
a quiet machine would show for this single-threaded loop.

``python -m benchmarks.perf.env --residual [--presets small] [--steps 600]`` times the residual
env ``PreScheduleSectors`` instead, on each floor (null, dwell) and reward (wait,
vs_floor_episode): frames per second (a frame is ``frame_s / decision_interval_s`` decision
steps, 6 by default) with a uniformly random action per sector, resets included.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np

import warehouse_env  # noqa: F401  (registers the environments)


def valid_random_action(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniformly random valid candidate per robot. mask: (..., robots, candidates)."""
    weights = rng.random(mask.shape) * mask
    return np.argmax(weights, axis=-1).astype(np.int64)


def time_single(env_id: str, steps: int, seed: int) -> tuple[float, float]:
    """Steps per wall second and per CPU second of one env with random valid actions."""
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for _ in range(50):  # warm-up
        obs, *_ = env.step(valid_random_action(obs["action_mask"], rng))
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(valid_random_action(obs["action_mask"], rng))
        if term or trunc:
            obs, _ = env.reset()
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
    env.close()
    return steps / elapsed, steps / cpu


def time_vector(env_id: str, steps: int, seed: int, n: int) -> float:
    envs = gym.vector.AsyncVectorEnv([lambda: gym.make(env_id) for _ in range(n)])
    rng = np.random.default_rng(seed)
    obs, _ = envs.reset(seed=list(range(seed, seed + n)))
    for _ in range(10):
        obs, *_ = envs.step(valid_random_action(obs["action_mask"], rng))
    start = time.perf_counter()
    for _ in range(steps):
        obs, *_ = envs.step(valid_random_action(obs["action_mask"], rng))
    elapsed = time.perf_counter() - start
    envs.close()
    return n * steps / elapsed


def time_residual(preset: str, frames: int, seed: int, **settings: Any) -> tuple[float, float]:
    """Frames per wall second and per CPU second of ``PreScheduleSectors-{preset}`` with random
    actions, resets (and their cost) included, after a warm-up of 20 frames."""
    env = gym.make(f"warehouse_env/PreScheduleSectors-{preset}-v0", **settings)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    codes = env.action_space.nvec  # type: ignore[attr-defined]

    def play(n: int) -> None:
        for _ in range(n):
            _, _, term, trunc, _ = env.step(rng.integers(0, codes))
            if term or trunc:
                env.reset()

    play(20)
    start, cpu = time.perf_counter(), time.process_time()
    play(frames)
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
    env.close()
    return frames / elapsed, frames / cpu


RESIDUAL_VARIANTS = (
    {"floor": "null"},
    {"floor": "dwell"},
    {"floor": "dwell", "reward": "vs_floor_episode"},
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["small", "large"])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--vector", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--residual", action="store_true", help="time PreScheduleSectors")
    args = parser.parse_args()
    rows: list[dict[str, object]] = []
    if args.residual:
        for name in args.presets:
            for variant in RESIDUAL_VARIANTS:
                runs = [time_residual(name, args.steps, s, **variant) for s in range(args.repeats)]
                rows.append(
                    {
                        "preset": name,
                        **variant,
                        "frames_per_s": statistics.median(wall for wall, _ in runs),
                        "frames_per_s_cpu": statistics.median(cpu for _, cpu in runs),
                    }
                )
                print(json.dumps(rows[-1]), flush=True)
        return
    for name in args.presets:
        env_id = f"warehouse_env/PreSchedule-{name}-v0"
        single = [time_single(env_id, args.steps, seed) for seed in range(args.repeats)]
        vector = [
            time_vector(env_id, max(1, args.steps // args.vector), seed, args.vector)
            for seed in range(args.repeats)
        ]
        rows.append(
            {
                "preset": name,
                "single_steps_per_s": statistics.median(wall for wall, _ in single),
                "single_steps_per_s_cpu": statistics.median(cpu for _, cpu in single),
                f"vector{args.vector}_steps_per_s": statistics.median(vector),
            }
        )
        print(json.dumps(rows[-1]), flush=True)


if __name__ == "__main__":
    main()
