"""What ``train_residual.py`` and ``train_maskable.py`` share: budget, evaluation, log, checkpoints.

:class:`TrainingMonitor` is one stable-baselines3 callback doing four things while ``learn`` runs:

* stops training once ``budget_s`` of wall time is spent (``learn`` then returns normally and the
  script saves the last model);
* every ``eval_every`` steps plays the held-out evaluation scenarios with the deterministic
  policy (:func:`evaluate`) and appends a row to ``progress.csv`` (:data:`PROGRESS_COLUMNS`);
* saves the model of the best mean evaluation return so far as ``best_model.zip`` (with the env
  settings beside it as ``best_model.json``, what ``residual-ppo:`` / ``maskable-ppo:`` read);
* :meth:`TrainingMonitor.finish` evaluates once more at the end when the last evaluation is
  older than the last step, so the log always ends at the final model.

:func:`learn_and_save` is the scripts' shared last half: ``learn`` under that monitor, the last
model saved, a report and its one line.

``progress.csv`` columns: ``timesteps`` (environment steps so far), ``wall_s`` (seconds since
training started, evaluations included), ``episodes`` (evaluation episodes in the row),
``mean_return`` (their mean undiscounted return), and the means of the simulator's episode
metrics (:class:`~warehouse_env.sim.metrics.EpisodeMetrics`, as
:func:`benchmarks.rl.ppo.run_env_episode` reports them): ``err``, ``err_pickup``, ``mpt_min``,
``tasks_delivered``, and ``truncated`` (the share of episodes cut before every task was
delivered).

Held out: training episodes take their scenario seeds from the env's own ``reset`` (drawn at
random in ``[0, 2**31)`` from ``--seed``), the evaluation episodes the fixed ``--eval-seeds``
(``reset(options={"scenario_seed": S})``), so they are never trained on, bar a one in 10**9
coincidence per episode.
"""

from __future__ import annotations

import argparse
import csv
import functools
import importlib.util
import math
import resource
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger

from benchmarks.rl.agents import Observation, make_env, save_agent
from benchmarks.rl.ppo import run_env_episode

PROGRESS_COLUMNS = (
    "timesteps",
    "wall_s",
    "episodes",
    "mean_return",
    "err",
    "err_pickup",
    "mpt_min",
    "tasks_delivered",
    "truncated",
)


class ReturnTracker(gym.Wrapper[Any, Any, Any, Any]):
    """Sums the rewards of the running episode into ``episode_return`` (reset clears it)."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.episode_return = 0.0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.episode_return = 0.0
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.episode_return += float(reward)
        return obs, reward, terminated, truncated, info


def vector_env(settings: dict[str, Any], envs: int, seed: int) -> Any:
    """``envs`` copies of the agent's env (:func:`~benchmarks.rl.agents.make_env`), each seeded
    ``seed + i``: in worker processes (``SubprocVecEnv``, spawned: children of this process, so
    :func:`cpu_minutes` counts them once closed) when ``envs > 1``, so
    rollouts use every core, else in this process (``DummyVecEnv``). The same seed gives the
    same rollouts either way: each env's stream depends only on its own seed."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    build = functools.partial(make_env, settings)
    if envs == 1:
        return make_vec_env(build, n_envs=1, seed=seed, vec_env_cls=DummyVecEnv)
    return make_vec_env(
        build,
        n_envs=envs,
        seed=seed,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": "spawn"},
    )


def cpu_minutes() -> float:
    """CPU minutes (user + system) of this process and its finished children (the workers of a
    closed vector env)."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        usage = resource.getrusage(who)
        total += usage.ru_utime + usage.ru_stime
    return total / 60.0


def _mean(values: Sequence[Any]) -> float:
    finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(finite)) if finite else float("nan")


def evaluate(
    env: ReturnTracker,
    act: Callable[[Observation], np.ndarray],
    seeds: Sequence[int],
    max_steps: int | None = None,
) -> dict[str, float]:
    """Plays one episode per scenario seed (run 0); the means of :data:`PROGRESS_COLUMNS`."""
    returns, episodes = [], []
    for seed in seeds:
        episodes.append(run_env_episode(env, act, int(seed), max_steps=max_steps))
        returns.append(env.episode_return)
    return {
        "episodes": len(episodes),
        "mean_return": _mean(returns),
        **{k: _mean([e[k] for e in episodes]) for k in ("err", "err_pickup", "mpt_min")},
        "tasks_delivered": _mean([e["tasks_delivered"] for e in episodes]),
        "truncated": _mean([float(e["truncated"]) for e in episodes]),
    }


def add_training_args(
    parser: argparse.ArgumentParser, *, n_steps: int, batch_size: int, out: str
) -> None:
    """The arguments both training scripts take: the budget, PPO's rollout and batch, the seed
    and threads, the held-out evaluation, where the agent goes and its name."""
    parser.add_argument("--timesteps", type=int, default=1_000_000, help="cap on env steps")
    parser.add_argument("--budget-minutes", type=float, default=30.0, help="wall-time budget")
    parser.add_argument("--n-steps", type=int, default=n_steps, help="PPO rollout length")
    parser.add_argument("--batch-size", type=int, default=batch_size)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--eval-every", type=int, default=10_000, help="steps between evals")
    parser.add_argument(
        "--eval-seeds", type=int, nargs="+", default=[10_000, 10_001], help="held-out scenarios"
    )
    parser.add_argument("--eval-max-steps", type=int, help="cut the evaluation episodes here")
    parser.add_argument("--out", default=out, help="output folder")
    parser.add_argument(
        "--name",
        help="the agent's name in tables and the leaderboard (default: the --out folder's name)",
    )


def agent_name_of(args: argparse.Namespace) -> str:
    """The agent's name: ``--name``, else the ``--out`` folder's."""
    return str(args.name or Path(args.out).name)


def tensorboard_dir(out: Path) -> str | None:
    """``OUT/tensorboard`` when the tensorboard package is importable (SB3 needs it), else
    None (no TensorBoard logs; ``progress.csv`` is written either way)."""
    return str(out / "tensorboard") if importlib.util.find_spec("tensorboard") else None


class TrainingMonitor(BaseCallback):
    """Wall budget, periodic evaluation, ``progress.csv`` and the best checkpoint (module
    docstring).

    Args:
        evaluate_model: Plays the evaluation episodes with the model being trained; returns
            the row's values (:func:`evaluate`).
        eval_every: Environment steps between evaluations.
        budget_s: Wall seconds after which training stops (None: no limit).
        out: Folder of ``progress.csv`` and ``best_model.zip``.
        settings: The env settings saved beside every checkpoint.
    """

    def __init__(
        self,
        evaluate_model: Callable[[Any], dict[str, float]],
        eval_every: int,
        budget_s: float | None,
        out: Path,
        settings: dict[str, Any],
    ) -> None:
        super().__init__(verbose=0)
        if eval_every < 1:
            raise ValueError(f"--eval-every must be a positive number of steps; got {eval_every}")
        self.evaluate_model = evaluate_model
        self.eval_every = eval_every
        self.budget_s = budget_s
        self.out = out
        self.settings = settings
        self.progress_path = out / "progress.csv"
        self.best_path = out / "best_model.zip"
        self.best_return = -math.inf
        self.rows: list[dict[str, float]] = []
        self.start = time.perf_counter()
        self.last_eval = -1
        self.out_of_budget = False
        out.mkdir(parents=True, exist_ok=True)
        with self.progress_path.open("w", newline="") as fh:
            csv.writer(fh).writerow(PROGRESS_COLUMNS)

    def elapsed_s(self) -> float:
        return time.perf_counter() - self.start

    def _on_training_start(self) -> None:
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps - max(self.last_eval, 0) >= self.eval_every:
            self.evaluate_now()
        if self.budget_s is not None and self.elapsed_s() >= self.budget_s:
            self.out_of_budget = True
            return False  # stops model.learn
        return True

    def evaluate_now(self) -> dict[str, float]:
        """Evaluates the current model, logs the row, keeps it if it is the best so far."""
        row = {"timesteps": float(self.num_timesteps), **self.evaluate_model(self.model)}
        row["wall_s"] = self.elapsed_s()
        self.last_eval = self.num_timesteps
        self.rows.append(row)
        with self.progress_path.open("a", newline="") as fh:
            csv.writer(fh).writerow([_cell(row[c]) for c in PROGRESS_COLUMNS])
        if self.logger is not None:
            for key in ("mean_return", "err", "err_pickup", "mpt_min"):
                self.logger.record(f"eval/{key}", row[key])
        if row["mean_return"] > self.best_return or not self.best_path.exists():
            self.best_return = row["mean_return"]
            save_agent(self.model, self.best_path, self.settings)
        return row

    def finish(self) -> dict[str, float] | None:
        """The final evaluation, unless the last one already saw the last step."""
        if self.last_eval == self.num_timesteps:
            return None
        return self.evaluate_now()


def _cell(value: float) -> str:
    if isinstance(value, float) and not value.is_integer():
        return f"{value:.6g}"
    return str(int(value)) if math.isfinite(value) else "nan"


def learn_and_save(
    model: Any,
    kind: str,
    eval_env: ReturnTracker,
    settings: dict[str, Any],
    args: Any,
    what: str,
) -> dict[str, Any]:
    """Trains ``model`` under ``args.budget_minutes``, evaluating on ``args.eval_seeds`` every
    ``args.eval_every`` steps, saves ``last_model.zip`` in ``args.out``, prints one line
    (``what`` was trained, for how long, where it went) and returns the report.

    ``args`` also gives ``timesteps`` and ``eval_max_steps``.
    """
    from benchmarks.rl.agents import agent_policy, save_agent

    out = Path(args.out)
    monitor = TrainingMonitor(
        lambda m: evaluate(eval_env, agent_policy(kind, m), args.eval_seeds, args.eval_max_steps),
        eval_every=args.eval_every,
        budget_s=None if args.budget_minutes is None else args.budget_minutes * 60.0,
        out=out,
        settings=settings,
    )
    if model.tensorboard_log is None:  # else SB3 leaves an empty SB3-<date> folder in /tmp
        model.set_logger(Logger(folder=None, output_formats=[]))
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=monitor, progress_bar=False)
    train_s = time.perf_counter() - start
    steps = int(model.num_timesteps)
    last = save_agent(model, out / "last_model.zip", settings)
    final = monitor.finish() or monitor.rows[-1]
    report = {
        "kind": kind,
        "timesteps": steps,
        "train_s": train_s,
        "steps_per_s": steps / max(train_s, 1e-9),
        "out_of_budget": monitor.out_of_budget,
        "best_model": str(monitor.best_path),
        "last_model": str(last),
        "progress": str(monitor.progress_path),
        "final_eval": final,
    }
    print(
        f"trained {what} for {steps} steps in {train_s:.0f} s ({report['steps_per_s']:.0f} "
        f"steps/s{', budget spent' if monitor.out_of_budget else ''}); final eval MPT "
        f"{final['mpt_min']:.3f} min, ERR {final['err']:.3f}; best model {monitor.best_path}, "
        f"last {last}, log {monitor.progress_path}"
    )
    return report
