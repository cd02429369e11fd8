"""The metric definitions of DESIGN 3.5 against numbers worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse_env.sim.metrics import SegmentKind, Trace, compute_metrics

TP, PRE, LD = SegmentKind.TO_PICKUP, SegmentKind.PREPOSITION, SegmentKind.LOADED


def two_robot_trace() -> Trace:
    """Two robots, three tasks, one misguided pre-positioning leg.

    Robot 0: empty 0-20 s (20 m) to task 0, loaded 20-60 s (30 m), empty 60-70 s (10 m) to task 2,
    loaded 70-100 s (20 m).
    Robot 1: pre-positions 5-25 s (20 m) to a sector that gets no task (misled), then empty
    30-40 s (10 m) to task 1, loaded 40-90 s (40 m), then pre-positions 90-110 s (20 m), which
    runs past the last delivery at 100 s (only 10 s of it is inside the window) and is not
    misled (it ended in a pickup in its sector, say).
    Tasks: 0 published at 0 s, picked up at 20 s; 1 published at 10 s, picked up at 40 s;
    2 published at 50 s, picked up at 70 s; delivered at 60, 90, 100 s.
    """
    return Trace(
        num_robots=2,
        num_sectors=3,
        end_s=110.0,
        task_publish_s=np.array([0.0, 10.0, 50.0]),
        task_sector=np.array([0, 1, 1]),
        task_assign_s=np.array([0.0, 30.0, 60.0]),
        task_pickup_s=np.array([20.0, 40.0, 70.0]),
        task_delivered_s=np.array([60.0, 90.0, 100.0]),
        task_robot=np.array([0, 1, 0]),
        seg_robot=np.array([0, 0, 0, 0, 1, 1, 1, 1]),
        seg_kind=np.array([TP, LD, TP, LD, PRE, TP, LD, PRE], dtype=np.int8),
        seg_start_s=np.array([0.0, 20.0, 60.0, 70.0, 5.0, 30.0, 40.0, 90.0]),
        seg_end_s=np.array([20.0, 60.0, 70.0, 100.0, 25.0, 40.0, 90.0, 110.0]),
        seg_distance_m=np.array([20.0, 30.0, 10.0, 20.0, 20.0, 10.0, 40.0, 20.0]),
        seg_misled=np.array([False, False, False, False, True, False, False, False]),
    )


def test_metrics__two_robot_scenario_matches_hand_computation() -> None:
    m = compute_metrics(two_robot_trace())
    # Window 0..100 s, 2 robots: 200 robot-seconds. Loaded: 40 + 30 + 50 = 120 s.
    assert m.err == pytest.approx(1 - 120 / 200)
    # Pickup delays 20, 30, 20 s -> mean 23.333 s.
    assert m.mpt_min == pytest.approx((20 + 30 + 20) / 3 / 60)
    # Distance: 20+30+10+20 + 20+10+40+20 = 170 m, misled 20 m.
    assert m.mtr == pytest.approx(20 / 170)
    assert m.distance_m == pytest.approx(170.0)
    assert m.empty_distance_ratio == pytest.approx((20 + 10 + 20 + 10 + 20) / 170)
    # Moving or servicing in the window: robot 0 0-100 s (100 s); robot 1 5-25, 30-90, 90-100.
    assert m.utilisation == pytest.approx((100 + 20 + 60 + 10) / 200)
    assert m.makespan_s == pytest.approx(100.0)
    assert m.throughput_per_h == pytest.approx(3 / (100 / 3600))
    # Waits (publish -> assignment): 0, 20, 10 s.
    assert m.wait_mean_s == pytest.approx(10.0)
    assert m.wait_p95_s == pytest.approx(np.percentile([0.0, 20.0, 10.0], 95))
    assert m.tasks_delivered == 3
    assert m.tasks_total == 3
    assert m.sector_completion[0] == 1.0
    assert m.sector_completion[1] == 1.0
    assert np.isnan(m.sector_completion[2])  # no task in sector 2


def test_metrics__undelivered_tasks_count_in_total_not_in_mpt() -> None:
    trace = two_robot_trace()
    delivered = trace.task_delivered_s.copy()
    delivered[2] = np.nan
    pickup = trace.task_pickup_s.copy()
    pickup[2] = np.nan
    partial = Trace(**{**vars(trace), "task_delivered_s": delivered, "task_pickup_s": pickup})
    m = compute_metrics(partial)
    assert m.tasks_delivered == 2
    assert m.tasks_total == 3
    assert m.mpt_min == pytest.approx((20 + 30) / 2 / 60)
    assert m.window_end_s == pytest.approx(90.0)
    assert m.sector_completion[1] == pytest.approx(0.5)


def test_metrics__no_prescheduling_gives_zero_mtr() -> None:
    trace = two_robot_trace()
    clean = Trace(**{**vars(trace), "seg_misled": np.zeros(8, dtype=bool)})
    assert compute_metrics(clean).mtr == 0.0


def test_metrics__to_dict_turns_nan_into_none() -> None:
    d = compute_metrics(two_robot_trace()).to_dict()
    assert d["sector_completion"][2] is None
    assert d["err"] == pytest.approx(0.4)


def test_trace__rejects_mismatched_arrays() -> None:
    trace = two_robot_trace()
    with pytest.raises(ValueError, match="task_pickup_s"):
        Trace(**{**vars(trace), "task_pickup_s": np.zeros(2)})
    with pytest.raises(ValueError, match="ends before it starts"):
        Trace(**{**vars(trace), "seg_end_s": trace.seg_start_s - 1})


def test_metrics__robot_time_decomposition_matches_hand_computation_and_sums_to_one() -> None:
    m = compute_metrics(two_robot_trace())
    # 200 robot-seconds in the window 0..100 s.
    assert m.loaded_share == pytest.approx(120 / 200)  # 40 + 30 + 50 s loaded
    assert m.empty_to_task_share == pytest.approx((20 + 10 + 10) / 200)  # to tasks 0, 2 and 1
    assert m.err_pickup == m.empty_to_task_share
    # Pre-positioning 5-25 s (misguided) and 90-100 s of the 90-110 s leg.
    assert m.prepositioning_share == pytest.approx((20 + 10) / 200)
    assert m.misguided_share == pytest.approx(20 / 200)
    # Robot 1 stands 0-5 s and 25-30 s.
    assert m.idle_share == pytest.approx(10 / 200)
    total = m.idle_share + m.empty_to_task_share + m.prepositioning_share + m.loaded_share
    assert total == pytest.approx(1.0)
    assert m.err == pytest.approx(m.idle_share + m.empty_to_task_share + m.prepositioning_share)


def test_metrics__blocked_time_is_a_fifth_share_taken_out_of_the_legs_it_happened_in() -> None:
    trace = two_robot_trace()
    # Robot 0 waits 6 s for another robot on its first empty leg and 4 s loaded; robot 1 waits
    # 8 s on its last pre-positioning leg (90-110 s), of which half is inside the window.
    blocked = np.array([6.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 8.0])
    m = compute_metrics(Trace(**{**vars(trace), "seg_blocked_s": blocked}))
    assert m.blocked_share == pytest.approx((6 + 4 + 4) / 200)
    assert m.loaded_share == pytest.approx((120 - 4) / 200)
    assert m.empty_to_task_share == pytest.approx((40 - 6) / 200)
    assert m.prepositioning_share == pytest.approx((30 - 4) / 200)
    assert m.idle_share == pytest.approx(10 / 200)
    total = (
        m.idle_share
        + m.empty_to_task_share
        + m.prepositioning_share
        + m.loaded_share
        + m.blocked_share
    )
    assert total == pytest.approx(1.0)
    # err and err_pickup count blocked seconds with the leg they happened in.
    assert m.err == pytest.approx(1 - 120 / 200)
    assert m.err_pickup == pytest.approx(40 / 200)
    assert m.utilisation == pytest.approx((200 - 10 - 14) / 200)


def test_trace__rejects_blocked_seconds_of_the_wrong_shape() -> None:
    trace = two_robot_trace()
    with pytest.raises(ValueError, match="seg_blocked_s"):
        Trace(**{**vars(trace), "seg_blocked_s": np.zeros(3)})
