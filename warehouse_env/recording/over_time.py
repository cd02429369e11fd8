"""An episode recording's metrics over time, from its snapshots and task arrays.

Apart from :mod:`~warehouse_env.recording.episode` (the recording, its recorder and its file
format) because it only summarises: open tasks per sector, deliveries, the rolling mean pickup
time and the rolling share of robots in each state at every snapshot.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def metrics_over_time(
    a: dict[str, np.ndarray], lam: int, window_s: float, num_states: int
) -> dict[str, Any]:
    """Open tasks, deliveries, rolling MPT and rolling state shares at every snapshot.

    Args:
        a: The recording's arrays so far (``step_s``, the ``task_*`` arrays, ``robot_state``).
        lam: Number of sectors.
        window_s: The rolling window.
        num_states: Number of robot states.
    """
    t = a["step_s"]
    publish, pickup = a["task_publish_s"], a["task_pickup_s"]
    sector = a["task_sector"].astype(np.int64)
    picked = ~np.isnan(pickup)
    sector_open = np.zeros((t.size, lam), dtype=np.int32)
    for s in range(lam):
        mine = sector == s
        pub = np.searchsorted(publish[mine], t, side="right")
        got = np.searchsorted(np.sort(pickup[mine & picked]), t, side="right")
        sector_open[:, s] = pub - got
    delivered = np.sort(a["task_delivered_s"][~np.isnan(a["task_delivered_s"])])
    # Rolling mean pickup time over the tasks picked up in (t - window, t].
    window = window_s
    by_pick = np.argsort(pickup[picked], kind="stable")
    when = pickup[picked][by_pick]
    wait = np.concatenate([[0.0], np.cumsum((pickup - publish)[picked][by_pick])])
    hi = np.searchsorted(when, t, side="right")
    lo = np.searchsorted(when, t - window, side="right")
    count = hi - lo
    mpt = np.divide(wait[hi] - wait[lo], 60.0 * count, out=np.full(t.size, np.nan), where=count > 0)
    # Rolling share of robots in each state over the snapshots of the last window.
    state = a["robot_state"]
    counts = np.stack([(state == k).sum(axis=1) for k in range(num_states)], axis=1)
    cum = np.concatenate([np.zeros((1, counts.shape[1])), np.cumsum(counts, axis=0)])
    first = np.searchsorted(t, t - window, side="right")
    rows = np.arange(1, t.size + 1)
    share = (cum[rows] - cum[first]) / ((rows - first)[:, None] * max(1, state.shape[1]))
    return {
        "open_tasks": sector_open.sum(axis=1).astype(np.int32),
        "sector_open": sector_open.astype(np.int16),
        "delivered": np.searchsorted(delivered, t, side="right").astype(np.int32),
        "rolling_mpt_min": mpt.astype(np.float32),
        "state_share": share.astype(np.float32),
    }
