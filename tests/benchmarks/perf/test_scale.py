"""Tests of the real-scale benchmark's driver (benchmarks.perf.scale): plan, growth rate, report,
and resuming without redoing finished measurements (the measurements themselves are stubbed)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from benchmarks.perf import scale as perf_scale


def test_perf_scale__growth_rate_is_the_log_log_slope() -> None:
    # ms a step = 3 * robots^2 exactly: slope 2.
    robots = [50.0, 100.0, 400.0]
    assert perf_scale.growth_rate(robots, [3 * r**2 for r in robots]) == pytest.approx(2.0)
    assert np.isnan(perf_scale.growth_rate([10.0], [1.0]))


def test_perf_scale__plan_has_unique_keys_and_the_issue_targets() -> None:
    specs = perf_scale.plan(quick=False)
    assert len({s["key"] for s in specs}) == len(specs)
    target = [s for s in specs if s.get("group") == "target"]
    assert {s.get("policy", s["kind"]) for s in target} == {
        "classic-km", "null-km", "hybrid-km", "env"
    }  # fmt: skip
    assert all((s["robots"], s["tasks"], s["map"]) == (500, 20_000, "warehouse_large")
               for s in target)  # fmt: skip
    robots = sorted(s["robots"] for s in specs if s.get("group") == "robots")
    assert sorted(set(robots)) == [50, 100, 200, 500, 1_000]
    assert len(perf_scale.plan(quick=True)) < len(specs)


def _fake(spec: dict[str, Any], cache: Path) -> dict[str, Any]:
    """What a child reports, with steps/s = 10,000 / robots (time a step grows as robots^1)."""
    if spec["kind"] == "table":
        return {"targets": 5, "nodes": 9, "compact": True, "lazy": False, "cold_s": 2.0,
                "warm_s": 0.5, "peak_rss_mb": 100.0}  # fmt: skip
    out = {"steps": 10, "steps_per_s": 10_000 / spec["robots"], "peak_rss_mb": 50.0,
           "nodes": 1_000 if spec["map"] == "small" else 38_586}  # fmt: skip
    if spec["kind"] == "episode":
        out.update(round_ms_median=1.0, round_ms_p95=2.0, delivered=spec["tasks"],
                   tasks=spec["tasks"])  # fmt: skip
    return out


def test_perf_scale__rerun_resumes_without_redoing_finished_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[str] = []

    def counted(spec: dict[str, Any], cache: Path) -> dict[str, Any]:
        calls.append(spec["key"])
        if len(calls) == 4:
            raise KeyboardInterrupt  # the run is interrupted in its fourth measurement
        return _fake(spec, cache)

    monkeypatch.setattr(perf_scale, "run_child", counted)
    with pytest.raises(KeyboardInterrupt):
        perf_scale.main(["--out", str(tmp_path), "--quick"])
    kept = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert [r["key"] for r in kept] == calls[:3]  # each finished measurement was kept at once
    calls.clear()
    monkeypatch.setattr(
        perf_scale, "run_child", lambda s, c: (calls.append(s["key"]), _fake(s, c))[1]
    )
    perf_scale.main(["--out", str(tmp_path), "--quick"])
    everything = [s["key"] for s in perf_scale.plan(quick=True)]
    assert calls == everything[3:]  # only what was not finished
    report = (tmp_path / "report.md").read_text()
    assert "| warehouse_large | 5 | 9 | compact uint16 | 2.0 | 0.5 | 100 |" in report
    assert "classic-km: time a step grows as robots^1.00." in report
    assert (tmp_path / "scaling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_perf_scale__repeats_measure_the_target_in_turn_and_report_median_and_range() -> None:
    once = perf_scale.plan(quick=True)
    thrice = perf_scale.plan(quick=True, repeats=3)
    assert len({s["key"] for s in thrice}) == len(thrice) == len(once) + 2 * 4
    assert {s["key"] for s in once} <= {s["key"] for s in thrice}  # a first run still counts
    target = [s for s in thrice if s.get("group") == "target"]
    assert [s.get("policy", "env") for s in target[:4]] == [
        "classic-km", "null-km", "hybrid-km", "env"
    ]  # fmt: skip
    assert [s.get("repeat", 0) for s in target] == [0] * 4 + [1] * 4 + [2] * 4
    with pytest.raises(ValueError, match="--repeats must be >= 1"):
        perf_scale.plan(quick=True, repeats=0)
    rows = []
    hybrid = [s for s in target if s.get("policy") == "hybrid-km"]
    for spec, steps_per_s, p95 in zip(hybrid, (60.0, 90.0, 70.0), (20, 30, 25), strict=True):
        row = {**spec, **_fake(spec, Path())}
        row.update(steps_per_s=steps_per_s, round_ms_median=steps_per_s / 10, round_ms_p95=p95)
        rows.append(row)
    report = perf_scale.report(rows)
    assert "| hybrid-km | 10 | 70 (60-90, 3) | 7.0 (6.0-9.0, 3) / 25.0 (20.0-30.0, 3) |" in report
    assert "Repeated measurements: median (min-max, runs)" in report
    assert perf_scale.spread([5.0]) == "5"
