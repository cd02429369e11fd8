"""The RL example end to end (tiny budget) and the render command."""

from __future__ import annotations

import json
import tempfile
import warnings
from pathlib import Path

import pytest
from PIL import Image

from benchmarks.cli import main
from benchmarks.rl import train_ppo


def test_train_ppo__saves_a_model_that_simulate_can_evaluate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ppo_tiny"
    before = set(Path(tempfile.gettempdir()).glob("SB3-*"))
    report = train_ppo.main(
        [
            "--eval-max-steps",
            "150",
            "--timesteps",
            "128",
            "--n-steps",
            "64",
            "--tasks",
            "30",
            "--window-h",
            "0.05",
            "--out",
            str(out),
        ]
    )
    assert (tmp_path / "ppo_tiny.zip").exists() and (tmp_path / "ppo_tiny.json").exists()
    assert set(Path(tempfile.gettempdir()).glob("SB3-*")) == before  # no SB3 folder left in /tmp
    assert 0 <= report["ppo"]["tasks_delivered"] <= 30
    assert report["classic-km"]["tasks_delivered"] == 30  # the heuristic finishes in 150 steps
    capsys.readouterr()
    code = main(
        [
            "simulate",
            "--policy",
            f"ppo:{out}.zip",
            "--seed",
            "3",
            "--tasks",
            "30",
            "--window-h",
            "0.05",
            "--max-steps",
            "150",
            "--json",
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["policy"].startswith("ppo:") and result["tasks_total"] == 30
    assert 0.0 <= result["err"] <= 1.0


def test_simulate__ppo_model_for_another_fleet_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ppo_tiny"
    train_ppo.main(
        [
            "--eval-max-steps",
            "5",
            "--timesteps",
            "64",
            "--n-steps",
            "64",
            "--tasks",
            "30",
            "--window-h",
            "0.05",
            "--out",
            str(out),
        ]
    )
    capsys.readouterr()
    code = main(
        [
            "simulate",
            "--policy",
            f"ppo:{out}.zip",
            "--robots",
            "12",
            "--tasks",
            "30",
            "--window-h",
            "0.05",
            "--json",
        ]
    )
    assert code == 2
    assert "trained for 30 robots" in capsys.readouterr().err


def test_simulate__missing_ppo_model_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", "--policy", f"ppo:{tmp_path / 'none.zip'}", "--json"]) == 2
    assert "no PPO model" in capsys.readouterr().err


def test_render__writes_an_animated_gif(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "episode.gif"
    assert (
        main(
            [
                "render",
                "--preset",
                "small",
                "--steps",
                "20",
                "--every",
                "5",
                "--tasks",
                "100",
                "--window-h",
                "0.1",
                "--out",
                str(target),
                "--json",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 5
    with Image.open(target) as gif:
        assert gif.n_frames == 5 and gif.size[0] > 300


@pytest.mark.parametrize("flag", ["--steps", "--every", "--fps", "--max-open-tasks"])
def test_render__counts_below_one_are_refused_with_the_flag_named(
    flag: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--steps -5`` ended in an UnboundLocalError, ``--every 0`` would divide by zero."""
    target = tmp_path / "episode.gif"
    with pytest.raises(SystemExit) as stop:
        main(["render", "--preset", "small", flag, "0", "--out", str(target)])
    assert stop.value.code == 2 and not target.exists()
    assert f"argument {flag}: expected a whole number >= 1, got '0'" in capsys.readouterr().err


def test_render__a_map_file_at_a_named_load_uses_its_calibrated_window(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from benchmarks.studies.load_calibration import map_calibration
    from warehouse_env.world.warehouse import Warehouse

    built: list[int] = []
    from_file = Warehouse.from_file

    def spy(path: str, **kwargs):  # which grid moves the rendered map was built with
        built.append(kwargs.get("connectivity", 4))
        return from_file(path, **kwargs)

    monkeypatch.setattr(Warehouse, "from_file", staticmethod(spy))
    args = ["render", "--map", "warehouse_small", "--robots", "6", "--tasks", "60"]
    target = tmp_path / "map.gif"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # measured, not estimated: no warning
        code = main([*args, "--load", "light", "--steps", "4", "--out", str(target), "--json"])
    assert code == 0 and target.exists() and built == [4]
    window = json.loads(capsys.readouterr().out)["arrival_window_s"]
    calibration = map_calibration(from_file("warehouse_small"), 6, 60)  # now cached
    assert window == calibration.window_s("light")
    eight = ["--connectivity", "8", "--window-h", "0.1", "--steps", "2", "--out", str(target)]
    assert main([*args, *eight]) == 0 and built == [4, 8]  # --connectivity reaches the map
