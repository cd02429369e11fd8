"""Train PPO on the residual env: how many robots to hold per sector, on top of dwell-km or null-km.

Read top to bottom: (1) the environment, ``warehouse_env/PreScheduleSectors-v0`` (one step per
30 s frame), on the dwell floor by default (``--floor dwell``: the action moves dwell-km's quota
per sector by ``-H .. H``, so the zero action is dwell-km bit for bit and the agent learns
deviations from the best static plan) or on the null floor (``--floor null``: the action is the
number of robots held per sector, the zero action null-km), optionally with a forecast in the
observation; ``--envs N`` copies of it in worker processes (``SubprocVecEnv``, each seeded
``--seed + i``), so training uses every core; (2) stable-baselines3's PPO with a
``MultiInputPolicy`` on its ``Dict`` observation; (3) ``learn`` under a wall budget, evaluated
every ``--eval-every`` steps on held-out scenario seeds (``progress.csv``, the best model);
(4) the last model saved, and the CPU time spent (this process and its workers).

    python -m benchmarks.rl.train_residual --budget-minutes 30 --out results/rl/residual_small
    python -m benchmarks.rl.train_residual --forecast oracle --out results/rl/residual_oracle
    warehouse-bench simulate --policy residual-ppo:results/rl/residual_small/best_model.zip

``--forecast historical-average`` adds that predictor's forecast (fitted on each episode's own
past, never the episode) to the observation; ``oracle`` the true future counts (privileged: the
bound of what a forecast can give). The default scenario is the preset's own (small: 30 robots,
6398 tasks, about 750 steps per episode). Outputs in ``--out``: ``progress.csv`` (columns in
:mod:`benchmarks.rl.training`), ``best_model.zip`` / ``last_model.zip`` with the env settings
beside each as ``.json``, and ``tensorboard/`` when tensorboard is installed. The rollout is
``--n-steps`` steps per env (``--n-steps * --envs`` per update).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym

from benchmarks.rl.agents import (
    FORECASTS,
    describe_env,
    make_env,
)
from benchmarks.rl.training import (
    ReturnTracker,
    add_training_args,
    agent_name_of,
    cpu_minutes,
    learn_and_save,
    tensorboard_dir,
    vector_env,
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
    parser.add_argument(
        "--floor",
        choices=("dwell", "null"),
        default="dwell",
        help="what the zero action plays: dwell-km (default) or null-km",
    )
    parser.add_argument(
        "--reward",
        choices=("wait", "vs_floor_episode", "vs_floor_frame"),
        default="vs_floor_episode",
        help="minus the frame's waiting time; or the same frame's waiting time in the floor's "
        "own episode (action 0 throughout, played once at reset) minus the agent's; or that of "
        "the same frame played with action 0 from the same state (myopic)",
    )
    parser.add_argument(
        "--envs", type=int, default=2, help="environments in worker processes (1: in-process)"
    )
    parser.add_argument(
        "--floor-prior",
        type=float,
        default=2.0,
        help="added to the initial logit of action 0 in every sector, so training starts near "
        "the floor's own plan (0: a uniform start)",
    )
    add_training_args(parser, n_steps=512, batch_size=64, out="results/rl/residual_small")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    if args.envs < 1:
        raise SystemExit(f"--envs must be at least 1; got {args.envs}")
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(args.threads)  # small networks: more threads only contend

    # 1. The environment, and the settings that rebuild it (saved beside every checkpoint).
    world: dict[str, Any] = {
        "preset": args.preset,
        "load": args.load,
        "max_held_per_sector": args.max_held,
        "floor": args.floor,
    }
    if args.reward != "wait":
        world["reward"] = args.reward
    if args.tasks is not None:
        world["tasks"] = args.tasks
    if args.window_h is not None:
        world["arrival_window_s"] = args.window_h * 3600.0
    settings: dict[str, Any] = {"kind": KIND, "name": agent_name_of(args), "env": world}
    settings["forecast"] = args.forecast
    eval_env = ReturnTracker(make_env(settings))
    settings.update(describe_env(eval_env))  # the fleet and map the model is tied to
    env = vector_env(settings, args.envs, args.seed)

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

    # The residual start: the zero action (the floor's plan) is the most likely one at first,
    # and what the deterministic policy plays before any update.
    if args.floor_prior:
        with torch.no_grad():
            space = eval_env.action_space
            assert isinstance(space, gym.spaces.MultiDiscrete)  # one code per sector
            head = model.policy.action_net
            assert isinstance(head, torch.nn.Linear)  # logits of every sector's codes
            head.bias.view(len(space.nvec), int(space.nvec[0]))[:, 0] += args.floor_prior

    # 3-4. Train under the budget, evaluating on the held-out seeds as it goes; then the last
    # model, a final evaluation, and where everything went (benchmarks.rl.training).
    what = f"{KIND} ({args.floor} floor, forecast {args.forecast}) on {args.preset}"
    try:
        report = learn_and_save(model, KIND, eval_env, settings, args, what)
    finally:
        env.close()  # joins the workers, so their CPU time is counted below
    report.update(forecast=args.forecast, floor=args.floor, envs=args.envs, reward=args.reward)
    report["cpu_minutes"] = cpu_minutes()
    print(f"CPU time: {report['cpu_minutes']:.1f} min (this process and its workers)")
    return report


if __name__ == "__main__":
    main()
