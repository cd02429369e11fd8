"""Tests of the learning-curve study of Table II's fits (benchmarks/studies/fit_curves.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from benchmarks.studies.fit_curves import (
    best_by_epoch,
    cell_curves,
    curves_archive,
    draw_curves,
    fit_curves,
    main,
    summarise,
    summary_table,
)
from benchmarks.tables.cells import predict_checkpoint_folder
from benchmarks.tables.store import cell_key


def _row(
    predictor: str,
    seed: int,
    val: list[float | None] | None,
    train: list[float | None] | None = None,
    dataset: str = "synthetic-ja",
    epochs: int | None = None,
    budget: int = 200,
) -> dict:
    """A stored Table II cell; ``budget`` its epoch cap (another budget, another run)."""
    config = {"kind": "predict", "dataset": dataset, "flow": "wave", "days": 60.0,
              "epochs": budget, "max_windows": 4000, "patience": 8, "seed": 0,
              "train_seed": seed, "predictor": predictor}  # fmt: skip
    metrics: dict = {"h3": {"mae": 0.1, "rmse": 0.1, "wmape": 0.3}, "stopped": "early stopping"}
    metrics["epochs_run"] = epochs if epochs is not None else len(val or [])
    if val is not None:
        metrics.update(val_loss=val, train_loss=train or [v + 0.1 for v in val if v is not None])
        finite = [v for v in val if v is not None]
        metrics["best_epoch"] = 1 + val.index(min(finite))
    return {"key": cell_key(config), "config": config, "metrics": metrics}


def _save_train_state(path: Path, train: list[float], val: list[float]) -> None:
    """A ``last.pt`` of a run, as the trainer writes it, with these curves."""
    import torch

    from predictors.base import FORMAT_VERSION

    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(
        {"format_version": FORMAT_VERSION, "kind": "train-state", "name": "tdtgcn",
         "config": {}, "signature": {}, "state": {}, "train_loss": train, "val_loss": val},
        path,
    )  # fmt: skip


def test_best_by_epoch__is_the_lowest_loss_so_far_and_none_past_the_runs_end() -> None:
    val = [0.5, 0.4, 0.45, 0.3]
    assert best_by_epoch(val, 1) == 0.5
    assert best_by_epoch(val, 3) == 0.4  # the rise at epoch 3 does not count
    assert best_by_epoch(val, 4) == 0.3
    assert best_by_epoch(val, 5) is None  # stopped before epoch 5
    with pytest.raises(ValueError, match="epoch must be >= 1"):
        best_by_epoch(val, 0)


def test_best_by_epoch__a_nan_epoch_is_never_the_best() -> None:
    nan = float("nan")
    assert best_by_epoch([nan, 0.3], 2) == 0.3 and best_by_epoch([0.3, nan], 2) == 0.3
    assert best_by_epoch([nan, 0.3], 1) is None  # no finite epoch yet


def test_fit_curves__fits_of_two_budgets_are_never_mixed() -> None:
    rows = [_row("tdtgcn", 0, [0.5, 0.3]), _row("tdtgcn", 0, [0.9, 0.8], budget=3)]
    with pytest.raises(ValueError, match="under 2 training budgets; pick one with --budget"):
        fit_curves(rows, Path("unused"), "synthetic-ja")
    fits, _, title = fit_curves(rows, Path("unused"), "synthetic-ja", budget="200 epochs")
    assert "200 epochs" in title and [f["val_loss"] for f in fits] == [[0.5, 0.3]]
    fits, _, title = fit_curves(rows, Path("unused"), "synthetic-ja", budget="3 epochs")
    assert [f["val_loss"] for f in fits] == [[0.9, 0.8]]
    with pytest.raises(ValueError, match="no learned cell of 'synthetic-bb'"):
        fit_curves(rows, Path("unused"), "synthetic-bb")


def test_summarise__a_stored_null_loss_reads_as_nan_and_counts_nowhere() -> None:
    fits, _, _ = fit_curves(
        [_row("a", 0, [None, 0.4, 0.5], train=[None, 0.5, 0.45])], Path("unused"), "synthetic-ja"
    )
    assert math.isnan(fits[0]["val_loss"][0])
    (entry,) = summarise(fits, [1, 2])
    assert entry["best_val_at_1"] is None and entry["train_at_1"] is None
    assert entry["best_val_at_2"] == (pytest.approx(0.4), 0.0, 1)
    assert entry["best_val"] == (pytest.approx(0.4), 0.0, 1)


def test_summarise__means_over_seeds_at_equal_epochs_with_hand_computed_intervals() -> None:
    fits, _, _ = fit_curves(
        [
            _row("a", 0, [0.5, 0.4, 0.45], train=[0.6, 0.5, 0.4]),
            _row("a", 1, [0.6, 0.3, 0.35, 0.2], train=[0.7, 0.4, 0.3, 0.2]),
            _row("b", 0, [0.3, 0.25]),
        ],
        Path("unused"),
        "synthetic-ja",
    )
    entries = summarise(fits, [2, 4])
    assert [e["predictor"] for e in entries] == ["b", "a"]  # by the best loss by epoch 2
    a = entries[1]
    mean, half, n = a["best_val_at_2"]
    # (0.4 + 0.3) / 2; half-width t(0.975, 1) * sd / sqrt(2) = 12.706 * 0.07071 / 1.4142.
    assert mean == pytest.approx(0.35) and n == 2 and half == pytest.approx(0.6353, abs=1e-4)
    assert a["train_at_2"][0] == pytest.approx(0.45)
    assert a["best_val_at_4"] == (pytest.approx(0.2), 0.0, 1)  # one run reached epoch 4
    assert a["best_val"][0] == pytest.approx(0.3)  # (0.4 + 0.2) / 2
    assert a["best_epochs"] == (2, 4)
    assert entries[0]["best_val_at_4"] is None and entries[0]["train_at_4"] is None
    table = summary_table(entries, [2, 4])
    assert "| b | 0 | 0.2500 |" in table
    assert "0.2000 (1 of 2)" in table and "- (stopped before)" in table


def test_cell_curves__reads_an_older_cell_from_its_runs_checkpoint(tmp_path: Path) -> None:
    row = _row("tdtgcn", 0, None, epochs=3)
    assert cell_curves(row, tmp_path) is None  # no checkpoint there: no curves, no error
    folder = predict_checkpoint_folder(tmp_path, row["config"])
    _save_train_state(folder / "last.pt", [0.5, 0.4, 0.35], [0.45, 0.42, 0.43])
    curves = cell_curves(row, tmp_path)
    assert curves is not None
    assert curves["val_loss"] == [0.45, 0.42, 0.43] and curves["train_loss"] == [0.5, 0.4, 0.35]
    assert curves["source"] == str(folder / "last.pt")
    # A later run under the same key (another count of epochs) is not this cell's.
    _save_train_state(folder / "last.pt", [0.5, 0.4], [0.45, 0.42])
    with pytest.raises(ValueError, match=r"last\.pt'.*has 2 epochs, the cell ran 3"):
        cell_curves(row, tmp_path)
    (folder / "last.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=r"last\.pt.*corrupt"):
        cell_curves(row, tmp_path)


def test_cell_curves__a_cells_own_curves_win_and_a_statistical_cell_has_none() -> None:
    row = _row("stgcn", 0, [0.3, 0.2], train=[0.4, 0.3])
    assert cell_curves(row, Path("unused")) == {
        "train_loss": [0.4, 0.3], "val_loss": [0.3, 0.2], "source": "cell",
    }  # fmt: skip
    assert cell_curves(_row("last-value", 0, None, epochs=0), Path("unused")) is None


def test_fit_curves_command__writes_the_summary_and_the_plot_and_names_cells_without_curves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = [
        _row("tdtgcn", 0, [0.5, 0.3, 0.31]),
        _row("stgcn", 0, [0.6, 0.4]),
        _row("stgcn", 1, None, epochs=5),  # an older cell whose checkpoint is gone
        _row("last-value", 0, None, epochs=0),  # nothing trained: not a fit
        _row("tdtgcn", 0, [0.1], dataset="synthetic-bb"),  # another data set
    ]
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    out, plot = tmp_path / "curves.json", tmp_path / "curves.png"
    argv = ["--results", str(tmp_path), "--dataset", "synthetic-ja", "--at-epochs", "2"]
    assert main([*argv, "--out", str(out), "--plot", str(plot)]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("synthetic-ja (wave flow, 60 days, 200 epochs")
    assert "| tdtgcn | 0 | 0.3000 |" in captured.out
    assert "no curves for stgcn seed 1" in captured.err
    payload = json.loads(out.read_text())
    assert payload["budget"] in captured.out
    assert {e["predictor"]: e["best_val_at_2"] for e in payload["summary"]} == {
        "tdtgcn": [0.3, 0.0, 1], "stgcn": [0.4, 0.0, 1],
    }  # fmt: skip
    assert [(f["predictor"], f["train_seed"]) for f in payload["fits"]] == [
        ("stgcn", 0), ("tdtgcn", 0),
    ]  # fmt: skip
    assert plot.stat().st_size > 1000
    with pytest.raises(SystemExit):
        main(["--results", str(tmp_path / "nowhere"), "--dataset", "synthetic-ja"])
    assert "no results store" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--results", str(tmp_path), "--dataset", "synthetic-tg"])
    assert "no learned cell of 'synthetic-tg'" in capsys.readouterr().err
    # Only cells without curves: the error names them and says why.
    (tmp_path / "results.jsonl").write_text(json.dumps(rows[2]) + "\n")
    with pytest.raises(SystemExit):
        main(["--results", str(tmp_path), "--dataset", "synthetic-ja"])
    assert "no curves for stgcn seed 1: stored before the cells" in capsys.readouterr().err


def test_fit_curves_command__an_earlier_out_keeps_older_cells_curves_for_a_store_copied_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # An older cell (no curves of its own) whose checkpoint is in its run folder, beside a cell
    # with its curves.
    older, newer = _row("tdtgcn", 0, None, epochs=3), _row("stgcn", 0, [0.6, 0.4])
    run, copy = tmp_path / "run", tmp_path / "copy"
    for folder in (run, copy):
        folder.mkdir()
        (folder / "results.jsonl").write_text(json.dumps(older) + "\n" + json.dumps(newer) + "\n")
    checkpoint = predict_checkpoint_folder(run, older["config"])
    _save_train_state(checkpoint / "last.pt", [0.5, 0.4, 0.35], [0.45, 0.4200004, 0.43])
    out = tmp_path / "curves.json"
    argv = ["--dataset", "synthetic-ja", "--at-epochs", "2"]
    assert main(["--results", str(run), *argv, "--out", str(out)]) == 0
    from_run = capsys.readouterr().out.split("wrote ")[0]
    fits = json.loads(out.read_text())["fits"]
    assert [(f["predictor"], f["key"]) for f in fits] == [
        ("stgcn", newer["key"]), ("tdtgcn", older["key"]),
    ]  # fmt: skip
    assert fits[1]["val_loss"] == [0.45, 0.4200004, 0.43]  # kept at full precision
    # The store copied alone: without the earlier --out the older cell has no curves.
    assert main(["--results", str(copy), *argv]) == 0
    assert "no curves for tdtgcn seed 0" in capsys.readouterr().err
    assert main(["--results", str(copy), *argv, "--curves-from", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out == from_run and not captured.err
    archive = curves_archive(out)
    assert archive[older["key"]]["source"] == str(out)
    assert archive[older["key"]]["train_loss"] == [0.5, 0.4, 0.35]
    # A curve of another length than the cell's epochs is another run's: refused, named.
    stale = {older["key"]: {**archive[older["key"]], "val_loss": [0.45, 0.42]}}
    with pytest.raises(ValueError, match=r"curves\.json'.*has 2 epochs, the cell ran 3"):
        cell_curves(older, copy, stale)
    # Written over its own --curves-from, the file would lose the fits not read now: refused.
    only = ["--predictors", "stgcn", "--curves-from", str(out), "--out", str(out)]
    with pytest.raises(SystemExit):
        main(["--results", str(copy), *argv, *only])
    refused = capsys.readouterr()
    assert "1 of its fits are not among the fits read now" in refused.err
    assert refused.out == ""  # refused before any table is printed
    assert [f["key"] for f in json.loads(out.read_text())["fits"]] == [newer["key"], older["key"]]
    before = out.read_text()
    assert main(["--results", str(copy), *argv, "--curves-from", str(out), "--out", str(out)]) == 0
    capsys.readouterr()
    assert out.read_text() == before  # rewritten whole and the same
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy", "curves.json", "run"]
    # A cell's own curves and its checkpoint win over the archive.
    assert cell_curves(older, run, archive)["source"] == str(checkpoint / "last.pt")
    assert cell_curves(newer, copy, {newer["key"]: archive[older["key"]]})["source"] == "cell"


def test_fit_curves_command__a_failed_write_leaves_the_earlier_curves_file_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = [_row("tdtgcn", 0, [0.5, 0.3]), _row("stgcn", 0, [0.6, 0.4])]
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp_path / "curves.json"
    argv = ["--results", str(tmp_path), "--dataset", "synthetic-ja", "--at-epochs", "2"]
    assert main([*argv, "--out", str(out)]) == 0
    before = out.read_bytes()
    (tmp_path / "results.jsonl").write_text(
        "".join(json.dumps(r) + "\n" for r in [*rows, _row("tdtgcn", 1, [0.4, 0.2])])
    )
    import warehouse_env.files

    def rename_fails(src: str, dst: str) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(warehouse_env.files.os, "replace", rename_fails)
    with pytest.raises(OSError, match="No space left"):
        main([*argv, "--curves-from", str(out), "--out", str(out)])
    capsys.readouterr()

    assert out.read_bytes() == before  # the only copy of older curves survives, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curves.json", "results.jsonl"]


def test_curves_archive__names_the_file_and_the_fit_it_cannot_read(tmp_path: Path) -> None:
    path = tmp_path / "curves.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match=r"curves file .*curves\.json' is unreadable"):
        curves_archive(path)
    path.write_text(json.dumps({"summary": []}))
    with pytest.raises(ValueError, match="not an --out of this command"):
        curves_archive(path)
    path.write_text(json.dumps({"fits": [{"key": "a", "val_loss": [0.1]}, {"val_loss": [0.2]}]}))
    with pytest.raises(ValueError, match="fit 1 has no cell key"):
        curves_archive(path)
    path.write_text(json.dumps([{"key": "a", "val_loss": [0.1]}]))
    with pytest.raises(ValueError, match="not an --out of this command"):
        curves_archive(path)
    path.write_text(json.dumps({"fits": [{"key": "a", "train_loss": [0.1]}]}))
    with pytest.raises(ValueError, match="fit 0 has no val_loss"):
        curves_archive(path)
    path.write_text(json.dumps({"fits": [{"key": "a", "val_loss": ["x"]}]}))
    with pytest.raises(ValueError, match="fit 0: a loss curve is not a list of numbers"):
        curves_archive(path)
    with pytest.raises(ValueError, match="is unreadable"):
        curves_archive(tmp_path / "missing.json")


def test_draw_curves__one_line_per_fit_one_colour_and_legend_entry_per_predictor() -> None:
    from benchmarks.plots import pyplot

    fits = [
        {"predictor": "tdtgcn", "val_loss": [0.5, 0.3, 0.31]},
        {"predictor": "stgcn", "val_loss": [0.6, 0.4]},
        {"predictor": "tdtgcn", "val_loss": [0.45, 0.35, math.nan, 0.33]},
    ]
    plt = pyplot()
    fig, ax = plt.subplots()
    try:
        draw_curves(ax, fits, "synthetic-ja: validation loss per epoch")
        lines = ax.get_lines()
        assert [list(line.get_ydata()) for line in lines][:2] == [[0.5, 0.3, 0.31], [0.6, 0.4]]
        third = list(lines[2].get_ydata())  # its NaN epoch is drawn as a gap, kept in place
        assert third[:2] + third[3:] == [0.45, 0.35, 0.33] and math.isnan(third[2])
        assert [list(line.get_xdata()) for line in lines] == [[1, 2, 3], [1, 2], [1, 2, 3, 4]]
        assert lines[0].get_color() == lines[2].get_color() != lines[1].get_color()
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["tdtgcn", "stgcn"]
        # The finite losses sorted: 0.3, 0.31, 0.33, 0.35, 0.4, 0.45, 0.5, 0.6; the median
        # taken is the 5th, 0.4: from 0.3 - 0.005 to 0.3 + 4 * (0.4 - 0.3) + 0.01.
        assert ax.get_ylim() == pytest.approx((0.295, 0.71))
        assert ax.get_title() == "synthetic-ja: validation loss per epoch"
    finally:
        plt.close(fig)
