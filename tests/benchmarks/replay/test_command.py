"""The replay page in a real browser (headless Chromium driven by Playwright), and its CLI.

The browser is the system's Chromium (``apt-get install chromium``), never a downloaded one.
Without a browser these tests skip, saying how to install one; in CI (``CI=true``) they fail.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import allocators
from benchmarks.cli import main
from benchmarks.replay.command import build_replay_page
from warehouse_env.recording.episode import Recording, load_recording, run_recorded, save_recording
from warehouse_env.sim.scenario import preset_scenario

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
INSTALL = (
    "install the system browser and the driver: `sudo apt-get install -y chromium` and "
    "`.venv/bin/pip install -c constraints.txt -e '.[dev]'` (Playwright, no browser download)"
)


def _missing(reason: str) -> None:
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"browser tests must run in CI: {reason}; {INSTALL}")
    pytest.skip(f"{reason}; to run the browser tests, {INSTALL}")


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("Playwright for Python is not installed")
    executable = next((shutil.which(b) for b in BROWSERS if shutil.which(b)), None)
    if executable is None:
        _missing("no Chromium found on PATH")
    with sync_playwright() as pw:
        launched = pw.chromium.launch(executable_path=executable, args=["--no-sandbox"])
        yield launched
        launched.close()


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """A short episode (6 robots, 200 tasks) under classic-km and oracle-km (which
    pre-positions), recorded to files."""
    folder = tmp_path_factory.mktemp("recordings")
    scenario = preset_scenario("small", seed=3, robots=6, tasks=200)
    policies = {
        "classic-km": allocators.make("classic-km"),
        "oracle-km": allocators.make(
            "oracle-km", horizon_frames=10, pickup_counts=scenario.history_pickups(1.0)
        ),
    }
    paths = []
    for name, policy in policies.items():
        _, rec = run_recorded(scenario.simulator(), policy, meta={"policy": name, "seed": 3})
        paths.append(save_recording(rec, folder / f"{name}.rec"))
    return paths


class Page:
    """A replay page open in the browser, with the console errors it logged."""

    def __init__(self, browser: Any, html: Path) -> None:
        self.errors: list[str] = []
        self.page = browser.new_page(viewport={"width": 1400, "height": 900})
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else 0)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(html.resolve().as_uri())
        self.page.wait_for_selector("body[data-ready=true]", timeout=20000)

    def js(self, script: str, arg: Any = None) -> Any:
        return self.page.evaluate(script, arg)

    def pixel(self, panel: int, x: float, y: float) -> list[int]:
        return self.js(
            """([p, x, y]) => Array.from(document.querySelector(`canvas[data-panel="${p}"]`)
                .getContext("2d").getImageData(Math.round(x), Math.round(y), 1, 1).data)""",
            [panel, x, y],
        )


@pytest.fixture(scope="module")
def one_page(browser: Any, recordings: list[Path], tmp_path_factory: pytest.TempPathFactory):
    html = build_replay_page(recordings[1:], tmp_path_factory.mktemp("one") / "replay.html")
    page = Page(browser, html)
    yield page
    page.page.close()


@pytest.fixture(scope="module")
def two_pages(browser: Any, recordings: list[Path], tmp_path_factory: pytest.TempPathFactory):
    html = build_replay_page(recordings, tmp_path_factory.mktemp("two") / "replay.html")
    page = Page(browser, html)
    yield page
    page.page.close()


def test_replay_page__opens_from_disk_without_console_errors(one_page: Page) -> None:
    one_page.js("replay.setStep(100)")
    assert one_page.js("replay.panelCount()") == 1
    assert one_page.errors == []


def test_replay_page__draws_as_many_robots_as_recorded(
    one_page: Page, recordings: list[Path]
) -> None:
    one_page.js("replay.setStep(50)")
    assert one_page.js("replay.robotCount(0)") == load_recording(recordings[1]).num_robots == 6


def test_replay_page__play_advances_the_clock_and_keys_step_it(one_page: Page) -> None:
    one_page.js("replay.setStep(10)")
    before = one_page.js("replay.time()")
    one_page.page.keyboard.press(" ")  # play
    one_page.page.wait_for_timeout(400)
    assert one_page.js("replay.playing()")
    one_page.page.keyboard.press(" ")  # pause
    assert not one_page.js("replay.playing()")
    after = one_page.js("replay.time()")
    assert after > before
    one_page.js("replay.setStep(10)")
    one_page.page.keyboard.press("ArrowRight")
    assert one_page.js("replay.step(0)") == 11
    one_page.page.keyboard.press("Shift+ArrowLeft")
    assert one_page.js("replay.step(0)") == 0
    assert one_page.errors == []


def _lonely_robot(page: Page, rec: Recording, step: int) -> int | None:
    """A robot whose marker no other marker touches at ``step``, or None."""
    radius = page.js("replay.radius()")
    where = np.array([page.js("([p, r]) => replay.robotPixel(p, r)", [0, r]) for r in range(6)])
    gaps = np.linalg.norm(where[:, None] - where[None], axis=2) + np.eye(len(where)) * 1e9
    lonely = np.flatnonzero(gaps.min(axis=1) > 2 * radius + 4)
    return int(lonely[0]) if lonely.size else None


def test_replay_page__scrubbed_robot_marker_sits_at_its_recorded_position(
    one_page: Page, recordings: list[Path]
) -> None:
    rec = load_recording(recordings[1])
    checked = 0
    for step in (40, 120, 260, 400):
        one_page.js(f"replay.setStep({step})")
        robot = _lonely_robot(one_page, rec, step)
        if robot is None:
            continue
        x, y = rec.positions(rec["step_s"][step])[0, robot]
        px, py = one_page.js("([x, y]) => replay.worldToPixel(0, x, y)", [x, y])
        assert one_page.js(f"replay.robotPixel(0, {robot})") == pytest.approx([px, py], abs=0.5)
        colour = one_page.js(f"replay.stateColour({rec['robot_state'][step, robot]})")
        assert one_page.pixel(0, px, py)[:3] == colour
        checked += 1
    assert checked >= 2


def test_replay_page__two_recordings_give_two_synchronised_panels(
    two_pages: Page, recordings: list[Path]
) -> None:
    assert two_pages.js("replay.panelCount()") == 2
    assert two_pages.js("document.querySelectorAll('canvas[data-panel]').length") == 2
    two_pages.js("replay.setStep(200)")
    assert two_pages.js("[replay.step(0), replay.step(1)]") == [200, 200]
    two_pages.js("replay.play()")
    two_pages.page.wait_for_timeout(300)
    two_pages.js("replay.pause()")
    steps = two_pages.js("[replay.step(0), replay.step(1)]")
    assert steps[0] == steps[1] > 200
    assert two_pages.js("[replay.robotCount(0), replay.robotCount(1)]") == [6, 6]
    assert two_pages.errors == []


def test_replay_page__clicking_a_robot_shows_its_history(two_pages: Page) -> None:
    two_pages.js("replay.setStep(300)")
    x, y = two_pages.js("replay.robotPixel(1, 2)")
    two_pages.page.locator('canvas[data-panel="1"]').click(position={"x": x, "y": y})
    text = two_pages.page.inner_text("#info")
    assert "robot" in text and "history" in text


def test_replay_page__screenshot_and_frame_rate(two_pages: Page, tmp_path: Path) -> None:
    two_pages.js("replay.setSpeed(300)")
    stats = two_pages.js("replay.benchmark(1000)")
    two_pages.js("replay.pause()")
    print(f"replay page, 2 panels x 6 robots: {stats}")
    assert stats["meanDrawMs"] < 1000 / 60
    shot = tmp_path / "replay.png"
    two_pages.page.screenshot(path=str(shot), full_page=True)
    assert shot.stat().st_size > 10_000


def test_replay_cli__help_works(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["replay", "--help"])
    assert exit_info.value.code == 0
    assert "self-contained HTML" in capsys.readouterr().out


def test_replay_cli__writes_one_page_from_recordings(
    recordings: list[Path], tmp_path: Path
) -> None:
    out = tmp_path / "page.html"
    assert main(["replay", *map(str, recordings), "--out", str(out)]) == 0
    text = out.read_text()
    assert "__REPLAY_DATA__" not in text and "http://" not in text and "https://" not in text


def test_replay_cli__unreadable_recording_is_named(tmp_path: Path, capsys: Any) -> None:
    bad = tmp_path / "broken.rec"
    bad.write_bytes(b"PK\x03\x04 not really")
    assert main(["replay", str(bad), "--out", str(tmp_path / "x.html")]) == 2
    assert "broken.rec" in capsys.readouterr().err


def test_simulate_cli__record_writes_a_recording(tmp_path: Path) -> None:
    path = tmp_path / "sim.rec"
    argv = ["simulate", "--robots", "4", "--tasks", "60", "--record", str(path), "--json"]
    assert main(argv) == 0
    rec = load_recording(path)
    assert rec.num_robots == 4 and rec.meta["policy"] == "classic-km"


@pytest.fixture(scope="module")
def traffic_page(browser: Any, tmp_path_factory: pytest.TempPathFactory):
    """A recording under traffic (30 robots: some do block each other) and its page."""
    from warehouse_env.sim.config import SimConfig

    folder = tmp_path_factory.mktemp("traffic")
    scenario = preset_scenario("small", seed=3, tasks=150, arrival_window_s=600.0)
    sim = scenario.simulator(SimConfig(traffic="pibt"))
    _, rec = run_recorded(sim, allocators.make("classic-km"), meta={"policy": "classic-km"})
    path = save_recording(rec, folder / "traffic.rec")
    page = Page(browser, build_replay_page([path], folder / "replay.html"))
    yield page, load_recording(path)
    page.page.close()


def test_replay_page__under_traffic_robots_sit_on_their_tick_nodes_and_blocked_are_ringed(
    traffic_page: tuple[Page, Recording],
) -> None:
    page, rec = traffic_page
    assert rec.meta["traffic"] == "pibt" and rec.meta["tick_s"] == 1.0
    ticks, blocked = rec["tick_nodes"], rec["tick_blocked"].astype(bool)
    assert page.errors == []
    # At a whole tick every marker is on its robot's node of that tick.
    for tick in (17, 123, 301):
        page.js(f"replay.setTime({tick * rec.meta['tick_s']})")
        for robot in (0, 7, 29):
            x, y = rec["node_xy"][ticks[tick, robot]]
            px, py = page.js("([x, y]) => replay.worldToPixel(0, x, y)", [float(x), float(y)])
            assert page.js(f"replay.robotPixel(0, {robot})") == pytest.approx([px, py], abs=0.5)
    busiest = int(np.argmax(blocked.sum(axis=1)))
    assert blocked[busiest].sum() > 0
    page.js(f"replay.setTime({busiest + 0.5})")
    assert page.js("replay.blockedCount(0)") == int(blocked[busiest].sum())
