"""Tests of the task-flow calibration table (benchmarks.studies.flow_calibration)."""

from __future__ import annotations

import pytest

from benchmarks.studies.flow_calibration import calibrate, main


@pytest.mark.parametrize("name", ["synthetic-tg", "synthetic-ja", "synthetic-bb"])
def test_flow_calibration__profiles_meet_the_predictability_targets(name: str) -> None:
    # The calibration of DESIGN 3.3 on the default 60-day data set, seed 0 (a few seconds each).
    row = calibrate(name, days=60.0, seed=0)
    oracle = row["wmape"]["flow-oracle"]
    assert oracle[3] <= 0.20 and oracle[15] <= 0.55
    assert row["ratio_at_3"]["historical-average"] >= 1.5
    assert row["ratio_at_3"]["last-value"] >= 1.5
    assert row["targets_met"] is True
    assert row["mean_per_sector_frame"] == pytest.approx(
        2.0 if name == "synthetic-bb" else 1.7, rel=0.1
    )


def test_flow_calibration__prints_the_table_for_a_poisson_flow_without_the_oracle(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["--profiles", "synthetic-bb", "--days", "10", "--flow", "poisson"]) == 0
    out = capsys.readouterr().out
    assert "| synthetic-bb | poisson |" in out
    assert out.strip().splitlines()[-1].endswith("| - | - | - |")
