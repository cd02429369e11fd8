"""The load calibration of the presets: classic-km's utilisation, ERR and MPT over scenarios.

A preset's load is the window over which its tasks arrive. The ``saturated`` window was chosen so
that classic-km's ERR lands between 30 % and 40 %, as in the paper's classic column (36.6, 33.8,
32.0 %); the ``light``, ``moderate`` and ``heavy`` windows so that classic-km is about 60, 75 and
90 % busy (:data:`warehouse_env.layouts.LOADS`). This script re-measures them:
``python -m benchmarks.calibration --loads [--seeds 5]`` prints, per preset and load, the mean and
standard deviation over scenario seeds of ERR, MPT and utilisation, as a Markdown table;
``--window-h H ...`` tries other windows.
"""

from __future__ import annotations

import argparse
import json
import statistics

import allocators
from warehouse_env.layouts import LOADS, PRESETS
from warehouse_env.scenario import preset_scenario
from warehouse_env.warehouse import Warehouse


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=list(PRESETS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--policies", nargs="+", default=["greedy", "classic-km"])
    parser.add_argument(
        "--window-h", type=float, nargs="*", help="windows to try (default: the preset's)"
    )
    parser.add_argument(
        "--loads", action="store_true", help="every load of the presets (light .. saturated)"
    )
    args = parser.parse_args()
    rows = []
    for name in args.presets:
        warehouse = Warehouse.from_preset(name)
        windows = args.window_h or [PRESETS[name].arrival_window_s / 3600.0]
        if args.loads:
            windows = [PRESETS[name].window_s(load) / 3600.0 for load in LOADS]
        for hours in windows:
            for policy in args.policies:
                runs = []
                for seed in range(args.seeds):
                    scenario = preset_scenario(
                        name, seed=seed, arrival_window_s=hours * 3600.0, warehouse=warehouse
                    )
                    runs.append(scenario.simulator().run(allocators.make(policy)).metrics)
                load = next((k for k in LOADS if PRESETS[name].window_s(k) == hours * 3600.0), "-")
                row = {"preset": name, "load": load, "window_h": hours, "policy": policy}
                row["seeds"] = args.seeds
                for key in ("err", "mpt_min", "utilisation", "throughput_per_h"):
                    values = [getattr(m, key) for m in runs]
                    row[key] = statistics.mean(values)
                    row[key + "_std"] = statistics.stdev(values) if len(values) > 1 else 0.0
                rows.append(row)
                print(json.dumps(row), flush=True)
    print("\n| preset | load | window h | policy | ERR % | MPT min | utilisation % | tasks/h |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        err = f"{100 * r['err']:.1f} ± {100 * r['err_std']:.1f}"
        mpt = f"{r['mpt_min']:.2f} ± {r['mpt_min_std']:.2f}"
        util = f"{100 * r['utilisation']:.1f} ± {100 * r['utilisation_std']:.1f}"
        print(
            f"| {r['preset']} | {r['load']} | {r['window_h']:.2f} | {r['policy']} | {err} | {mpt} "
            f"| {util} "
            f"| {r['throughput_per_h']:.0f} |"
        )


if __name__ == "__main__":
    main()
