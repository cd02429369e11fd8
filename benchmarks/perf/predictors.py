"""Seconds per training epoch and peak memory of the learned predictors, on one torch thread.

``python -m benchmarks.perf.predictors [--sectors 24 700] [--frames 750] [--interval-s 3600]
[--models stgcn tdtgcn ...] [--epochs 2] [--train-windows N] [--json OUT]``.

For every (sector count, model) pair a fresh subprocess (so that its peak RSS is its own):

1. builds a random data set: Poisson counts (a log-normal rate per sector), ``--frames`` frames
   of ``--interval-s`` seconds, and a random sparse non-negative adjacency (about
   ``--neighbours`` links per sector, Gaussian-kernel weights in (0, 1]), all from ``--seed``;
2. trains the model exactly as ``predictors.make(name).fit(dataset)`` does (default
   hyper-parameters, ``device="cpu"``, no checkpoints, no progress bar) for ``--epochs`` epochs
   with early stopping off, on ``torch.set_num_threads(1)``;
3. reports the **median of the epochs' seconds** as ``FitReport.seconds_per_epoch`` measures
   them (the training pass over every training window plus the validation loss), and the peak
   resident memory of the process (``getrusage(RUSAGE_SELF).ru_maxrss``), and the micro-batch
   the trainer chose (windows per forward/backward pass: a batch whose activations would pass
   ``TrainConfig.activation_budget_mb`` is split, so the peak follows the micro-batch).

4. counts the **floor**: the FLOPs of the matrix products and convolutions of one training
   step and one forecast per window (sparse operators by their non-zeros;
   :mod:`benchmarks.perf.flop_floor`), times the epoch's windows, over this core's square-product
   speed (``GFLOP/epoch`` and ``floor s``): the code's products alone cannot run faster on
   this core. What separates ``s/epoch`` from ``floor s`` is element-wise work, memory traffic
   and the products' lower speed on tall, thin shapes. It is the floor of the code, not of the
   maths: zeros stored dense, padding taps and products a backward pass recomputes are counted
   (see :mod:`benchmarks.perf.flop_floor`).

``--clock cpu`` reads the same epochs in CPU seconds of the process (the trainer's
``FitReport.cpu_seconds_per_epoch``, ``time.process_time``): on one thread that is the wall time
the epoch would take on an idle machine, and it is far less noisy on a shared one.

With ``--train-windows N`` only ``N`` training windows (and a proportional share of the
validation windows) are used, evenly spread (``TrainConfig.max_windows`` /
``max_val_windows``), and the seconds are scaled up to the full epoch by the window ratio: a
quicker estimate for big sizes (the table says ``scaled``). The table prints ``s/epoch``, the
ratio to Graph WaveNet's ``s/epoch`` measured in the same run, and the peak RSS in MiB.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.perf.flop_floor import gemm_peak_gflops, step_flops

LEARNED = ("stgcn", "graph-wavenet", "ddstgcn", "stsgcn", "d2stgnn", "tdtgcn")
REPO_ROOT = Path(__file__).resolve().parents[2]
COLUMNS = (
    "sectors",
    "model",
    "s/epoch",
    "vs graph-wavenet",
    "peak MiB",
    "micro-batch",
    "epochs",
    "windows",
    "GFLOP/epoch",
    "floor s",
)


def random_dataset(sectors: int, frames: int, interval_s: float, neighbours: int, seed: int) -> Any:
    """A random ``TaskFlowDataset``: Poisson counts and a sparse Gaussian-kernel adjacency.

    Args:
        sectors: Sectors ``N``.
        frames: Frames ``T``.
        interval_s: Frame length in seconds.
        neighbours: Mean links per sector (each drawn with probability ``neighbours / N``).
        seed: Seed of everything.

    Returns:
        The data set, counts # (frames, sectors), adjacency # (sectors, sectors).
    """
    from warehouse_env.flow.formats import TaskFlowDataset

    rng = np.random.default_rng(seed)
    rate = rng.lognormal(mean=0.5, sigma=0.8, size=sectors)  # (sectors,)
    counts = rng.poisson(rate[None, :], size=(frames, sectors)).astype(np.float32)
    p = min(1.0, neighbours / max(sectors - 1, 1))
    linked = rng.random((sectors, sectors)) < p  # (sectors, sectors)
    np.fill_diagonal(linked, False)
    weights = np.exp(-(rng.random((sectors, sectors)) ** 2) * 2.0)  # in (e^-2, 1]
    adjacency = np.where(linked, weights, 0.0).astype(np.float32)
    return TaskFlowDataset(
        name=f"random-{sectors}x{frames}",
        counts=counts,
        interval_s=interval_s,
        adjacency=adjacency,
    )


def measure(args: argparse.Namespace) -> dict[str, Any]:
    """One model at one size, in this process (the ``--worker`` mode). Returns its row."""
    import torch

    import predictors
    from predictors.data import split_bounds, window_starts

    torch.set_num_threads(1)
    dataset = random_dataset(
        args.worker_sectors, args.frames, args.interval_s, args.neighbours, args.seed
    )
    bounds = split_bounds(dataset.num_frames)
    full = {
        part: len(window_starts(dataset.num_frames, 12, 15, *bounds[part]))
        for part in ("train", "val")
    }
    options: dict[str, Any] = {
        "epochs": args.epochs,
        "patience": args.epochs + 1,  # no early stop: every epoch runs
        "device": "cpu",
        "progress": False,
        "seed": args.seed,
    }
    scale = 1.0
    if args.train_windows is not None and args.train_windows < full["train"]:
        used_val = max(1, round(full["val"] * args.train_windows / full["train"]))
        options["max_windows"] = args.train_windows
        options["max_val_windows"] = used_val
        scale = (full["train"] + full["val"]) / (args.train_windows + used_val)
    predictor = predictors.make(args.worker, **options)
    report = predictor.fit(dataset)
    # The trainer times every epoch on both clocks: wall, and CPU seconds of this process.
    epochs = report.cpu_seconds_per_epoch if args.clock == "cpu" else report.seconds_per_epoch
    seconds = statistics.median(epochs) * scale
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    train_flops, eval_flops = window_flops(
        predictor, dataset.num_sectors, report.micro_batch_size, args.seed
    )
    epoch_gflop = (full["train"] * train_flops + full["val"] * eval_flops) / 1e9
    peak_gflops = gemm_peak_gflops()
    return {
        "sectors": args.worker_sectors,
        "model": args.worker,
        "s/epoch": seconds,
        "epoch_seconds": list(epochs),
        "scaled": scale != 1.0,
        "clock": args.clock,
        "peak MiB": peak_kib / 1024.0,
        "epochs": report.epochs,
        "windows": full["train"],
        "parameters": report.num_parameters,
        "micro_batch_size": report.micro_batch_size,
        "train_gflop_per_window": train_flops / 1e9,
        "eval_gflop_per_window": eval_flops / 1e9,
        "gflop/epoch": epoch_gflop,
        "gemm_peak_gflops": peak_gflops,
        "floor s": epoch_gflop / peak_gflops,
    }


def window_flops(predictor: Any, sectors: int, windows: int, seed: int) -> tuple[float, float]:
    """FLOPs a window costs in products and convolutions: a training step, then a forecast.

    One training step (forward, the absolute error's mean plus any auxiliary loss, backward) and
    one no-grad forecast of the fitted model on ``windows`` random windows of ``sectors`` sectors
    (the trainer's micro-batch, so that per-batch work is shared as in training), divided by
    ``windows``.
    """
    import torch

    from predictors.train import as_output

    model = predictor.model
    shape = (windows, predictor.input_frames, sectors, predictor.spec.in_features)
    x = torch.randn(*shape, generator=torch.Generator().manual_seed(seed))

    def train_step() -> None:
        out = as_output(model(x))
        loss = out.mean.abs().mean()
        if out.aux_loss is not None:
            loss = loss + out.aux_loss
        loss.backward()

    def forecast() -> None:
        with torch.no_grad():
            model(x)

    model.train()
    train = step_flops(train_step)
    model.eval()
    return train / windows, step_flops(forecast) / windows


def run_one(args: argparse.Namespace, model: str, sectors: int) -> dict[str, Any]:
    """Runs :func:`measure` in a fresh subprocess and returns its row (or an error row)."""
    command = [
        sys.executable,
        "-m",
        "benchmarks.perf.predictors",
        "--worker",
        model,
        "--worker-sectors",
        str(sectors),
        "--frames",
        str(args.frames),
        "--interval-s",
        str(args.interval_s),
        "--epochs",
        str(args.epochs),
        "--neighbours",
        str(args.neighbours),
        "--seed",
        str(args.seed),
        "--clock",
        args.clock,
    ]
    if args.train_windows is not None:
        command += ["--train-windows", str(args.train_windows)]
    start = time.perf_counter()
    done = subprocess.run(
        command, capture_output=True, text=True, timeout=args.timeout, cwd=REPO_ROOT
    )
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["?"]
        return {"sectors": sectors, "model": model, "error": tail[0]}
    row: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    row["wall_s"] = time.perf_counter() - start
    return row


def markdown(rows: list[dict[str, Any]]) -> str:
    """The rows as a markdown table (columns :data:`COLUMNS`)."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for row in rows:
        if "error" in row:
            cells = [str(row["sectors"]), row["model"], "failed: " + row["error"]]
            cells += [""] * (len(COLUMNS) - len(cells))
        else:
            ratio = row.get("ratio")
            seconds = f"{row['s/epoch']:.2f}" + (" (scaled)" if row["scaled"] else "")
            cells = [
                str(row["sectors"]),
                row["model"],
                seconds,
                "" if ratio is None else f"{ratio:.2f}",
                f"{row['peak MiB']:.0f}",
                str(row.get("micro_batch_size", "")),
                str(row["epochs"]),
                str(row["windows"]),
                f"{row['gflop/epoch']:,.1f}",
                f"{row['floor s']:.2f}",
            ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--sectors", type=int, nargs="+", default=[24, 700])
    parser.add_argument("--frames", type=int, default=750)
    parser.add_argument("--interval-s", type=float, default=3600.0)
    parser.add_argument("--models", nargs="+", default=list(LEARNED), metavar="NAME")
    parser.add_argument("--epochs", type=int, default=2, help="epochs timed (median reported)")
    parser.add_argument(
        "--train-windows",
        type=int,
        default=None,
        help="use this many training windows and scale the time to the full epoch",
    )
    parser.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="epoch seconds: wall time (FitReport's) or CPU time of the process",
    )
    parser.add_argument("--neighbours", type=int, default=8, help="mean links per sector")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds per model")
    parser.add_argument("--json", default=None, metavar="OUT", help="write the rows here")
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--worker-sectors", type=int, default=0, help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.worker is not None:
        print(json.dumps(measure(args)), flush=True)
        return
    rows: list[dict[str, Any]] = []
    for sectors in args.sectors:
        group = []
        for model in args.models:
            group.append(run_one(args, model, sectors))
            print(json.dumps(group[-1]), file=sys.stderr, flush=True)  # progress
        base = next((r for r in group if r["model"] == "graph-wavenet" and "error" not in r), None)
        for row in group:
            if base is not None and "error" not in row:
                row["ratio"] = row["s/epoch"] / base["s/epoch"]
        rows.extend(group)
    print(markdown(rows))
    peaks = [r["gemm_peak_gflops"] for r in rows if "gemm_peak_gflops" in r]
    if peaks:
        print(
            f"\nfloor s: products and convolutions only, at {statistics.median(peaks):.0f} GFLOP/s "
            "(the median square float32 product of the workers, one thread)"
        )
    if args.json is not None:
        with open(args.json, "w", encoding="utf-8") as out:
            json.dump(rows, out, indent=2)


if __name__ == "__main__":
    main()
