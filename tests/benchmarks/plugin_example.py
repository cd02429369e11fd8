"""A user's own policy and predictor, as plug-ins: ``tests.benchmarks.plugin_example:make_policy``
and ``tests.benchmarks.plugin_example:make_predictor``."""

from __future__ import annotations

from typing import Any

import allocators
import predictors
from predictors.base import Predictor
from warehouse_env.sim.allocation import Allocator


def make_policy(**options: Any) -> Allocator:
    """Classic KM under another name: what a user's ``module:callable`` factory returns."""
    return allocators.make("classic-km", **options)


def make_predictor(**options: Any) -> Predictor:
    """STGCN with training settings of its own (a smaller learning rate, no weight decay): what
    a user's model with its own defaults returns."""
    return predictors.make("stgcn", lr=3e-4, weight_decay=0.0, **options)
