"""Train PPO on the residual env: how many robots to hold per sector, on top of null-km.

Read top to bottom: (1) the environment, ``warehouse_env/PreScheduleSectors-v0`` (one step per
30 s frame; the action ``MultiDiscrete([3] * λ)`` is the number of robots held per sector; real
tasks are served by null-km's matcher, so the zero action is null-km bit for bit), optionally with
a forecast in the observation; (2) stable-baselines3's PPO with a ``MultiInputPolicy`` on its
``Dict`` observation; (3) ``learn`` under a wall budget, evaluated every ``--eval-every`` steps on
held-out scenario seeds (``progress.csv``, the best model); (4) the last model saved.

    python -m benchmarks.rl.train_residual --budget-minutes 30 --out results/rl/residual_small
    python -m benchmarks.rl.train_residual --forecast oracle --out results/rl/residual_oracle
    warehouse-bench simulate --policy residual-ppo:results/rl/residual_small/best_model.zip

``--forecast historical-average`` adds that predictor's forecast (fitted on each episode's own
past, never the episode) to the observation; ``oracle`` the true future counts (privileged: the
bound of what a forecast can give). The default scenario is the preset's own (small: 30 robots,
6398 tasks, about 750 steps per episode). Outputs in ``--out``: ``progress.csv`` (columns in
:mod:`benchmarks.rl.training`), ``best_model.zip`` / ``last_model.zip`` with the env settings
beside each as ``.json``, and ``tensorboard/`` when tensorboard is installed.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from benchmarks.rl.agents import (
    FORECASTS,
    describe_env,
    make_env,
)
from benchmarks.rl.training import (
    ReturnTracker,
    add_training_args,
    agent_name_of,
    learn_and_save,
    tensorboard_dir,
)

KIND = "residual-ppo"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small", help="small, middle or large")
    parser.add_argument("--load", default="moderate", help="the preset's load")
    parser.add_argument("--tasks", type=int, help="tasks per episode (default: the preset's)")
    parser.add_argument("--window-h", type=float, help="arrival window, hours (default: load's)")
    parser.add_argument("--max-held", type=int, default=2, help="targets 0..H per sector")
    parser.add_argument("--forecast", choices=FORECASTS, default="none")
    add_training_args(parser, n_steps=1024, batch_size=64, out="results/rl/residual_small")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(args.threads)  # small networks: more threads only contend

    # 1. The environment, and the settings that rebuild it (saved beside every checkpoint).
    world: dict[str, Any] = {
        "preset": args.preset,
        "load": args.load,
        "max_held_per_sector": args.max_held,
    }
    if args.tasks is not None:
        world["tasks"] = args.tasks
    if args.window_h is not None:
        world["arrival_window_s"] = args.window_h * 3600.0
    settings: dict[str, Any] = {"kind": KIND, "name": agent_name_of(args), "env": world}
    settings["forecast"] = args.forecast
    env = make_env(settings)
    settings.update(describe_env(env))  # the fleet and map the model is tied to
    eval_env = ReturnTracker(make_env(settings))

    # 2. PPO on the Dict observation (each key flattened and concatenated by the policy).
    out = Path(args.out)
    model = PPO(
        "MultiInputPolicy",
        env,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        seed=args.seed,
        verbose=0,
        device="cpu",
        tensorboard_log=tensorboard_dir(out),
    )

    # 3-4. Train under the budget, evaluating on the held-out seeds as it goes; then the last
    # model, a final evaluation, and where everything went (benchmarks.rl.training).
    what = f"{KIND} (forecast {args.forecast}) on {args.preset}"
    report = learn_and_save(model, KIND, eval_env, settings, args, what)
    report["forecast"] = args.forecast
    return report


if __name__ == "__main__":
    main()
