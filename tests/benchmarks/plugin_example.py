"""A user's own policy, as a plug-in: ``tests.benchmarks.plugin_example:make_policy``."""

from __future__ import annotations

from typing import Any

import allocators
from warehouse_env.sim.allocation import Allocator


def make_policy(**options: Any) -> Allocator:
    """Classic KM under another name: what a user's ``module:callable`` factory returns."""
    return allocators.make("classic-km", **options)
