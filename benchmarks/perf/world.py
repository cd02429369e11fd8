"""Speed and memory of the warehouse world: distance-table build, cache load, full episodes.

Run ``python -m benchmarks.perf.world [--presets small middle large] [--repeats 3]``. Each
measurement runs in a fresh subprocess so that its peak memory (max RSS) is its own; the figures
are medians over the repeats. Timings are wall-clock on this machine and noisy on a shared one:
compare ratios, not absolute values, across machines.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile

CHILD = r"""
import json, resource, sys, time
from pathlib import Path
preset, cache, policy = sys.argv[1], sys.argv[2], sys.argv[3]
t0 = time.perf_counter()
from warehouse_env.world.warehouse import Warehouse
from warehouse_env.sim.scenario import preset_scenario
import allocators
w = Warehouse.from_preset(preset, cache_dir=Path(cache))
table_s = w.distances.build_seconds
setup_s = time.perf_counter() - t0
sc = preset_scenario(preset, seed=0, warehouse=w)
r = sc.simulator().run(allocators.make(policy))
print(json.dumps({
    "from_cache": w.distances.built_from_cache, "table_s": table_s, "setup_s": setup_s,
    "episode_s": r.wall_s, "steps": r.steps, "tasks": r.metrics.tasks_total,
    "robots": sc.config.robots, "err": r.metrics.err,
    "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
}))
"""


def measure(preset: str, cache: str, policy: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", CHILD, preset, cache, policy],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["small", "middle", "large"])
    parser.add_argument("--policy", default="classic-km")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rows = []
    for preset in args.presets:
        cold, warm = [], []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as cache:
                cold.append(measure(preset, cache, args.policy))  # builds the table
                warm.append(measure(preset, cache, args.policy))  # loads it from disk
        assert not any(c["from_cache"] for c in cold) and all(w["from_cache"] for w in warm)
        med = lambda rows, key: statistics.median(r[key] for r in rows)  # noqa: E731
        rows.append(
            {
                "preset": preset,
                "robots": cold[0]["robots"],
                "tasks": cold[0]["tasks"],
                "steps": cold[0]["steps"],
                "table_build_s": med(cold, "table_s"),
                "table_load_s": med(warm, "table_s"),
                "episode_s": med(warm, "episode_s"),
                "peak_rss_mb": max(r["peak_rss_mb"] for r in cold + warm),
            }
        )
    print(json.dumps(rows, indent=2))
    print(
        "\n| preset | robots | tasks | steps | table build s | table load s "
        f"| {args.policy} episode s | peak RSS MB |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['preset']} | {r['robots']} | {r['tasks']} | {r['steps']} "
            f"| {r['table_build_s']:.2f} | {r['table_load_s']:.2f} | {r['episode_s']:.2f} "
            f"| {r['peak_rss_mb']:.0f} |"
        )


if __name__ == "__main__":
    main()
