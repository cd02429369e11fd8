"""What every task-flow data-set reader takes: a path, and the frame length the caller states.

The NPZ reader (:mod:`warehouse_env.flow.npz_format`), the CSV reader
(:mod:`warehouse_env.flow.csv_format`) and the loader of any source
(:func:`warehouse_env.flow.formats.load`) check a given ``interval_s`` (the CLI's
``--interval-s``) the same way; the check lives here, below all three, so that none of them
imports another for it.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

__all__ = ["PathLike", "check_interval_arg"]

PathLike = str | os.PathLike[str]


def check_interval_arg(interval_s: Any) -> float | None:
    """``interval_s`` as given to a loader: None or a positive finite number (as a float)."""
    if interval_s is None:
        return None
    if isinstance(interval_s, bool) or not isinstance(interval_s, (int, float, np.number)):
        raise ValueError(f"interval_s must be a positive finite number, got {interval_s!r}")
    if not (np.isfinite(interval_s) and interval_s > 0):
        raise ValueError(f"interval_s must be a positive finite number, got {interval_s!r}")
    return float(interval_s)
