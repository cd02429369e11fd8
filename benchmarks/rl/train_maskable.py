"""Train sb3-contrib's MaskablePPO on the per-robot env, invalid candidates masked out.

Read top to bottom: (1) the environment, ``warehouse_env/PreSchedule-v0`` (every 5 s each robot
picks a candidate: keep its plan, an open task, a sector centre or a node candidate), on a short
scenario by default (300 tasks over 15 minutes, as ``train_ppo.py``), wrapped so that
``action_masks()`` returns the observation's ``action_mask`` (R, 1+K+λ+λ·C) flattened robot by
robot, the layout MaskablePPO expects for a ``MultiDiscrete([1+K+λ+λ·C] * R)`` action;
(2) MaskablePPO with a ``MultiInputPolicy``; (3) ``learn`` under a wall budget, evaluated every
``--eval-every`` steps on held-out scenario seeds, masked and deterministic (``progress.csv``,
the best model); (4) the last model saved.

    pip install -e '.[rl]'   # sb3-contrib
    python -m benchmarks.rl.train_maskable --budget-minutes 30 --out results/rl/maskable_small
    warehouse-bench simulate --policy maskable-ppo:results/rl/maskable_small/best_model.zip \
        --tasks 300 --window-h 0.25

Outputs in ``--out``: ``progress.csv`` (columns in :mod:`benchmarks.rl.training`),
``best_model.zip`` / ``last_model.zip`` with the env settings beside each as ``.json``, and
``tensorboard/`` when tensorboard is installed. The mask removes the invalid choices (a padding
slot, a loaded robot fetching), not the bad ones: do not expect it to beat the heuristics at a
CPU budget.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from benchmarks.rl.agents import describe_env, make_env
from benchmarks.rl.training import (
    ReturnTracker,
    add_training_args,
    agent_name_of,
    learn_and_save,
    tensorboard_dir,
)

KIND = "maskable-ppo"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small", help="small, middle or large")
    parser.add_argument("--robots", type=int, help="fleet size (default: the preset's)")
    parser.add_argument("--tasks", type=int, default=300, help="tasks per episode")
    parser.add_argument("--window-h", type=float, default=0.25, help="arrival window, hours")
    parser.add_argument("--max-open-tasks", type=int, default=64, help="open-task slots K")
    parser.add_argument("--node-candidates", type=int, default=2, help="C per sector")
    add_training_args(parser, n_steps=512, batch_size=128, out="results/rl/maskable_small")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    try:
        from sb3_contrib import MaskablePPO
    except ImportError as exc:
        raise SystemExit("train_maskable needs sb3-contrib: pip install -e '.[rl]'") from exc
    import torch

    torch.set_num_threads(args.threads)  # small networks: more threads only contend

    # 1. The environment (with action_masks()), and the settings that rebuild it.
    world: dict[str, Any] = {
        "preset": args.preset,
        "tasks": args.tasks,
        "arrival_window_s": args.window_h * 3600.0,
        "max_open_tasks": args.max_open_tasks,
        "node_candidates": args.node_candidates,
    }
    if args.robots is not None:
        world["robots"] = args.robots
    settings: dict[str, Any] = {"kind": KIND, "name": agent_name_of(args), "env": world}
    env = make_env(settings)
    settings.update(describe_env(env))  # the fleet and map the model is tied to
    eval_env = ReturnTracker(make_env(settings))

    # 2. MaskablePPO on the Dict observation; it calls env.action_masks() before each step.
    out = Path(args.out)
    model = MaskablePPO(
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
    what = f"{KIND} on {args.preset} ({settings['robots']} robots, {args.tasks} tasks)"
    report = learn_and_save(model, KIND, eval_env, settings, args, what)
    return report


if __name__ == "__main__":
    main()
