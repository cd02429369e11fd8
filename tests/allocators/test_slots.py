"""Predicted tasks placed in time and space: the slot arithmetic by hand."""

from __future__ import annotations

import numpy as np
import pytest

from allocators.slots import slot_times, slots_from_forecast, slots_from_future


def test_slot_times__kth_slot_is_due_where_the_cumulative_count_reaches_k_minus_half() -> None:
    # Sector 0 expects 1 task in frame 0 (now 10 s into it) and 1 in frame 1; sector 1 none.
    mean = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    sector, rank, due, total = slot_times(mean, 10.0, 0.0, 30.0, np.array([0, 0]), cap=50)
    assert sector.tolist() == [0, 0] and rank.tolist() == [0, 1]
    # Level 0.5 inside frame 0's rest (10..30 s): 10 + 0.5 * 20 = 20 s; level 1.5 halfway
    # through frame 1 (30..60 s): 45 s.
    np.testing.assert_allclose(due, [20.0, 45.0])
    np.testing.assert_allclose(total, [2.0, 0.0])


def test_slot_times__tasks_already_published_in_the_frame_take_slots_off() -> None:
    mean = np.array([[1.0, 1.0, 0.0]])
    sector, _, due, total = slot_times(mean, 10.0, 0.0, 30.0, np.array([1]), cap=50)
    assert sector.tolist() == [0]
    np.testing.assert_allclose(due, [45.0])  # only frame 1's task is still to come
    # More published than expected never gives a negative count.
    _, _, _, total = slot_times(mean, 10.0, 0.0, 30.0, np.array([3]), cap=50)
    np.testing.assert_allclose(total, [1.0])


def test_slot_times__rounds_the_expected_count_and_caps_it() -> None:
    mean = np.array([[0.2, 0.2, 0.05], [3.0, 3.0, 3.0]])  # 0.45 -> 0 slots; 9 -> capped at 4
    sector, rank, _, _ = slot_times(mean, 0.0, 0.0, 30.0, np.zeros(2), cap=4)
    assert sector.tolist() == [1, 1, 1, 1] and rank.tolist() == [0, 1, 2, 3]


def test_slots_from_forecast__kth_slot_waits_at_the_kth_anchor_cycling() -> None:
    mean = np.array([[3.0]])
    anchors = np.array([[7, 9]])
    residual = np.array([[1.5, 2.5]])
    slots = slots_from_forecast(mean, 0.0, 0.0, 30.0, np.zeros(1), anchors, residual, cap=50)
    assert slots.node.tolist() == [7, 9, 7]
    np.testing.assert_allclose(slots.residual_m, [1.5, 2.5, 1.5])
    np.testing.assert_allclose(slots.due_s, [5.0, 15.0, 25.0])
    np.testing.assert_allclose(slots.expected, [3.0, 3.0, 3.0])


def test_slots_from_future__one_certain_slot_per_task_ranked_within_its_sector() -> None:
    slots = slots_from_future(
        np.array([5.0, 7.0, 9.0]), np.array([11, 12, 13]), np.array([1, 0, 1])
    )
    assert slots.node.tolist() == [11, 12, 13]
    assert slots.rank.tolist() == [0, 0, 1]
    np.testing.assert_allclose(slots.due_s, [5.0, 7.0, 9.0])
    assert (slots.residual_m == 0).all()
    assert len(slots_from_future(np.zeros(0), np.zeros(0, int), np.zeros(0, int))) == 0


def test_slot_times__empty_forecast_gives_no_slot() -> None:
    sector, rank, due, total = slot_times(np.zeros((3, 4)), 0.0, 0.0, 30.0, np.zeros(3), 50)
    assert sector.size == rank.size == due.size == 0
    assert total.tolist() == pytest.approx([0.0, 0.0, 0.0])
