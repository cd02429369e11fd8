"""``benchmarks.perf.predictors`` at a tiny size: it runs, and its table and JSON have the columns
(no timing is asserted), and which clock each `--clock` reads."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.perf import predictors as perf_predictors


def test_random_dataset__poisson_counts_and_sparse_non_negative_adjacency() -> None:
    ds = perf_predictors.random_dataset(30, 50, 3600.0, neighbours=4, seed=1)
    assert ds.counts.shape == (50, 30) and ds.interval_s == 3600.0
    assert np.all(ds.counts >= 0) and np.all(ds.counts == np.round(ds.counts))
    assert ds.adjacency is not None
    assert np.all(ds.adjacency >= 0) and np.all(np.diag(ds.adjacency) == 0)
    assert 0 < np.count_nonzero(ds.adjacency) < 30 * 30 / 2
    again = perf_predictors.random_dataset(30, 50, 3600.0, neighbours=4, seed=1)
    np.testing.assert_array_equal(ds.counts, again.counts)


def test_main__tiny_run_prints_the_table_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "perf.json"
    tiny = ["--sectors", "4", "--frames", "280", "--models", "stgcn", "--epochs", "1"]
    perf_predictors.main([*tiny, "--clock", "cpu", "--json", str(out)])
    lines = capsys.readouterr().out.strip().splitlines()
    header = [cell.strip() for cell in lines[0].strip("|").split("|")]
    assert header == list(perf_predictors.COLUMNS)
    cells = [cell.strip() for cell in lines[2].strip("|").split("|")]
    assert cells[:2] == ["4", "stgcn"] and float(cells[2]) > 0 and float(cells[4]) > 0
    assert cells[5] == "64"  # 4 sectors: the whole batch in one pass
    (row,) = json.loads(out.read_text())
    assert row["model"] == "stgcn" and row["epochs"] == 1 and row["clock"] == "cpu"
    assert row["s/epoch"] > 0 and row["peak MiB"] > 0 and not row["scaled"]
    assert row["micro_batch_size"] == 64
    # the floor: products of a training step and a forecast per window, over the GEMM speed
    assert 0 < row["eval_gflop_per_window"] < row["train_gflop_per_window"]
    epoch = row["windows"] * row["train_gflop_per_window"]
    assert epoch < row["gflop/epoch"] < epoch + row["windows"] * row["eval_gflop_per_window"]
    assert row["floor s"] == pytest.approx(row["gflop/epoch"] / row["gemm_peak_gflops"])
    assert float(cells[9]) == pytest.approx(row["floor s"], abs=0.006)


def test_help__exits_cleanly(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        perf_predictors.main(["--help"])
    assert stop.value.code == 0
    assert "--train-windows" in capsys.readouterr().out


@pytest.mark.parametrize("clock, expected", [("wall", 5.0), ("cpu", 2.0)])
def test_measure__clock_picks_the_trainers_wall_or_cpu_epochs(
    clock: str, expected: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The two clocks read different fields of the fit's report (here 5 s of wall time and 2 s
    of CPU time an epoch), so a swap or a fallback to the wall clock shows."""
    import dataclasses

    from predictors.neural import NeuralPredictor

    fit = NeuralPredictor.fit

    def timed_fit(self, *args, **kwargs):
        report = fit(self, *args, **kwargs)
        return dataclasses.replace(
            report, seconds_per_epoch=(5.0, 9.0, 5.0), cpu_seconds_per_epoch=(2.0, 1.0, 2.0)
        )

    monkeypatch.setattr(NeuralPredictor, "fit", timed_fit)
    worker = ["--worker", "stgcn", "--worker-sectors", "4", "--frames", "280", "--epochs", "1"]
    args = perf_predictors.parse_args([*worker, "--clock", clock])
    row = perf_predictors.measure(args)
    assert row["s/epoch"] == expected  # the median of the three epochs, unscaled
    assert row["clock"] == clock and not row["scaled"]
