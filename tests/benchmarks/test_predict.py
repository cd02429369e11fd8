"""``warehouse-bench predict`` through ``add_predict_parser`` / ``run_predict``."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from benchmarks.predict import add_predict_parser, run_predict

torch.set_num_threads(1)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="warehouse-bench")
    add_predict_parser(parser.add_subparsers(dest="command", required=True))
    return parser


def test_predict_cli__json_has_every_model_and_horizon(tmp_path, capsys) -> None:
    args = _parser().parse_args(
        [
            "predict",
            "--dataset", "synthetic-bb",
            "--days", "2",
            "--models", "zero,historical-average,stgcn",
            "--epochs", "1",
            "--max-windows", "64",
            "--max-eval-windows", "200",
            "--seed", "0",
            "--out", str(tmp_path),
            "--json",
        ]
    )  # fmt: skip
    assert args.func is run_predict
    assert run_predict(args) == 0
    captured = capsys.readouterr()
    payload = json.loads(captured.out)
    assert list(payload) == ["zero", "historical-average", "stgcn"]
    assert list(payload["zero"]) == ["3", "5", "10", "15"]
    assert payload["zero"]["3"]["wmape"] == 1.0
    assert set(payload["stgcn"]["15"]) == {"mae", "rmse", "wmape"}
    assert "parameters" in captured.err and "h=15" in captured.err
    assert re.search(r"stgcn: .* fit [0-9.]+ s \([0-9.]+ CPU s of training\)", captured.err)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["models"]["stgcn"]["num_parameters"] > 0
    assert saved["models"]["stgcn"]["seconds_per_epoch"] > 0
    assert saved["models"]["stgcn"]["train_seconds"] > 0
    assert saved["models"]["stgcn"]["train_cpu_seconds"] > 0
    assert saved["models"]["stgcn"]["micro_batch_size"] == 64  # 6 sectors: one pass per batch
    assert (tmp_path / "flow.png").stat().st_size > 1000
    assert (tmp_path / "checkpoints" / "stgcn" / "best.pt").is_file()


def _tiny_stgcn_run(tmp_path: Path, *extra: str) -> dict:
    """``predict`` with one STGCN epoch on a day of synthetic-bb plus ``extra``; metrics.json."""
    args = _parser().parse_args(
        [
            "predict", "--dataset", "synthetic-bb", "--days", "1", "--models", "stgcn",
            "--epochs", "1", "--max-windows", "32", "--max-eval-windows", "50",
            *extra, "--out", str(tmp_path),
        ]
    )  # fmt: skip
    assert run_predict(args) == 0
    return json.loads((tmp_path / "metrics.json").read_text())


def test_predict_cli__activation_budget_splits_batches_and_says_so(tmp_path, capsys) -> None:
    saved = _tiny_stgcn_run(tmp_path, "--activation-budget-mb", "0.5")
    micro = saved["models"]["stgcn"]["micro_batch_size"]
    assert 1 <= micro < 64
    captured = capsys.readouterr()
    assert f"micro-batches of {micro}" in captured.out + captured.err


def test_predict_cli__table_without_json_and_custom_horizons(tmp_path, capsys) -> None:
    args = _parser().parse_args(
        ["predict", "--dataset", "synthetic-ja", "--days", "1", "--models", "last-value",
         "--horizons", "1,2", "--out", str(tmp_path)]
    )  # fmt: skip
    assert run_predict(args) == 0
    out = capsys.readouterr().out
    assert "h=1" in out and "h=2" in out and "last-value" in out
    assert json.loads((tmp_path / "metrics.json").read_text())["settings"]["horizons"] == [1, 2]


def test_predict_cli__bad_arguments_fail_clearly(tmp_path, capsys) -> None:
    parser = _parser()
    with pytest.raises(ValueError, match="unknown nope"):
        run_predict(parser.parse_args(["predict", "--dataset", "synthetic-bb", "--models", "nope"]))
    with pytest.raises(ValueError, match="at most 15"):
        run_predict(
            parser.parse_args(["predict", "--dataset", "synthetic-bb", "--horizons", "3,20"])
        )
    with pytest.raises(ValueError, match="does not exist"):
        run_predict(
            parser.parse_args(
                ["predict", "--dataset", str(tmp_path / "x.npz"), "--out", str(tmp_path)]
            )
        )
    with pytest.raises(SystemExit):
        parser.parse_args(["predict", "--dataset", "synthetic-bb", "--horizons", "a,b"])
    assert "--horizons" in capsys.readouterr().err
    for bad in ("0", "-5", "nan", "lots"):
        with pytest.raises(SystemExit):
            parser.parse_args(
                ["predict", "--dataset", "synthetic-bb", "--activation-budget-mb", bad]
            )
        err = capsys.readouterr().err
        assert "--activation-budget-mb" in err and "or 'none' (never split)" in err


def test_predict_cli__activation_budget_none_never_splits() -> None:
    parser = _parser()
    for text, budget in (("none", None), ("None", None), ("256", 256.0)):
        args = parser.parse_args(
            ["predict", "--dataset", "synthetic-bb", "--activation-budget-mb", text]
        )
        assert args.activation_budget_mb == budget
    default = parser.parse_args(["predict", "--dataset", "synthetic-bb"])
    assert default.activation_budget_mb == 640.0


# ------------------------------------------------------------------- any data set


def _save(path: Path, interval_s: float | None, frames: int = 300, sectors: int = 3) -> str:
    """An external ``.npz`` of Poisson counts, with ``interval_s`` unless it is None."""
    counts = np.random.default_rng(0).poisson(3.0, size=(frames, sectors)).astype(np.float32)
    if interval_s is None:
        np.savez(path, counts=counts)
    else:
        np.savez(path, counts=counts, interval_s=np.float64(interval_s))
    return str(path)


def test_predict_cli__unfittable_model_is_skipped_with_its_reason_and_the_others_written(
    tmp_path, capsys
) -> None:
    data = _save(tmp_path / "weekly.npz", 604800.0)
    args = _parser().parse_args(
        ["predict", "--dataset", data, "--models", "zero,seasonal-naive,historical-average",
         "--out", str(tmp_path / "out"), "--json"]
    )  # fmt: skip
    assert run_predict(args) == 0
    captured = capsys.readouterr()
    reason = (
        "frames of 604800 s are longer than a day, so there is no day-ago frame; it needs "
        "frames of at most 5760 s (a day of at least 15 frames, the horizon)"
    )
    payload = json.loads(captured.out)
    assert list(payload) == ["zero", "seasonal-naive", "historical-average"]
    assert payload["seasonal-naive"] == {"skipped": reason}
    assert set(payload["historical-average"]["15"]) == {"mae", "rmse", "wmape"}
    assert f"seasonal-naive: skipped: {reason}" in captured.err
    saved = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert list(saved["metrics"]) == ["zero", "historical-average"]
    assert saved["models"]["seasonal-naive"] == {"skipped": reason}
    assert "skipped 1 of 3 models: seasonal-naive" in captured.err


def test_predict_cli__every_model_failing_exits_non_zero_with_the_reasons(tmp_path, capsys) -> None:
    from benchmarks.cli import main

    data = _save(tmp_path / "short.npz", 604800.0, frames=200)
    status = main(
        ["predict", "--dataset", data, "--models", "zero,seasonal-naive",
         "--out", str(tmp_path / "out")]
    )  # fmt: skip
    assert status == 2
    err = capsys.readouterr().err
    assert "warehouse-bench predict: error: no model could be fitted on 'short': zero: " in err
    assert "needs 27 (at least 270 frames in all)" in err
    assert "; seasonal-naive: frames of 604800 s are longer than a day" in err
    saved = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert set(saved["models"]) == {"zero", "seasonal-naive"} and saved["metrics"] == {}


def test_predict_cli__required_series_length_follows_the_horizons(tmp_path, capsys) -> None:
    data = _save(tmp_path / "daily.npz", 86400.0, frames=150)
    parser = _parser()
    with pytest.raises(ValueError, match=r"no model could be fitted on 'daily': zero: .*needs 27"):
        run_predict(parser.parse_args(
            ["predict", "--dataset", data, "--models", "zero", "--out", str(tmp_path / "a")]
        ))  # fmt: skip
    capsys.readouterr()
    args = parser.parse_args(
        ["predict", "--dataset", data, "--models", "zero,last-value,historical-average,stgcn",
         "--horizons", "1", "--epochs", "1", "--out", str(tmp_path / "b"), "--json"]
    )  # fmt: skip
    assert run_predict(args) == 0
    captured = capsys.readouterr()
    payload = json.loads(captured.out)
    assert list(payload) == ["zero", "last-value", "historical-average", "stgcn"]
    assert all(list(per) == ["1"] for per in payload.values())
    assert "forecasting 1 frames" in captured.err
    assert "historical-average: day-of-week bins (7 cells), chosen for 86400 s frames" in (
        captured.err
    )
    saved = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert saved["settings"]["horizon_frames"] == 1
    assert saved["models"]["historical-average"]["description"] == (
        "day-of-week bins (7 cells), chosen for 86400 s frames"
    )


def test_predict_cli__interval_s_states_the_frame_length(tmp_path, capsys) -> None:
    parser = _parser()
    bare = _save(tmp_path / "bare.npz", None)
    with pytest.raises(ValueError, match=r"bare.npz: no 'interval_s' key, .*--interval-s"):
        run_predict(parser.parse_args(["predict", "--dataset", bare, "--out", str(tmp_path)]))
    stated = _save(tmp_path / "hourly.npz", 3600.0)
    with pytest.raises(
        ValueError, match=r"hourly.npz: the file's 'interval_s' is 3600 s but 1800 s was given"
    ):
        run_predict(parser.parse_args(
            ["predict", "--dataset", stated, "--interval-s", "1800", "--out", str(tmp_path)]
        ))  # fmt: skip
    csv = tmp_path / "hourly.csv"
    rows = [f"2026-01-05T{h:02d}:00:00,0,{h}" for h in range(24)]
    rows.insert(5, "2026-01-05T04:30:00,1,7")
    csv.write_text("timestamp,sector,count\n" + "\n".join(rows) + "\n")
    with pytest.raises(
        ValueError,
        match=r"hourly.csv line 7: timestamp 2026-01-05T04:30:00 is not on the grid "
        r"2026-01-05T00:00:00 \+ k \* 3600.0 s",
    ):
        run_predict(parser.parse_args(
            ["predict", "--dataset", str(csv), "--interval-s", "3600", "--out", str(tmp_path)]
        ))  # fmt: skip
    args = parser.parse_args(
        ["predict", "--dataset", bare, "--interval-s", "3600", "--models", "historical-average",
         "--out", str(tmp_path / "ok")]
    )  # fmt: skip
    assert run_predict(args) == 0
    out = capsys.readouterr().out
    assert "3600 s frames" in out
    assert "historical-average: hour-of-week bins (7 x 24 = 168 cells), chosen for 3600 s" in out
    with pytest.raises(SystemExit):
        parser.parse_args(["predict", "--dataset", bare, "--interval-s", "0"])
    assert "expected a positive number of seconds, got '0'" in capsys.readouterr().err


def test_predict_cli__defaults_follow_table2s_converged_protocol() -> None:
    default = _parser().parse_args(["predict", "--dataset", "synthetic-bb"])
    assert (default.epochs, default.patience, default.max_windows) == (200, 8, 4000)
    assert default.time_budget_s == 1800.0
    assert default.loss == "mae"  # Table II keeps the paper's loss


def test_predict_cli__loss_trains_the_learned_models_and_is_saved(tmp_path) -> None:
    saved = _tiny_stgcn_run(tmp_path, "--loss", "poisson")
    assert saved["settings"]["loss"] == "poisson"
    checkpoint = torch.load(tmp_path / "checkpoints" / "stgcn" / "best.pt", weights_only=False)
    assert checkpoint["config"]["loss"] == "poisson"


def test_predict_cli__option_reaches_the_model_and_its_training_from_the_registrys_defaults(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import benchmarks.predict
    from benchmarks.predict import Scored
    from predictors.base import FitReport

    seen: dict[str, object] = {}

    def fake_fit_and_score(model, dataset, config, horizons, **kwargs):
        seen["model"], seen["config"] = model, config
        empty = np.zeros((0, 15, dataset.num_sectors))
        return Scored(FitReport(model.name), 0.0, np.zeros(0, dtype=int), empty, empty, {})

    monkeypatch.setattr(benchmarks.predict, "fit_and_score", fake_fit_and_score)
    args = _parser().parse_args(
        [
            "predict", "--dataset", "synthetic-bb", "--days", "1", "--models", "tdtgcn",
            "--epochs", "7", "--option", "aux_weight=0", "--option", "mixture_components=1",
            "--train-seed", "2", "--out", str(tmp_path),
        ]
    )  # fmt: skip
    assert run_predict(args) == 0
    config, model = seen["config"], seen["model"]
    assert config.aux_weight == 0.0 and config.epochs == 7  # --option and predict's own flag
    assert config.mc_samples == 0  # the registry's TDTGCN setting, not TrainConfig's default 4
    assert model.model_config.mixture_components == 1
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["settings"]["options"] == {"aux_weight": 0, "mixture_components": 1}
    # Table II's training seeds: data of seed 0, training of seed 2.
    assert config.seed == 2
    assert (saved["settings"]["seed"], saved["settings"]["train_seed"]) == (0, 2)


def test_predict_cli__option_a_model_does_not_take_skips_it_and_own_flags_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    saved = _tiny_stgcn_run(tmp_path, "--models", "zero,stgcn", "--option", "input_frames=16")
    assert "input_frames" in saved["models"]["zero"]["skipped"]
    assert saved["models"]["stgcn"]["num_parameters"] > 0
    args = _parser().parse_args(
        ["predict", "--dataset", "synthetic-bb", "--option", "epochs=3", "--out", str(tmp_path)]
    )
    with pytest.raises(ValueError, match="--option epochs: predict sets it with --epochs"):
        run_predict(args)


def test_predict_cli__train_seed_repeats_a_table2_cell_bit_for_bit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``predict --train-seed S`` trains as Table II's cell of training seed S on the data of
    seed 0, so a study run with ``predict`` compares with the stored cells."""
    from benchmarks.cli import main
    from benchmarks.tables.store import ResultsStore

    tables = ["tables", "--table", "2", "--scale", "smoke", "--dataset-days", "2"]
    tables += ["--epochs", "1", "--windows", "32", "--profiles", "synthetic-bb"]
    tables += ["--predictors", "stgcn", "--train-seeds", "1", "--out", str(tmp_path / "t")]
    assert main([*tables, "--no-plots", "--no-progress"]) == 0
    (cell,) = [
        r for r in ResultsStore(tmp_path / "t" / "results.jsonl").rows()
        if r["config"]["predictor"] == "stgcn"
    ]  # fmt: skip
    capsys.readouterr()
    args = _parser().parse_args(
        [
            "predict", "--dataset", "synthetic-bb", "--days", "2", "--models", "stgcn",
            "--epochs", "1", "--max-windows", "32", "--max-eval-windows", "512",
            "--train-seed", "1", "--device", "cpu", "--threads", "1", "--json",
            "--out", str(tmp_path / "p"),
        ]
    )  # fmt: skip
    assert run_predict(args) == 0
    scored = json.loads(capsys.readouterr().out)["stgcn"]
    for h in (3, 5, 10, 15):
        assert scored[str(h)] == cell["metrics"][f"h{h}"]


def test_predict_cli__every_setting_its_flags_set_is_refused_as_an_option(tmp_path: Path) -> None:
    from benchmarks.predict import flag_training
    from benchmarks.predict_args import OWN_FLAGS

    args = _parser().parse_args(["predict", "--dataset", "synthetic-bb"])
    assert set(flag_training(args, tmp_path, progress=False)) | {"horizon"} == set(OWN_FLAGS)
