"""Train a stable-baselines3 PPO agent on the pre-scheduling environment (a small example).

Read top to bottom: make the environment, train PPO with a ``MultiInputPolicy`` on its ``Dict``
observation for a small budget, save the model with the environment settings beside it, then
evaluate it on a held-out scenario against classic-km.

    python -m benchmarks.rl.train_ppo --timesteps 20000 --out results/ppo/ppo_small
    warehouse-bench simulate --policy ppo:results/ppo/ppo_small.zip --tasks 300 --window-h 0.25

The default episode is short (300 tasks over 15 minutes) so that a CPU budget of tens of
thousands of steps sees many episodes; do not expect it to beat the heuristics at this budget.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import cast

import gymnasium as gym
import numpy as np

import allocators
import warehouse_env  # noqa: F401  (registers the environments)
from benchmarks.rl.ppo import env_settings_path, run_env_episode
from warehouse_env.envs import PreScheduleEnv


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small")
    parser.add_argument("--tasks", type=int, default=300)
    parser.add_argument("--window-h", type=float, default=0.25)
    parser.add_argument("--max-open-tasks", type=int, default=64)
    parser.add_argument("--timesteps", type=int, default=20_000)
    parser.add_argument("--n-steps", type=int, default=512, help="PPO rollout length")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-seed", type=int, default=10_000, help="held-out scenario seed")
    parser.add_argument("--eval-max-steps", type=int, help="cut the evaluation episodes here")
    parser.add_argument("--out", default="results/ppo/ppo_small")
    args = parser.parse_args(argv)

    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    # 1. The environment: short episodes of the chosen preset, truncated by TimeLimit.
    settings = {
        "preset": args.preset,
        "tasks": args.tasks,
        "arrival_window_s": args.window_h * 3600.0,
        "max_open_tasks": args.max_open_tasks,
    }
    env = gym.make("warehouse_env/PreSchedule-v0", **settings)

    # 2. PPO on the Dict observation (each key flattened and concatenated by the policy).
    model = PPO(
        "MultiInputPolicy",
        env,
        n_steps=args.n_steps,
        batch_size=128,
        seed=args.seed,
        verbose=0,
        device="cpu",
    )
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-<date> folder in /tmp
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, progress_bar=False)
    train_s = time.perf_counter() - start

    # 3. Save the model and the settings the env needs to rebuild the same spaces.
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(out))
    env_settings_path(f"{out}.zip").write_text(json.dumps(settings, indent=2))

    # 4. Evaluate on a held-out scenario, next to classic-km on the same scenario.
    eval_env = PreScheduleEnv(**settings)
    ppo = run_env_episode(
        eval_env,
        lambda obs: model.predict(obs, deterministic=True)[0],
        args.eval_seed,
        max_steps=args.eval_max_steps,
    )
    classic = cast(Callable[[dict[str, np.ndarray]], np.ndarray], allocators.make("classic-km"))
    km = run_env_episode(eval_env, classic, args.eval_seed, max_steps=args.eval_max_steps)
    report = {
        "timesteps": args.timesteps,
        "train_s": train_s,
        "model": f"{out}.zip",
        "ppo": {k: ppo[k] for k in ("err", "mpt_min", "tasks_delivered", "truncated")},
        "classic-km": {k: km[k] for k in ("err", "mpt_min", "tasks_delivered", "truncated")},
    }
    print(json.dumps(report, indent=2, default=lambda v: float(np.asarray(v))))
    return report


if __name__ == "__main__":
    main()
