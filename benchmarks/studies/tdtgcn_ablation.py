"""TDTGCN ablation: the full model and the model without each component, on one profile.

``python -m benchmarks.studies.tdtgcn_ablation --profile synthetic-bb --days 10 --epochs 3
--max-windows 800 --seed 0 [--flow wave|poisson] [--variants full "former spread"]`` trains
every variant (the full model, the model without each component, and ``former spread``: the full
model with the spread's NLL gradient reaching the mean, as before the audit of docs/tdtgcn.md)
with the same data, windows and seed and the registry's training settings, prints MAE and WMAPE
per horizon (with historical-average's WMAPE as the reference line and each variant's skill
against it, ``1 - WMAPE / WMAPE_HA``, at horizon 3), parameter counts and seconds per epoch,
then times one 29-sector forecast on CPU (20 calls, median). Keep ``--days`` at 10 or more so
that the test part falls on weekdays.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch

import predictors
from predictors.base import forecast_split
from predictors.data import load_dataset
from predictors.metrics import horizon_metrics
from predictors.neural import NeuralPredictor
from predictors.tdtgcn.config import ABLATION_FLAGS
from warehouse_env.flow.common import FLOWS
from warehouse_env.flow.formats import TaskFlowDataset


def forecast_latency_ms(sectors: int = 29, calls: int = 20) -> float:
    """Median wall time of one ``predict`` at ``sectors`` sectors (a briefly fitted model)."""
    counts = np.random.default_rng(0).poisson(0.6, size=(2000, sectors)).astype(np.float32)
    data = TaskFlowDataset(name=f"random-{sectors}", counts=counts, interval_s=30.0)
    model = predictors.make("tdtgcn", epochs=1, max_windows=32, max_val_windows=32, progress=False)
    model.fit(data)
    model.predict(data)
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        model.predict(data)
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="synthetic-bb")
    parser.add_argument("--days", type=float, default=10.0)
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--max-windows", type=int, default=800)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--flow", choices=FLOWS, default="wave")
    parser.add_argument("--out", default="results/tdtgcn/ablation.json")
    parser.add_argument(
        "--variants",
        nargs="*",
        metavar="NAME",
        help="a subset of the variants (default: all; none given: only the --reference models)",
    )
    parser.add_argument(
        "--reference",
        nargs="*",
        default=[],
        metavar="MODEL",
        help="other learned predictors trained and scored the same way (e.g. graph-wavenet+embed)",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = load_dataset(args.profile, days=args.days, seed=args.seed, flow=args.flow)
    variants: dict[str, dict[str, bool]] = {"full": {}}
    variants.update({f"no {flag[4:]}": {flag: False} for flag in ABLATION_FLAGS})
    variants["former spread"] = {"spread_trains_mean": True}
    if args.variants is not None:
        unknown = sorted(set(args.variants) - set(variants))
        if unknown:
            raise SystemExit(f"--variants: unknown {unknown}; the variants are {list(variants)}")
        variants = {name: variants[name] for name in args.variants}
    report: dict[str, object] = {"settings": vars(args)}
    baseline = predictors.make("historical-average")
    baseline.fit(data)
    _, y_true, y_pred = forecast_split(baseline, data, "test", max_windows=500)
    ha = horizon_metrics(y_true, y_pred, (3, 5, 10, 15))
    report["historical-average"] = {"metrics": {str(h): v for h, v in ha.items()}}
    print(
        f"{'historical-average':22s} WMAPE h3/15 {ha[3]['wmape']:.3f} / {ha[15]['wmape']:.3f}",
        flush=True,
    )
    runs = [(label, "tdtgcn", flags) for label, flags in variants.items()]
    runs += [(name, name, {}) for name in args.reference]
    for label, name, flags in runs:
        model = predictors.make(name, **flags)
        assert isinstance(model, NeuralPredictor)
        config = dataclasses.replace(  # the registry's settings (e.g. no MC dropout), resized
            model.train_config,
            epochs=args.epochs,
            max_windows=args.max_windows,
            max_val_windows=args.max_windows,
            seed=args.seed,
            progress=False,
            device="cpu",
        )
        fit = model.fit(data, config)
        _, y_true, y_pred = forecast_split(model, data, "test", max_windows=500)
        metrics = horizon_metrics(y_true, y_pred, (3, 5, 10, 15))
        report[label] = {
            "metrics": {str(h): v for h, v in metrics.items()},
            "params": fit.num_parameters,
            "s_per_epoch": fit.mean_epoch_seconds,
        }
        maes = " / ".join(f"{metrics[h]['mae']:.3f}" for h in (3, 5, 10, 15))
        skill = 1.0 - metrics[3]["wmape"] / ha[3]["wmape"]
        print(
            f"{label:22s} MAE h3/5/10/15 {maes}  WMAPE h3/15 {metrics[3]['wmape']:.3f} / "
            f"{metrics[15]['wmape']:.3f}  skill h3 {skill:+.3f}  {fit.num_parameters:,} params  "
            f"{fit.mean_epoch_seconds:.1f} s/epoch",
            flush=True,
        )
    report["latency_ms_29_sectors"] = forecast_latency_ms()
    print(f"one 29-sector forecast: {report['latency_ms_29_sectors']:.1f} ms (median of 20)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
