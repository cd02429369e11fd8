"""The task-flow queries on a hand-made task set (frames of 30 s, two sectors)."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse_env.sim.task_queries import TaskFlowQueries
from warehouse_env.types import TaskSet


def three_frames() -> TaskFlowQueries:
    # frame 0: sector 0 twice; frame 1: sector 1 once; frame 2: sector 0 and sector 1.
    tasks = TaskSet(
        publish_s=np.array([1.0, 20.0, 45.0, 61.0, 80.0]),
        pickup=np.array([2, 2, 4, 2, 4]),
        dropoff=np.zeros(5, dtype=np.int64),
        sector=np.array([0, 0, 1, 0, 1]),
    )
    return TaskFlowQueries(tasks, num_sectors=2)


def test_task_queries__history_is_the_complete_frames_before_now_zero_padded() -> None:
    flow = three_frames()
    np.testing.assert_array_equal(
        flow.published_history(now_s=65.0, frames=3), [[0, 0], [2, 0], [0, 1]]
    )
    assert flow.published_history(now_s=65.0, frames=3).dtype == np.float32


def test_task_queries__future_counts_start_with_the_current_frame() -> None:
    flow = three_frames()
    np.testing.assert_array_equal(
        flow.future_counts(now_s=35.0, frames=3), [[0, 1], [1, 1], [0, 0]]
    )


def test_task_queries__future_tasks_are_the_unpublished_within_the_horizon() -> None:
    flow = three_frames()
    future = flow.future_tasks(now_s=30.0, published=2, horizon_s=31.0)
    np.testing.assert_array_equal(future.ids, [2, 3])
    np.testing.assert_array_equal(future.publish_s, [45.0, 61.0])
    with pytest.raises(ValueError, match="horizon_s >= 0"):
        flow.future_tasks(now_s=30.0, published=2, horizon_s=-1.0)


def test_task_queries__recent_completion_is_one_where_nothing_was_published() -> None:
    flow = three_frames()
    picked = np.array([True, False, True, False, False])
    # the last 50 s before 70 s: tasks 1 (sector 0, open), 2 (sector 1, picked), 3 (sector 0)
    share = flow.recent_completion(now_s=70.0, published=4, picked=picked, window_s=50.0)
    np.testing.assert_array_equal(share, [0.0, 1.0])
    np.testing.assert_array_equal(flow.published_since(published=4, t_s=20.0), [2, 1])
    empty = flow.recent_completion(now_s=200.0, published=5, picked=picked, window_s=10.0)
    np.testing.assert_array_equal(empty, [1.0, 1.0])
