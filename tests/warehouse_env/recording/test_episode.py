"""Episode recordings: the same episode as a plain run, exact positions, a file that round-trips
and clear errors for broken files."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

import allocators
from warehouse_env.recording.episode import (
    FORMAT_VERSION,
    EpisodeRecorder,
    Recording,
    RecordingConfig,
    load_recording,
    run_recorded,
    save_recording,
)
from warehouse_env.sim.metrics import compute_metrics
from warehouse_env.sim.scenario import Scenario, preset_scenario
from warehouse_env.sim.simulator import EpisodeResult


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return preset_scenario("small", seed=3, robots=6, tasks=200)


def make_policy(name: str, scenario: Scenario) -> allocators.Allocator:
    if name == "oracle-km":  # pre-positions robots: legs cut short, misguided and guided ones
        pickups = scenario.history_pickups(1.0)
        return allocators.make("oracle-km", horizon_frames=10, pickup_counts=pickups)
    if name == "classic-km-rematch":  # re-assigns moving robots: legs cut short
        return allocators.make("classic-km", rematch=True)
    return allocators.make(name)


@pytest.fixture(scope="module")
def recording(scenario: Scenario) -> Recording:
    sim = scenario.simulator()
    _, rec = run_recorded(sim, make_policy("oracle-km", scenario), meta={"policy": "oracle-km"})
    return rec


@pytest.mark.parametrize("policy", ["classic-km", "oracle-km"])
def test_run_recorded__gives_the_plain_runs_episode_bit_for_bit(
    scenario: Scenario, policy: str
) -> None:
    sim = scenario.simulator()
    plain = sim.run(make_policy(policy, scenario))
    recorded, _ = run_recorded(sim, make_policy(policy, scenario))
    assert recorded.steps == plain.steps
    assert recorded.metrics.to_dict() == plain.metrics.to_dict()
    for name in vars(plain.trace):
        np.testing.assert_array_equal(getattr(recorded.trace, name), getattr(plain.trace, name))


@pytest.mark.parametrize("policy", ["classic-km-rematch", "oracle-km"])
def test_recording__positions_match_the_simulators_robot_positions_at_every_step(
    scenario: Scenario, policy: str
) -> None:
    sim = scenario.simulator()
    allocator = make_policy(policy, scenario)
    sim.reset()
    allocator.reset(sim.warehouse, sim.num_robots)
    recorder = EpisodeRecorder(sim, allocator)
    seen, open_counts = [], []
    while not sim.done and sim.now_s < sim.max_duration_s:
        sim.step(allocator(sim.view()))
        recorder.observe()
        seen.append(sim.robot_positions())  # the node each robot next stands on, and when
        open_counts.append(sim.open_task_ids().size)
    trace = sim.trace()
    result = EpisodeResult(compute_metrics(trace), trace, sim.steps, 0.0, not sim.done)
    rec = recorder.finish(result)
    xy = rec["node_xy"].astype(np.float64)
    robots = np.arange(sim.num_robots)
    for node, when in seen:
        where = rec.positions(when)[robots, robots]  # robot r at its own time when[r]
        np.testing.assert_allclose(where, xy[node], atol=1e-3)
    np.testing.assert_array_equal(rec["open_tasks"][1:], open_counts)
    assert rec["leg_path_m"][rec["leg_path_ptr"][1:] - 1] == pytest.approx(rec["leg_distance_m"])


def test_recording__has_prepositioning_outcomes_and_metrics_over_time(
    recording: Recording,
) -> None:
    pre = recording["leg_kind"] == 1
    assert (
        pre.any() and recording["leg_misled"][pre].any() and (~recording["leg_misled"][pre]).any()
    )
    assert not recording["leg_misled"][~pre].any()
    steps = recording.num_steps
    assert recording["robot_state"].shape == (steps, recording.num_robots)
    assert recording["state_share"].sum(axis=1) == pytest.approx(np.ones(steps), abs=1e-5)
    assert recording["delivered"][-1] == recording.meta["num_tasks"]
    assert np.nanmax(recording["rolling_mpt_min"]) > 0
    assert recording["forecast_sum"].shape[1] == recording.meta["num_sectors"]


def test_recording__round_trip_gives_the_same_arrays(recording: Recording, tmp_path: Path) -> None:
    path = save_recording(recording, tmp_path / "episode.rec")
    assert path == tmp_path / "episode.rec"  # no suffix added
    back = load_recording(path)
    assert back.meta == json.loads(json.dumps(recording.meta))
    assert back.meta["format_version"] == FORMAT_VERSION
    assert set(back.arrays) == set(recording.arrays)
    for name, array in recording.arrays.items():
        assert back[name].dtype == array.dtype, name
        np.testing.assert_array_equal(back[name], array, err_msg=name)


def test_recording__truncated_file_names_it(recording: Recording, tmp_path: Path) -> None:
    path = save_recording(recording, tmp_path / "cut.rec")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.rec.*(truncated or corrupt)"):
        load_recording(path)


def test_recording__corrupt_file_names_it(recording: Recording, tmp_path: Path) -> None:
    path = save_recording(recording, tmp_path / "bad.rec")
    data = bytearray(path.read_bytes())
    for i in range(200, len(data) - 200, 97):  # scramble the compressed members, keep the index
        data[i] ^= 0x5A
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"bad\.rec"):
        load_recording(path)
    (tmp_path / "text.rec").write_text("not a recording")
    with pytest.raises(ValueError, match=r"text\.rec"):
        load_recording(tmp_path / "text.rec")


def test_recording__npz_without_meta_or_arrays_is_refused(tmp_path: Path) -> None:
    with (tmp_path / "plain.rec").open("wb") as f:
        np.savez(f, x=np.zeros(3))
    with pytest.raises(ValueError, match=r"plain\.rec.*no 'meta'"):
        load_recording(tmp_path / "plain.rec")
    meta = np.frombuffer(json.dumps({"format_version": 1}).encode(), dtype=np.uint8)
    with (tmp_path / "thin.rec").open("wb") as f:
        np.savez(f, meta=meta)
    with pytest.raises(ValueError, match=r"thin\.rec.*lacks the arrays"):
        load_recording(tmp_path / "thin.rec")


def test_recording__newer_format_version_is_refused(recording: Recording, tmp_path: Path) -> None:
    newer = Recording(meta={**recording.meta, "format_version": FORMAT_VERSION + 1}, arrays={})
    path = save_recording(newer, tmp_path / "future.rec")
    with pytest.raises(ValueError, match=r"future\.rec.*format_version"):
        load_recording(path)
    assert zipfile.is_zipfile(path)


def test_recording__missing_file_says_so(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nowhere\.rec"):
        load_recording(tmp_path / "nowhere.rec")


def test_recording_config__rejects_a_non_positive_window() -> None:
    with pytest.raises(ValueError, match="rolling_window_s"):
        RecordingConfig(rolling_window_s=0.0)


def test_recording__under_traffic_keeps_every_tick_and_positions_follow_it(tmp_path) -> None:
    import allocators
    from warehouse_env.recording.episode import load_recording, run_recorded, save_recording
    from warehouse_env.sim.config import SimConfig
    from warehouse_env.sim.scenario import preset_scenario
    from warehouse_env.traffic import check_plan

    scenario = preset_scenario("small", seed=2, robots=8, tasks=60, arrival_window_s=600.0)
    sim = scenario.simulator(SimConfig(traffic="pibt"))
    result, rec = run_recorded(sim, allocators.make("classic-km"))
    plain = scenario.simulator(SimConfig(traffic="pibt")).run(allocators.make("classic-km"))
    assert result.metrics.to_dict() == plain.metrics.to_dict()  # recording changes nothing
    back = load_recording(save_recording(rec, tmp_path / "t.rec"))
    ticks = back["tick_nodes"]
    assert ticks.shape == (result.steps * 5 + 1, 8)
    assert back["tick_blocked"].shape == (result.steps * 5, 8)
    check_plan(scenario.warehouse.roadmap, ticks)
    xy = back["node_xy"].astype(np.float64)
    at = back.positions(np.array([0.0, 40.0, 40.5]))
    assert np.array_equal(at[0], xy[ticks[0]]) and np.array_equal(at[1], xy[ticks[40]])
    assert np.allclose(at[2], (xy[ticks[40]] + xy[ticks[41]]) / 2)


def test_recording__with_traffic_arrays_but_no_tick_length_is_refused(tmp_path) -> None:
    import allocators
    from warehouse_env.recording.episode import load_recording, run_recorded, save_recording
    from warehouse_env.sim.config import SimConfig
    from warehouse_env.sim.scenario import preset_scenario

    scenario = preset_scenario("small", seed=2, robots=3, tasks=10, arrival_window_s=300.0)
    _, rec = run_recorded(
        scenario.simulator(SimConfig(traffic="pibt")), allocators.make("classic-km")
    )
    rec.meta.pop("tick_s")
    path = save_recording(rec, tmp_path / "bad.rec")
    with pytest.raises(ValueError, match="traffic arrays are inconsistent"):
        load_recording(path)
