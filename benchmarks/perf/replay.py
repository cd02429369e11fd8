"""How fast the replay page plays: frames per second in headless Chromium.

Records the small preset's episode (30 robots, its calibrated load) under ``classic-km`` and
``oracle-km`` (which pre-positions), builds the two-panel replay page, opens it from disk in the
system Chromium (driven by Playwright; no browser is downloaded) and plays it for a few seconds at
each of a few speeds, reporting the frames per second reached (the browser caps them at the
display rate, 60) and the mean and worst time to draw a frame (the headroom under 16.7 ms).

Usage::

    python -m benchmarks.perf.replay [--seconds 4] [--out results/perf_replay]
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path
from typing import Any

import allocators
from benchmarks.replay.command import build_replay_page
from warehouse_env.recording.episode import run_recorded, save_recording
from warehouse_env.sim.scenario import preset_scenario


def measure(out: Path, seconds: float, speeds: tuple[int, ...]) -> dict[str, Any]:
    """Records, builds and plays the page; the frame statistics per speed."""
    from playwright.sync_api import sync_playwright

    executable = shutil.which("chromium") or shutil.which("chromium-browser")
    if executable is None:
        raise SystemExit("no chromium on PATH: sudo apt-get install -y chromium")
    scenario = preset_scenario("small", seed=0)
    policies = {
        "classic-km": allocators.make("classic-km"),
        "oracle-km": allocators.make(
            "oracle-km", horizon_frames=10, pickup_counts=scenario.history_pickups(7.0)
        ),
    }
    paths = []
    for name, policy in policies.items():
        _, rec = run_recorded(scenario.simulator(), policy, meta={"policy": name, "seed": 0})
        paths.append(save_recording(rec, out / f"{name}.rec"))
    page_path = build_replay_page(paths, out / "replay.html")
    report: dict[str, Any] = {"page_mb": page_path.stat().st_size / 1e6, "robots": 30}
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=executable, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1600, "height": 1000})
        page.goto(page_path.resolve().as_uri())
        page.wait_for_selector("body[data-ready=true]", timeout=60000)
        for speed in speeds:
            page.evaluate(f"replay.setSpeed({speed}); replay.setTime(0)")
            stats = page.evaluate(f"replay.benchmark({int(1000 * seconds)})")
            page.evaluate("replay.pause()")
            report[f"speed_{speed}x"] = stats
        page.screenshot(path=str(out / "replay.png"), full_page=True)
        browser.close()
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--out", default="results/perf_replay")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(json.dumps(measure(out, args.seconds, (60, 600)), indent=2))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
