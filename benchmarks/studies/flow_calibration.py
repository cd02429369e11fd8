"""The calibration table of the synthetic task-flow profiles: how predictable each one is.

``python -m benchmarks.studies.flow_calibration [--days 60] [--seed 0] [--profiles synthetic-tg ...]
[--flow wave|poisson] [--json OUT]`` generates each profile, fits ``flow-oracle`` (wave flow
only: it reads the generator), ``historical-average`` and ``last-value`` on the chronological
7:2:1 split, and prints, per profile, what the paper's Table II implies about its data and what
ours gives on the test part:

* the mean tasks per sector-frame (the paper's ``MAE / WMAPE``: about 1.7 on TG and JA, 2 on BB)
  and the share of sector-frames without a task;
* the WMAPE of the flow oracle, of historical-average and of last-value at horizons 3 and 15,
  and each baseline's WMAPE as a multiple of the oracle's at horizon 3.

The targets (DESIGN 3.3): oracle WMAPE at most 0.20 at horizon 3 and at most 0.55 at horizon 15;
both baselines at least 1.5x the oracle at horizon 3. A ``check`` column says which are met.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

import predictors
from predictors.data import split_bounds
from warehouse_env.flow.profiles import FLOWS, PROFILES, generate_dataset

HORIZONS = (3, 15)
ORACLE_H3_MAX = 0.20
ORACLE_H15_MAX = 0.55
BASELINE_RATIO_MIN = 1.5
MODELS = ("flow-oracle", "historical-average", "last-value")


def calibrate(name: str, days: float, seed: int, flow: str = "wave") -> dict[str, Any]:
    """The calibration figures of one profile (see the module docstring)."""
    data = generate_dataset(name, days=days, seed=seed, flow=flow)  # type: ignore[arg-type]
    lo, hi = split_bounds(data.num_frames)["test"]
    test = data.counts[lo:hi]
    row: dict[str, Any] = {
        "profile": name,
        "flow": flow,
        "days": days,
        "seed": seed,
        "mean_per_sector_frame": float(test.mean()),
        "zero_share": float((test == 0).mean()),
        "wmape": {},
    }
    for model_name in MODELS:
        if model_name == "flow-oracle" and flow != "wave":
            continue
        model = predictors.make(model_name)
        model.fit(data)
        scores = predictors.evaluate(model, data, horizons=HORIZONS)
        row["wmape"][model_name] = {h: scores[h]["wmape"] for h in HORIZONS}
    oracle = row["wmape"].get("flow-oracle")
    if oracle is not None:
        ratios = {m: row["wmape"][m][3] / oracle[3] for m in MODELS[1:]}
        row["ratio_at_3"] = ratios
        row["targets_met"] = bool(
            oracle[3] <= ORACLE_H3_MAX
            and oracle[15] <= ORACLE_H15_MAX
            and all(r >= BASELINE_RATIO_MIN for r in ratios.values())
        )
    return row


def render(rows: list[dict[str, Any]]) -> str:
    """The calibration table as Markdown."""
    head = (
        "| profile | flow | mean / sector-frame | zero share | oracle H3 | oracle H15 | HA H3 "
        "| HA H15 | last-value H3 | last-value H15 | HA / oracle H3 | last / oracle H3 | "
        "targets |\n" + "|---" * 13 + "|"
    )
    lines = [head]

    def cell(row: dict[str, Any], model: str, h: int) -> str:
        scores = row["wmape"].get(model)
        return "-" if scores is None else f"{scores[h]:.3f}"

    for row in rows:
        ratio = row.get("ratio_at_3", {})
        met = row.get("targets_met")
        lines.append(
            f"| {row['profile']} | {row['flow']} | {row['mean_per_sector_frame']:.2f} | "
            f"{row['zero_share']:.2f} | {cell(row, 'flow-oracle', 3)} | "
            f"{cell(row, 'flow-oracle', 15)} | {cell(row, 'historical-average', 3)} | "
            f"{cell(row, 'historical-average', 15)} | {cell(row, 'last-value', 3)} | "
            f"{cell(row, 'last-value', 15)} | "
            + (f"{ratio['historical-average']:.2f}x | " if ratio else "- | ")
            + (f"{ratio['last-value']:.2f}x | " if ratio else "- | ")
            + ("-" if met is None else ("met" if met else "missed"))
            + " |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.flow_calibration",
        description="Calibration table of the synthetic task-flow profiles: mean, zero share and "
        "the WMAPE of flow-oracle, historical-average and last-value at horizons 3 and 15.",
    )
    parser.add_argument(
        "--days", type=float, default=60.0, help="days per profile (60, the default data set)"
    )
    parser.add_argument("--seed", type=int, default=0, help="generator seed (0)")
    parser.add_argument(
        "--profiles", nargs="+", default=sorted(PROFILES), choices=sorted(PROFILES), metavar="P"
    )
    parser.add_argument("--flow", choices=FLOWS, default="wave", help="task flow (wave)")
    parser.add_argument("--json", type=Path, help="also write the rows as JSON")
    args = parser.parse_args(argv)
    rows = [calibrate(name, args.days, args.seed, args.flow) for name in args.profiles]
    print(render(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
