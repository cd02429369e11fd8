"""RL against the heuristics: paired differences against null-km, and the learning curves.

``python -m benchmarks.rl.comparison --results DIR [--map small] [--horizon 10]
[--curves NAME=progress.csv ...] [--out DIR]`` reads a results store written by, for example::

    warehouse-bench tables --table 3 --maps small --scenarios 10 --first-seed 10 --horizons 10 \\
        --predictor historical-average --policies residual-ppo:R.zip maskable-ppo:M.zip --out DIR

and prints, per policy on the map (every policy run on the same scenario seeds), the mean MPT,
the **paired** reduction of MPT against null-km on the same scenario (mean and 95 % interval over
the seeds: the same matcher without a forecast, so the difference is what the policy adds), the
paired reduction against dwell-km (the best policy without foresight, when the store holds it:
what the policy adds beyond dwelling), its share of oracle-km's paired reduction, ERR (pickup)
and MTR. ``--constant-hold K ...`` adds the residual env played with the same action every
frame, ``K`` robots held in every sector, on the same seeds: the static answer an agent must
beat to show it uses what it sees. ``--curves`` plots each training's ``progress.csv``
(evaluation MPT against training wall time, log scale) into ``learning_curves.png`` and states
its training time. The Markdown goes to ``OUT/rl_comparison.md``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.labels import policy_label
from benchmarks.tables.ablation import null_mpt, paired_map_stats
from benchmarks.tables.formatting import mean_ci
from benchmarks.tables.render import scenario_means
from benchmarks.tables.store import ResultsStore


def comparison_rows(
    rows: Sequence[dict[str, Any]], map_name: str, horizon: int | None
) -> list[dict[str, Any]]:
    """One record per policy label on ``map_name`` (hybrid and bounds at ``horizon`` only)."""
    mine = [
        r
        for r in rows
        if r["config"].get("kind") == "simulate"
        and r["config"].get("map") == map_name
        and r["config"].get("horizon") in (None, horizon)
        and r["metrics"].get("mpt_min") is not None
    ]
    null = null_mpt(mine)
    dwell = {
        (r["config"]["map"], int(r["config"]["seed"])): r["metrics"]["mpt_min"]
        for r in mine
        if r["config"]["policy"] == "dwell-km"
    }
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in mine:
        groups.setdefault(policy_label(r["config"]), []).append(r)
    records = []
    for label, members in groups.items():
        _, record = paired_map_stats(members, null, map_name)
        record["vs_dwell_pct"] = (
            paired_map_stats(members, dwell, map_name)[1]["vs_null_pct"] if dwell else None
        )
        pickup = scenario_means(members, "err_pickup", 100.0)
        record.update(
            policy=label,
            seeds=sorted({int(m["config"]["seed"]) for m in members}),
            err_pickup=mean_ci(pickup) if pickup else None,
        )
        records.append(record)
    oracle = next((r for r in records if r["policy"].startswith("oracle-km")), None)
    for record in records:
        gain, bound = record["vs_null_pct"], None if oracle is None else oracle["vs_null_pct"]
        record["share_of_oracle"] = (
            gain[0] / bound[0] if gain is not None and bound is not None and bound[0] else None
        )
    records.sort(key=lambda r: r["mpt_min"][0] if r["mpt_min"] else float("inf"))
    return records


def constant_hold_rows(
    rows: Sequence[dict[str, Any]], map_name: str, hold: int
) -> list[dict[str, Any]]:
    """The residual env on each null-km scenario of ``map_name`` with ``hold`` robots held in
    every sector all episode, as rows like the store's (``policy``: ``constant hold K``)."""
    import gymnasium as gym
    import numpy as np

    import warehouse_env  # noqa: F401  (registers the environments)
    from benchmarks.rl.ppo import run_env_episode

    out = []
    for r in rows:
        c = r["config"]
        if c.get("kind") != "simulate" or c.get("map") != map_name or c["policy"] != "null-km":
            continue
        env = gym.make(f"warehouse_env/PreScheduleSectors-{map_name}-v0", load=c.get("load"))
        action = np.full(int(np.prod(env.action_space.shape or (1,))), hold, dtype=np.int64)

        def act(_obs: dict[str, np.ndarray], action: np.ndarray = action) -> np.ndarray:
            return action

        metrics = run_env_episode(env, act, int(c["seed"]), int(c["run"]))
        config = {**c, "policy": f"constant hold {hold}"}
        out.append({"config": config, "metrics": metrics})
    return out


def _fmt(stat: tuple[float, float] | None, digits: int = 2) -> str:
    if stat is None:
        return "-"
    return f"{stat[0]:.{digits}f} ± {stat[1]:.{digits}f}"


def render(records: Sequence[dict[str, Any]], map_name: str) -> str:
    """The comparison as a Markdown table."""
    lines = [
        f"### {map_name}: paired against null-km over scenario seeds "
        f"{', '.join(map(str, records[0]['seeds'])) if records else '-'}\n",
        "| policy | MPT (min) | MPT vs null-km (%) | MPT vs dwell-km (%) "
        "| share of oracle-km's gain | ERR (pickup) (%) | MTR (%) | n |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        share = "-" if r["share_of_oracle"] is None else f"{100 * r['share_of_oracle']:.0f} %"
        lines.append(
            f"| {r['policy']} | {_fmt(r['mpt_min'])} | {_fmt(r['vs_null_pct'], 1)} "
            f"| {_fmt(r.get('vs_dwell_pct'), 1)} | {share} "
            f"| {_fmt(r['err_pickup'], 1)} | {_fmt(r['mtr_pct'])} | {r['n']} |"
        )
    return "\n".join(lines) + "\n"


def read_curve(path: Path) -> list[dict[str, float]]:
    """The rows of a training's ``progress.csv`` as floats (empty cells skipped)."""
    with open(path, newline="") as fh:
        return [
            {k: float(v) for k, v in row.items() if v not in ("", None)}
            for row in csv.DictReader(fh)
        ]


def plot_curves(curves: dict[str, list[dict[str, float]]], out: Path) -> None:
    """Evaluation MPT against training wall time, one line per training."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, rows in curves.items():
        points = [(r["wall_s"] / 60.0, r["mpt_min"]) for r in rows if "mpt_min" in r]
        if points:
            ax.plot(*zip(*points, strict=True), marker="o", label=name)
    ax.set_yscale("log")
    ax.set_xlabel("training wall time (min)")
    ax.set_ylabel("evaluation MPT (min)")
    ax.set_title("learning curves on held-out scenarios")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.rl.comparison", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--results", type=Path, required=True, help="a tables output folder")
    parser.add_argument("--map", default="small")
    parser.add_argument("--horizon", type=int, default=10, help="hybrid-km / bounds horizon")
    parser.add_argument(
        "--curves", nargs="*", default=[], metavar="NAME=CSV", help="training progress.csv files"
    )
    parser.add_argument(
        "--constant-hold", type=int, nargs="*", default=[], metavar="K",
        help="also play the residual env holding K robots in every sector, on the same seeds",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, help="where to write (default: --results)")
    args = parser.parse_args(argv)
    store = ResultsStore(args.results / "results.jsonl")
    store.load()
    rows = store.rows()
    for hold in args.constant_hold:
        rows = [*rows, *constant_hold_rows(rows, args.map, hold)]
    records = comparison_rows(rows, args.map, args.horizon)
    text = render(records, args.map)
    out = args.out or args.results
    out.mkdir(parents=True, exist_ok=True)
    curves = {}
    for spec in args.curves:
        name, _, path = spec.partition("=")
        curves[name] = read_curve(Path(path))
        last = curves[name][-1] if curves[name] else {}
        text += (
            f"\n{name}: trained {last.get('timesteps', 0):,.0f} steps in "
            f"{last.get('wall_s', 0) / 60:.1f} min of wall time"
        )
    if curves:
        plot_curves(curves, out / "learning_curves.png")
    (out / "rl_comparison.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
