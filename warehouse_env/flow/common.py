"""What the two task flows share: their names, the frame and calendar constants, argument checks.

The default wave flow (:mod:`warehouse_env.flow.waves`) and the legacy Poisson flow
(:mod:`warehouse_env.flow.poisson`) both build on the merchants' calendar
(:mod:`warehouse_env.flow.merchants`) and take the same frame ranges and numbers. This module
holds that common vocabulary, apart from either flow, so that the default flow does not depend on
the legacy one: which flows exist (:data:`FLOWS`, :func:`check_flow`), the default frame length
and the day and week lengths the calendars count in, and the checks of a frame range and of a
real number.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

__all__ = [
    "DAY_S",
    "FLOWS",
    "FRAME_S",
    "MONDAY_EPOCH_S",
    "WEEK_S",
    "FlowName",
    "check_flow",
    "check_range",
    "is_real",
]

FLOWS: tuple[str, ...] = ("wave", "poisson")
"""The task flows: the wave-released one (the default) and the legacy Poisson one
(``--flow poisson``)."""
FlowName = Literal["wave", "poisson"]

FRAME_S: float = 30.0
"""The default frame length in seconds."""
DAY_S = 86_400.0
"""Seconds in a day."""
WEEK_S = 7 * DAY_S
"""Seconds in a week."""
MONDAY_EPOCH_S = 4 * DAY_S  # 1970-01-05 was a Monday
"""Seconds from the Unix epoch to its first Monday, 00:00 UTC (where a calendar week begins)."""


def check_flow(flow: str) -> None:
    """Raise a ValueError naming the valid task flows unless ``flow`` is one."""
    if flow not in FLOWS:
        raise ValueError(f"unknown task flow {flow!r}; valid: {', '.join(FLOWS)}")


def check_range(start_frame: int, num_frames: int) -> None:
    """Raise a ValueError unless ``start_frame`` and ``num_frames`` are integers ``>= 0``."""
    for name, value in (("start_frame", start_frame), ("num_frames", num_frames)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {value!r}")


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number (int or float, numpy's too), not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
