"""Train a residual-ppo agent by imitating the privileged oracle deviation, then play it unaided.

PPO from scratch on the dwell floor does not find the room above dwell-km within a CPU budget
(docs/rl.md). This script gives the same policy network a teacher instead. Read top to bottom:

1. **The teacher** plays training scenarios (seeds drawn from ``--seed``, never the evaluation
   or report seeds): :func:`benchmarks.rl.headroom.oracle_deviation`, the deviation from
   dwell-km's quota to the quota of the *true* coming task counts. It is privileged; the
   student is not.
2. **The data**: at every frame, the student's observation (the env of ``--forecast``: none by
   default, so only what an agent may see) and the teacher's action code per sector. States come
   from the teacher's own episodes; with ``--dagger-rounds`` more episodes are played by the
   student, labelled by the teacher on the states the student reaches (DAgger).
3. **The student**: stable-baselines3's PPO ``MultiInputPolicy`` for that env (the network
   ``train_residual`` trains), its action head fitted by cross-entropy to the teacher's codes
   (Adam, ``--epochs`` passes, minibatches of 256). What it learns is the teacher's action given
   what the student sees: a forecast of where the coming tasks make dwell-km's plan wrong.
4. **Evaluated** after every round on the held-out ``--eval-seeds`` (``progress.csv``:
   ``round``, ``timesteps`` the frames labelled so far, ``loss``, the evaluation's means); the
   round of the lowest evaluation MPT is saved as ``best_model.zip`` with its settings
   (``residual-ppo:...``), the last as ``last_model.zip``.

    python -m benchmarks.rl.imitate --episodes 40 --out results/rl/imitate_small
    warehouse-bench simulate --policy residual-ppo:results/rl/imitate_small/best_model.zip
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.rl.agents import FORECASTS, agent_policy, describe_env, make_env, save_agent
from benchmarks.rl.headroom import oracle_deviation
from benchmarks.rl.training import ReturnTracker, cpu_minutes, evaluate

KIND = "residual-ppo"
Observation = dict[str, np.ndarray]


def collect(
    env: Any, seeds: list[int], act: Any | None, rng: np.random.Generator
) -> tuple[dict[str, list[np.ndarray]], list[np.ndarray]]:
    """Plays one episode per seed (the teacher when ``act`` is None, else ``act(obs)``) and
    records every observation with the teacher's action on it."""
    base = env.unwrapped
    observations: dict[str, list[np.ndarray]] = {}
    labels: list[np.ndarray] = []
    for seed in seeds:
        obs, _ = env.reset(options={"scenario_seed": int(seed)})
        done, steps = False, 0
        while not done and steps < base.max_episode_steps():
            teacher = oracle_deviation(base, rng)
            for key, value in obs.items():
                observations.setdefault(key, []).append(np.asarray(value).copy())
            labels.append(teacher)
            action = teacher if act is None else act(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            done, steps = terminated or truncated, steps + 1
    return observations, labels


def fit(
    model: Any, observations: dict[str, list[np.ndarray]], labels: list[np.ndarray], epochs: int
) -> float:
    """Fits ``model``'s policy to the labels by cross-entropy; returns the last epoch's mean
    loss."""
    import torch

    policy = model.policy
    obs = {k: torch.as_tensor(np.stack(v)) for k, v in observations.items()}
    target = torch.as_tensor(np.stack(labels), dtype=torch.long)  # (n, λ)
    optimiser = torch.optim.Adam(policy.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(0)
    n, loss_sum = target.shape[0], 0.0
    for _ in range(epochs):
        order = torch.randperm(n, generator=generator)
        loss_sum, batches = 0.0, 0
        for start in range(0, n, 256):
            idx = order[start : start + 256]
            batch = {k: v[idx] for k, v in obs.items()}
            _, log_prob, _ = policy.evaluate_actions(batch, target[idx])
            loss = -log_prob.mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            loss_sum, batches = loss_sum + loss.item(), batches + 1
        loss_sum /= max(batches, 1)
    return loss_sum


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small", help="small, middle or large")
    parser.add_argument("--forecast", choices=FORECASTS, default="none")
    parser.add_argument("--episodes", type=int, default=40, help="teacher episodes")
    parser.add_argument("--dagger-rounds", type=int, default=1, help="student-played rounds")
    parser.add_argument("--dagger-episodes", type=int, default=10, help="episodes per round")
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-seeds", type=int, nargs="+", default=[10_000, 10_001])
    parser.add_argument("--tasks", type=int, help="tasks per episode (default: the preset's)")
    parser.add_argument("--window-h", type=float, help="arrival window, hours")
    parser.add_argument("--out", type=Path, default=Path("results/rl/imitate_small"))
    parser.add_argument("--name", help="the agent's name (default: the --out folder's)")
    args = parser.parse_args(argv)
    import torch
    from stable_baselines3 import PPO

    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    start = time.perf_counter()
    world: dict[str, Any] = {"preset": args.preset, "floor": "dwell"}
    if args.tasks is not None:
        world["tasks"] = args.tasks
    if args.window_h is not None:
        world["arrival_window_s"] = args.window_h * 3600.0
    name = args.name or args.out.name
    settings: dict[str, Any] = {"kind": KIND, "name": name, "env": world}
    settings["forecast"] = args.forecast
    settings["trained_by"] = "imitation of the oracle deviation (benchmarks.rl.imitate)"
    env = make_env(settings)
    settings.update(describe_env(env))
    eval_env = ReturnTracker(make_env(settings))
    model = PPO("MultiInputPolicy", env, seed=args.seed, device="cpu", verbose=0)
    rng = np.random.default_rng(args.seed)
    # Training scenarios: far from the evaluation (10000+) and report (10-19) seeds.
    draw = np.random.default_rng(np.random.SeedSequence(args.seed, spawn_key=(7,)))
    episodes = args.episodes + args.dagger_rounds * args.dagger_episodes
    seeds = (draw.integers(1_000_000, 2**31, size=episodes)).tolist()
    observations, labels = collect(env, seeds[: args.episodes], None, rng)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    used = args.episodes
    best_mpt, best = float("inf"), args.out / "best_model.zip"
    for round_ in range(args.dagger_rounds + 1):
        loss = fit(model, observations, labels, args.epochs)
        act = agent_policy(KIND, model)
        row = {"round": round_, "timesteps": len(labels), "loss": loss}  # frames labelled
        row.update(evaluate(eval_env, act, args.eval_seeds))
        row["wall_s"] = time.perf_counter() - start
        rows.append(row)
        print(
            f"round {round_}: {len(labels)} samples, loss {loss:.3f}, eval MPT "
            f"{row['mpt_min']:.4f} min",
            flush=True,
        )
        if row["mpt_min"] < best_mpt:  # the best round on the evaluation seeds is the agent
            best_mpt = row["mpt_min"]
            best = save_agent(model, args.out / "best_model.zip", settings)
        if round_ == args.dagger_rounds:
            break
        more_obs, more_labels = collect(env, seeds[used : used + args.dagger_episodes], act, rng)
        used += args.dagger_episodes
        for key, values in more_obs.items():
            observations[key].extend(values)
        labels.extend(more_labels)
    with (args.out / "progress.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    last = save_agent(model, args.out / "last_model.zip", settings)
    report = {
        "best_model": str(best),
        "last_model": str(last),
        "rounds": rows,
        "train_s": time.perf_counter() - start,
        "cpu_minutes": cpu_minutes(),
    }
    print(
        f"imitated for {report['train_s']:.0f} s ({report['cpu_minutes']:.1f} CPU-min); "
        f"agent {best}"
    )
    return report


if __name__ == "__main__":
    main()
