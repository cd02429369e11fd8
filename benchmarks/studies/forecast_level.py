"""How well a predictor foresees an episode's task flow, in the terms Hybrid-KM acts on.

``python -m benchmarks.studies.forecast_level [--maps small middle large] [--seeds 10 11]
[--load moderate] [--predictors historical-average CHECKPOINT.pt ...] [--horizon 10]
[--stride 4] [--train-loss mse] [--predictor-option KEY=VALUE] [--json OUT]`` builds each
preset scenario, fits each predictor named on 7 days of the scenario's past (a ``.pt`` path is
loaded instead, as ``hybrid-km`` would use it; ``flow-oracle`` reads the scenario's wave flow,
the privileged bound), and
forecasts every ``stride``-th frame of the episode, while tasks are being published, from the
frames before it. Per map, seed and
predictor it prints the mean true and predicted task count per sector over the next ``horizon``
frames, their ratio (the forecast's **level**: below 1 it under-predicts, so Hybrid-KM's
expected-saving gate rarely opens; above 1 it sends robots that will not be needed), the
WMAPE of those sums and their correlation with the truth (the forecast's **shape**: which
sectors and moments are busy).

This is the measurement behind the README's reading of Table III: a predictor's gain under
Hybrid-KM follows its level as much as its WMAPE.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.cli_args import TRAIN_LOSSES
from predictors.metrics import wmape

HISTORY_DAYS = 7.0


def horizon_sums(counts: np.ndarray, frames: np.ndarray, horizon: int) -> np.ndarray:
    """Tasks per sector over the ``horizon`` frames from each of ``frames``.

    Args:
        counts: ``(frames, sectors)`` or ``(frames, sectors, features)`` (feature 0 is the
            count).
        frames: ``(F,)`` first frame of each window; each window must end inside ``counts``.
        horizon: Window length in frames.

    Returns:
        ``(F, sectors)`` float64.
    """
    counts = np.asarray(counts, dtype=np.float64)
    if counts.ndim == 3:
        counts = counts[..., 0]
    cumulative = np.vstack([np.zeros((1, counts.shape[1])), np.cumsum(counts, axis=0)])
    return cumulative[frames + horizon] - cumulative[frames]


def level_stats(truth: np.ndarray, predicted: np.ndarray) -> dict[str, float]:
    """Level and shape of a forecast against the truth, both ``(F, sectors)``.

    Returns:
        ``true_mean``, ``predicted_mean``, ``level`` (their ratio; NaN without tasks),
        ``wmape`` (``sum |pred - true| / sum true``; NaN without tasks) and ``correlation``
        (Pearson over all windows and sectors; NaN if either is constant).
    """
    truth = np.asarray(truth, dtype=np.float64)
    predicted = np.asarray(predicted, dtype=np.float64)
    if truth.shape != predicted.shape:
        raise ValueError(f"truth {truth.shape} and forecast {predicted.shape} differ in shape")
    total = float(truth.sum())
    nan = float("nan")
    flat_t, flat_p = truth.ravel(), predicted.ravel()
    constant = flat_t.std() == 0 or flat_p.std() == 0
    return {
        "true_mean": float(truth.mean()),
        "predicted_mean": float(predicted.mean()),
        "level": float(predicted.sum()) / total if total > 0 else nan,
        "wmape": wmape(truth, predicted) if total > 0 else nan,
        "correlation": nan if constant else float(np.corrcoef(flat_t, flat_p)[0, 1]),
    }


def measure(
    map_name: str,
    seed: int,
    load: str,
    predictor: str,
    horizon: int,
    stride: int,
    train_loss: str = "mse",
    options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One predictor on one scenario's episode: :func:`level_stats` plus what was measured
    (a learned predictor is fitted with ``train_loss``; ``options`` are more
    ``predictors.make`` keywords)."""
    from benchmarks.runs import FLOW_ORACLE, episode_counts, fitted_predictor
    from warehouse_env.sim.flow_forecast import FlowOracleForecaster
    from warehouse_env.sim.scenario import preset_scenario

    scenario = preset_scenario(map_name, seed=seed, load=load)
    past = scenario.history(HISTORY_DAYS)
    episode = episode_counts(scenario)  # (frames, sectors), with hours of tail after the tasks
    # Windows inside the publishing span only: the tail after the last task would dilute the
    # truth and make every forecast look too high.
    published = np.flatnonzero(episode.sum(axis=1))
    span = int(published[-1]) + 1 if len(published) else 0
    whole = past.extended(episode)
    frames = past.num_frames + np.arange(0, max(0, span - horizon + 1), stride)
    if not len(frames):
        raise ValueError(f"{map_name} seed {seed}: the episode is shorter than {horizon} frames")
    if predictor == FLOW_ORACLE:  # privileged: the scenario's own wave flow
        oracle = FlowOracleForecaster(scenario, horizon)
        mean = np.stack([oracle.predict(whole.slice_frames(0, int(f))).mean for f in frames])
    else:
        # as hybrid-km would get it
        model, _ = fitted_predictor(
            predictor, past, horizon, train_loss=train_loss, options=options
        )
        mean, _ = model.forecasts_at(whole, frames)  # (F, sectors, model horizon)
    predicted = mean[..., :horizon].sum(axis=-1)
    truth = horizon_sums(whole.counts, frames, horizon)
    return {
        "map": map_name,
        "seed": seed,
        "load": load,
        "predictor": predictor,
        **({"train_loss": train_loss} if train_loss != "mse" else {}),
        **({"options": dict(options)} if options else {}),
        "horizon": horizon,
        "windows": len(frames),
        **level_stats(truth, predicted),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", nargs="+", default=["small", "middle", "large"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[10, 11])
    parser.add_argument("--load", default="moderate", help="a named load (default moderate)")
    parser.add_argument(
        "--predictors",
        nargs="+",
        default=["historical-average"],
        help="registered names (fitted on the scenario's past) or .pt checkpoints",
    )
    parser.add_argument("--horizon", type=int, default=10, help="frames summed (default 10)")
    parser.add_argument("--stride", type=int, default=4, help="forecast every N-th frame")
    parser.add_argument(
        "--train-loss",
        choices=TRAIN_LOSSES,
        default="mse",
        help="loss a learned predictor is fitted with (default mse, as hybrid-km fits it)",
    )
    parser.add_argument(
        "--predictor-option",
        action="append",
        metavar="KEY=VALUE",
        help="a predictors.make keyword for every predictor named, repeatable: e.g. "
        "input_frames=24 (the window of a learned model or of moving-average)",
    )
    parser.add_argument("--json", help="also write the rows to this file")
    args = parser.parse_args(argv)
    if args.horizon < 1 or args.stride < 1:
        parser.error("--horizon and --stride must be at least 1")
    from benchmarks.cli_args import parse_options  # lazy, as the other studies import it

    try:
        options = parse_options(args.predictor_option)
    except ValueError as err:
        parser.error(str(err).replace("--option", "--predictor-option"))
    rows = []
    print("| map | seed | predictor | true | predicted | level | WMAPE | correlation |")
    print("|:---|---:|:---|---:|---:|---:|---:|---:|")
    for map_name in args.maps:
        for seed in args.seeds:
            for name in args.predictors:
                row = measure(
                    map_name,
                    seed,
                    args.load,
                    name,
                    args.horizon,
                    args.stride,
                    args.train_loss,
                    options,
                )
                rows.append(row)
                print(
                    f"| {map_name} | {seed} | {name} | {row['true_mean']:.3f} | "
                    f"{row['predicted_mean']:.3f} | {row['level']:.2f} | {row['wmape']:.3f} | "
                    f"{row['correlation']:.3f} |",
                    flush=True,
                )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
