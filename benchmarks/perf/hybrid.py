"""Speed of Hybrid-KM against classic-km: whole episodes, allocator rounds and forecasts.

``python -m benchmarks.perf.hybrid --preset small --predictor tdtgcn [--epochs 2] [--seed 0]
[--repeats 3]`` fits the predictor on 7 days of the scenario's past (or loads ``--predictor
CKPT.pt``), then times, on the same scenario (the moderate load), the episode of ``classic-km``,
``null-km`` (Hybrid-KM's matcher, no forecast), ``hybrid-km`` asking the predictor once per 30 s
frame, and ``hybrid-km`` with the episode's forecasts made in one batched pass
(:class:`~predictors.precomputed.PrecomputedForecaster`, what ``simulate`` and ``tables`` use).
Each episode runs ``--repeats`` times; the medians of the CPU time of the episode, of the
allocator's calls and of the forecaster's calls are printed as JSON, with the ratios to
classic-km. Both hybrid runs must give the same metrics (checked).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

import allocators
import predictors
from benchmarks.runs import episode_counts, training_options
from predictors.precomputed import PrecomputedForecaster
from warehouse_env.sim.scenario import Scenario, preset_scenario


class Timed:
    """Wraps an allocator or a forecaster and adds up the CPU time of its calls."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = getattr(inner, "name", type(inner).__name__)
        self.seconds = 0.0
        self.calls = 0

    def reset(self, warehouse: Any, num_robots: int) -> None:
        self.inner.reset(warehouse, num_robots)

    def _timed(self, method: Any, arg: Any) -> Any:
        start = time.process_time()
        out = method(arg)
        self.seconds += time.process_time() - start
        self.calls += 1
        return out

    def __call__(self, view: Any) -> Any:
        return self._timed(self.inner, view)

    def predict(self, history: Any) -> Any:
        return self._timed(self.inner.predict, history)


def _episode(scenario: Scenario, policy: Any, forecaster: Timed | None) -> dict[str, Any]:
    allocator = Timed(policy)
    start = time.process_time()
    result = scenario.simulator().run(allocator)
    return {
        "episode_s": time.process_time() - start,
        "allocator_s": allocator.seconds,
        "forecast_s": forecaster.seconds if forecaster is not None else 0.0,
        "forecast_calls": forecaster.calls if forecaster is not None else 0,
        "mpt_min": result.metrics.mpt_min,
        "steps": result.steps,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--predictor", default="tdtgcn", help="a registered name or a .pt file")
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    scenario = preset_scenario(args.preset, seed=args.seed)
    past = scenario.history(7.0)
    if Path(args.predictor).exists():
        model = predictors.load(args.predictor)
    else:
        options = {"epochs": args.epochs, "max_windows": 1000, "progress": False}
        model = predictors.make(args.predictor, **training_options(args.predictor, options))
        model.fit(past)
    past = past.slice_frames(max(0, past.num_frames - 3000), past.num_frames)
    pickups = scenario.history_pickups(7.0)

    def hybrid(forecaster: Any) -> Any:
        return allocators.make("hybrid-km", forecaster=forecaster, past=past, pickup_counts=pickups)

    runs: dict[str, list[dict[str, Any]]] = {}
    for _ in range(args.repeats):
        runs.setdefault("classic-km", []).append(
            _episode(scenario, allocators.make("classic-km"), None)
        )
        runs.setdefault("null-km", []).append(_episode(scenario, allocators.make("null-km"), None))
        per_frame = Timed(model)
        runs.setdefault("hybrid-km per frame", []).append(
            _episode(scenario, hybrid(per_frame), per_frame)
        )
        full = past.extended(episode_counts(scenario))
        batched = Timed(PrecomputedForecaster(model, full, first_frame=past.num_frames))
        runs.setdefault("hybrid-km batched", []).append(
            _episode(scenario, hybrid(batched), batched)
        )
    same = runs["hybrid-km per frame"][0]["mpt_min"] == runs["hybrid-km batched"][0]["mpt_min"]
    classic = statistics.median(r["episode_s"] for r in runs["classic-km"])
    report: dict[str, Any] = {
        "preset": args.preset,
        "predictor": args.predictor,
        "repeats": args.repeats,
        "batched_equals_per_frame_mpt": same,
    }
    for name, rows in runs.items():
        episode = statistics.median(r["episode_s"] for r in rows)
        report[name] = {
            "episode_cpu_s": episode,
            "over_classic": episode / classic,
            "allocator_cpu_s": statistics.median(r["allocator_s"] for r in rows),
            "forecast_cpu_s": statistics.median(r["forecast_s"] for r in rows),
            "forecast_calls": rows[0]["forecast_calls"],
            "steps": rows[0]["steps"],
            "mpt_min": rows[0]["mpt_min"],
        }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
