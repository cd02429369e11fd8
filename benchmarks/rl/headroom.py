"""What the residual env's action can gain over its floor, and how loud its reward is.

``python -m benchmarks.rl.headroom [--preset small] [--seeds 10 11 ...] [--out DIR]`` plays the
residual env on the dwell floor (``PreScheduleSectors``, ``floor="dwell"``) with three scripted
policies on each held-out scenario, no learning involved:

* ``floor`` (action 0 every frame): ``dwell-km``, bit for bit;
* ``oracle deviation`` (**privileged**): each frame, the quota ``dwell-km``'s rule would make
  from the *true* task counts of the next ``horizon_frames`` frames, expressed as the action
  (its deviation from the floor's quota, clipped to ``-H .. H``). What a perfect forecast can
  add through this action space: the bound an agent with the oracle in its observation could
  reach by learning this mapping;
* ``random deviation``: a uniformly random code per sector each frame.

For each it reports MPT, its paired reduction against the floor (mean and 95 % interval over the
scenarios), MTR, and the return under both rewards (``wait`` and ``vs_floor_episode``). The
**noise** lines say why learning from ``wait`` is hard: the spread of the floor's own ``wait``
return across scenarios, against the size of the oracle deviation's gain in the same units.
Written to ``OUT/headroom.md`` and ``OUT/headroom.json``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.tables.formatting import mean_ci
from warehouse_env.envs.floors import DwellFloor
from warehouse_env.envs.residual import PreScheduleSectorsEnv
from warehouse_env.sim.dwell_plan import dwell_quotas

Policy = Callable[[PreScheduleSectorsEnv, np.random.Generator], np.ndarray]


def zigzag_code(deviation: np.ndarray) -> np.ndarray:
    """Deviations ``0, +1, -1, +2, -2, ...`` as the action codes ``0, 1, 2, 3, 4, ...``.
    # like deviation"""
    d = np.asarray(deviation, dtype=np.int64)
    return np.where(d > 0, 2 * d - 1, -2 * d)


def floor_action(env: PreScheduleSectorsEnv, rng: np.random.Generator) -> np.ndarray:
    """Action 0: the floor's own plan."""
    del rng
    return np.zeros(env.num_sectors, dtype=np.int64)


def oracle_deviation(env: PreScheduleSectorsEnv, rng: np.random.Generator) -> np.ndarray:
    """**Privileged**: the deviation that turns the floor's quota into the quota of the true
    future counts (module docstring)."""
    del rng
    floor = env.floor
    assert isinstance(floor, DwellFloor)
    view = env.core._require_sim().view()
    horizon = floor.config.horizon_frames
    expected = view.future_counts(horizon).sum(axis=0)  # (λ,) true tasks in the window
    quota = dwell_quotas(expected, floor.config, env.num_robots)
    deviation = np.clip(quota - floor.quota, -env.max_held, env.max_held)
    return zigzag_code(deviation)


def random_deviation(env: PreScheduleSectorsEnv, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random code per sector."""
    return rng.integers(0, env.floor.codes, env.num_sectors)


POLICIES: dict[str, Policy] = {
    "floor (dwell-km)": floor_action,
    "oracle deviation (privileged)": oracle_deviation,
    "random deviation": random_deviation,
}


def play(preset: str, seed: int, policy: Policy) -> dict[str, Any]:
    """One episode of ``policy`` on scenario ``seed``: its metrics and its ``wait`` return
    (:func:`summarise` takes the floor's off it: the ``vs_floor_episode`` return)."""
    env = PreScheduleSectorsEnv(preset=preset, floor="dwell")
    env.reset(options={"scenario_seed": seed})
    rng = np.random.default_rng(seed)
    wait = 0.0
    steps, done = 0, False
    while not done and steps < env.max_episode_steps():
        _, reward, terminated, _, _ = env.step(policy(env, rng))
        wait += float(reward)
        steps += 1
        done = terminated
    metrics = env.metrics().to_dict()
    return {
        "seed": seed,
        "mpt_min": metrics["mpt_min"],
        "mtr": metrics["mtr"],
        "return_wait": wait,
        "steps": steps,
    }


def summarise(runs: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Per policy: MPT, the paired reduction against the floor, MTR and both returns."""
    floor = {r["seed"]: r for r in runs["floor (dwell-km)"]}
    for rows in runs.values():  # vs_floor_episode's return: the wait return over the floor's
        for r in rows:
            r["return_vs_floor"] = r["return_wait"] - floor[r["seed"]]["return_wait"]
    out: dict[str, Any] = {}
    for name, rows in runs.items():
        paired = [100.0 * (1.0 - r["mpt_min"] / floor[r["seed"]]["mpt_min"]) for r in rows]
        out[name] = {
            "mpt_min": mean_ci([r["mpt_min"] for r in rows]),
            "vs_floor_pct": mean_ci(paired),
            "mtr_pct": mean_ci([100.0 * r["mtr"] for r in rows]),
            "return_wait": mean_ci([r["return_wait"] for r in rows]),
            "return_vs_floor": mean_ci([r["return_vs_floor"] for r in rows]),
            "n": len(rows),
        }
    wait_returns = [r["return_wait"] for r in runs["floor (dwell-km)"]]
    gain = out["oracle deviation (privileged)"]["return_vs_floor"][0]
    out["noise"] = {
        "floor_wait_return_sd": float(np.std(wait_returns, ddof=1)) if len(wait_returns) > 1 else 0,
        "oracle_gain_in_return": gain,
    }
    return out


def render(summary: dict[str, Any], preset: str, seeds: Sequence[int]) -> str:
    def fmt(stat: tuple[float, float], digits: int = 2) -> str:
        return f"{stat[0]:.{digits}f} ± {stat[1]:.{digits}f}"

    lines = [
        f"### {preset}: the residual env on the dwell floor, scenarios "
        f"{', '.join(map(str, seeds))}\n",
        "| policy | MPT (min) | MPT vs floor (%) | MTR (%) | return (wait) "
        "| return (vs_floor_episode) |",
        "|---|---|---|---|---|---|",
    ]
    for name in POLICIES:
        s = summary[name]
        lines.append(
            f"| {name} | {fmt(s['mpt_min'], 3)} | {fmt(s['vs_floor_pct'], 1)} "
            f"| {fmt(s['mtr_pct'])} | {fmt(s['return_wait'], 1)} | {fmt(s['return_vs_floor'])} |"
        )
    noise = summary["noise"]
    lines += [
        "",
        f"Noise: the floor's `wait` return varies by {noise['floor_wait_return_sd']:.1f} (sd) "
        f"across these scenarios; the oracle deviation's whole gain is "
        f"{noise['oracle_gain_in_return']:.2f} in the same units.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small", help="small, middle or large")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(10, 20)))
    parser.add_argument("--out", type=Path, default=Path("results/rl/headroom"))
    args = parser.parse_args(argv)
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in POLICIES}
    for seed in args.seeds:
        for name, policy in POLICIES.items():
            runs[name].append(play(args.preset, seed, policy))
            row = runs[name][-1]
            print(f"seed {seed} {name}: MPT {row['mpt_min']:.4f} min", flush=True)
    summary = summarise(runs)
    text = render(summary, args.preset, args.seeds)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "headroom.md").write_text(text)
    (args.out / "headroom.json").write_text(json.dumps({"runs": runs, "summary": summary}))
    print(text)
    return summary


if __name__ == "__main__":
    main()
