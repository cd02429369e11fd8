"""What recording an episode costs: file size and extra time against a plain run.

Runs the same episode (default: the small preset at its calibrated load, ``classic-km``, the
4.5-hour episode of ``warehouse-bench simulate --preset small``) plainly with
:meth:`Simulator.run` and recorded with :func:`~warehouse_env.recording.episode.run_recorded`, in
alternation, and reports the medians: simulation time of each, the time to build the recording
(legs, metrics over time) and to write it, and the file size. Budget (issue 15): at most 20 MB and
at most 20 % extra time.

Usage::

    python -m benchmarks.perf.recording [--preset small] [--policy classic-km] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import allocators
from warehouse_env.recording.episode import run_recorded, save_recording
from warehouse_env.sim.scenario import preset_scenario


def measure(preset: str, policy: str, seed: int, repeats: int) -> dict[str, Any]:
    """Median timings of ``repeats`` plain and recorded runs of one episode, and the size."""
    scenario = preset_scenario(preset, seed=seed)
    sim = scenario.simulator()
    sim.run(allocators.make(policy))  # warm caches (distance rows) for a fair comparison
    plain, recorded, total = [], [], []
    size = 0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "episode.rec"
        for _ in range(repeats):
            plain.append(sim.run(allocators.make(policy)).wall_s)
            start = time.perf_counter()
            result, recording = run_recorded(sim, allocators.make(policy))
            save_recording(recording, path)
            total.append(time.perf_counter() - start)
            recorded.append(result.wall_s)
            size = path.stat().st_size
    base = statistics.median(plain)
    return {
        "preset": preset,
        "policy": policy,
        "steps": result.steps,
        "robots": scenario.config.robots,
        "tasks": scenario.config.tasks,
        "episode_h": float(recording.meta["end_s"]) / 3600.0,
        "plain_sim_s": base,
        "recorded_sim_s": statistics.median(recorded),
        "recorded_total_s": statistics.median(total),
        "extra_sim_pct": 100.0 * (statistics.median(recorded) - base) / base,
        "extra_total_pct": 100.0 * (statistics.median(total) - base) / base,
        "file_mb": size / 1e6,
        "legs": int(recording["leg_robot"].size),
        "path_nodes": int(recording["leg_path_node"].size),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="small")
    parser.add_argument("--policy", default="classic-km")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(json.dumps(measure(args.preset, args.policy, args.seed, args.repeats), indent=2))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
