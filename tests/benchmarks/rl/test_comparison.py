"""The RL comparison: paired reductions against null-km and the share of oracle-km's gain."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.rl.comparison import comparison_rows, main, render
from benchmarks.tables.store import cell_key


def _row(policy: str, seed: int, mpt: float, **extra: object) -> dict:
    config = {"kind": "simulate", "map": "small", "seed": seed, "run": 0, "policy": policy, **extra}
    metrics = {"mpt_min": mpt, "mtr": 0.01, "err_pickup": 0.2, "err": 0.5}
    return {"key": cell_key(config), "config": config, "metrics": metrics}


ROWS = [
    _row("null-km", 0, 1.0),
    _row("null-km", 1, 2.0),
    _row("oracle-km", 0, 0.5, horizon=10),  # -50 % on both seeds
    _row("oracle-km", 1, 1.0, horizon=10),
    _row("oracle-km", 0, 0.1, horizon=5),  # another horizon: left out
    _row("residual-ppo:agent.zip", 0, 0.8),  # -20 %
    _row("residual-ppo:agent.zip", 1, 1.4),  # -30 %
]


def test_rl_comparison__paired_reduction_and_share_of_the_oracle_by_hand() -> None:
    records = {r["policy"]: r for r in comparison_rows(ROWS, "small", 10)}
    agent = records["residual-ppo:agent.zip"]
    assert agent["vs_null_pct"][0] == pytest.approx(25.0)  # mean of 20 % and 30 %
    # t(0.975, 1) x sd / sqrt(n), sd = sqrt(5² + 5²) = 7.07: 12.706 x 7.07 / 1.41 = 63.5
    assert agent["vs_null_pct"][1] == pytest.approx(12.706 * 50**0.5 / 2**0.5, rel=1e-3)
    assert agent["share_of_oracle"] == pytest.approx(0.5)
    assert records["oracle-km"]["vs_null_pct"] == (pytest.approx(50.0), 0.0)
    assert records["null-km"]["vs_null_pct"][0] == 0.0 and agent["n"] == 2
    assert "| residual-ppo:agent.zip | 1.10 ± " in render(list(records.values()), "small")


def test_rl_comparison__paired_reduction_against_dwell_km_by_hand() -> None:
    rows = [*ROWS, _row("dwell-km", 0, 0.9), _row("dwell-km", 1, 1.6)]
    records = {r["policy"]: r for r in comparison_rows(rows, "small", 10)}
    # agent 0.8 vs 0.9 (-11.1 %), 1.4 vs 1.6 (-12.5 %): mean 11.8 %
    expected = 100.0 * ((1 - 0.8 / 0.9) + (1 - 1.4 / 1.6)) / 2
    assert records["residual-ppo:agent.zip"]["vs_dwell_pct"][0] == pytest.approx(expected)
    assert records["dwell-km"]["vs_dwell_pct"] == (0.0, 0.0)
    assert comparison_rows(ROWS, "small", 10)[0]["vs_dwell_pct"] is None  # no dwell-km rows
    assert "MPT vs dwell-km (%)" in render(list(records.values()), "small")


def test_rl_comparison__cli_writes_markdown_and_learning_curves(tmp_path: Path) -> None:
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in ROWS))
    curve = tmp_path / "progress.csv"
    curve.write_text("timesteps,wall_s,mpt_min\n100,30,1.2\n200,60,0.9\n")
    assert main(["--results", str(tmp_path), "--curves", f"residual={curve}"]) == 0
    text = (tmp_path / "rl_comparison.md").read_text()
    assert "share of oracle-km's gain" in text and "| 50 % |" in text
    assert "residual: trained 200 steps in 1.0 min of wall time" in text
    assert (tmp_path / "learning_curves.png").read_bytes()[:4] == b"\x89PNG"


def test_rl_comparison__constant_hold_zero_plays_the_stored_null_km_episode() -> None:
    from benchmarks.rl.comparison import constant_hold_rows
    from benchmarks.runs import run_policy

    null = run_policy("small", "null-km", 3)
    config = {"kind": "simulate", "map": "small", "seed": 3, "run": 0, "load": "moderate"}
    stored = [{"config": {**config, "policy": "null-km"}, "metrics": null}]
    (held,) = constant_hold_rows(stored, "small", 0)
    assert held["config"]["policy"] == "constant hold 0"
    assert held["metrics"]["mpt_min"] == null["mpt_min"]  # the zero action is null-km
