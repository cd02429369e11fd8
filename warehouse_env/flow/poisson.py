"""The legacy task flow (``--flow poisson``): a non-homogeneous Poisson process of merchants.

The default task flow is the wave-released one of :mod:`warehouse_env.flow.waves`; this generator,
the package's first, stays selectable (``generate_dataset(..., flow="poisson")``, ``--flow
poisson``) so that earlier results can be reproduced.

It generates the task flow per sector and frame (30 s by default) as a non-homogeneous Poisson
process whose intensity (:meth:`TaskFlowModel.intensity`) is the sum of three parts of the
merchants' calendar (:mod:`warehouse_env.flow.merchants`, where the model is described): the
**merchants**' orders, with their shifts, weekdays, sector affinity and order waves; a uniform
**background noise**; and the **bursts** of anomalous large orders.

``mean_rate`` is the expected number of tasks per sector-frame over a whole week, bursts
included: the regular part is scaled to ``mean_rate`` minus the expected burst rate. Counts are
Poisson draws of the intensity, or gamma-Poisson (negative binomial, ``Var = μ + μ²/k`` with
``k = dispersion``) when ``dispersion`` is finite. Most sector-frames hold 0 tasks.

:data:`POISSON_PROFILES` are this generator's versions of the synthetic stand-ins ``synthetic-tg``,
``synthetic-ja`` and ``synthetic-bb`` (what ``--flow poisson`` generates for those names).
:data:`FRAME_S`, :class:`TaskFlowConfig` and :class:`TaskFlowModel` are re-exported from the
modules both flows share.
"""

from __future__ import annotations

import math

import numpy as np

from warehouse_env.flow.common import FRAME_S
from warehouse_env.flow.dataset import TaskFlowDataset
from warehouse_env.flow.merchant_config import TaskFlowConfig
from warehouse_env.flow.merchants import TaskFlowModel

__all__ = [
    "FRAME_S",
    "POISSON_PROFILES",
    "TaskFlowConfig",
    "TaskFlowModel",
    "generate_poisson_dataset",
]


# ---------------------------------------------------------------------------------- profiles

POISSON_PROFILES: dict[str, TaskFlowConfig] = {
    # Synthetic stand-in for TG (the paper's industrial site): a large two-shift factory with
    # many merchants, 20-40 min waves, mild over-dispersion and moderate bursts.
    # Measured (seed 0, 14 days): zero share 0.688, mean 0.501 tasks per sector-frame.
    "synthetic-tg": TaskFlowConfig(
        num_sectors=24,
        num_merchants=10,
        mean_rate=0.5,
        shifts=((6.0, 14.0), (14.0, 22.0)),
        shift_weights=(1.0, 0.8),
        night_level=0.04,
        weekday_weights=(1.0, 1.0, 1.05, 1.0, 0.95, 0.45, 0.2),
        wave_period_min=(20.0, 40.0),
        wave_sharpness=2.0,
        wave_depth=0.6,
        bursts_per_day=3.0,
        burst_size=80.0,
        burst_frames=(6, 30),
        noise_share=0.05,
        dispersion=3.0,
        affinity_concentration=0.6,
    ),
    # Synthetic stand-in for JA: a mid-size day-shift site with a lunch break, few merchants,
    # sharp short waves (10-25 min), strong over-dispersion, light and rare bursts.
    # Measured (seed 0, 14 days): zero share 0.832, mean 0.299 tasks per sector-frame.
    "synthetic-ja": TaskFlowConfig(
        num_sectors=12,
        num_merchants=5,
        mean_rate=0.3,
        shifts=((7.0, 12.0), (13.0, 19.0)),
        shift_weights=(1.0, 0.9),
        night_level=0.02,
        weekday_weights=(1.0, 1.0, 1.0, 1.0, 1.1, 0.35, 0.1),
        wave_period_min=(10.0, 25.0),
        wave_sharpness=4.0,
        wave_depth=0.8,
        bursts_per_day=1.5,
        burst_size=30.0,
        burst_frames=(4, 16),
        noise_share=0.03,
        dispersion=2.0,
        affinity_concentration=0.5,
    ),
    # Synthetic stand-in for BB: a small, busy round-the-clock site (three shifts, the night one
    # lighter) with a handful of merchants, slow waves (30-40 min) and frequent large bursts.
    # Measured (seed 0, 14 days): zero share 0.529, mean 0.754 tasks per sector-frame.
    "synthetic-bb": TaskFlowConfig(
        num_sectors=6,
        num_merchants=4,
        mean_rate=0.75,
        shifts=((6.0, 14.0), (14.0, 22.0), (22.0, 30.0)),
        shift_weights=(1.0, 0.9, 0.25),
        night_level=0.05,
        weekday_weights=(1.0, 1.0, 1.0, 1.0, 1.0, 0.6, 0.3),
        wave_period_min=(30.0, 40.0),
        wave_sharpness=1.5,
        wave_depth=0.5,
        bursts_per_day=6.0,
        burst_size=60.0,
        burst_frames=(4, 20),
        noise_share=0.08,
        dispersion=math.inf,
        affinity_concentration=0.7,
    ),
}


def generate_poisson_dataset(name: str, num_frames: int, seed: int = 0) -> TaskFlowDataset:
    """A synthetic profile's data set from the legacy Poisson generator.

    Args:
        name: A name of :data:`POISSON_PROFILES`.
        num_frames: Frames to generate (> 0).
        seed: Seed of everything (merchant parameters, bursts and count draws).

    Returns:
        A data set named ``name``, starting at the profile's ``start``, without adjacency.
    """
    config = POISSON_PROFILES[name]
    seq = np.random.SeedSequence(seed)
    model_seq, sample_seq = seq.spawn(2)
    model = TaskFlowModel.from_seed(config, model_seq)
    counts = model.sample_counts(0, num_frames, np.random.default_rng(sample_seq))
    return TaskFlowDataset(
        name=name,
        counts=counts.astype(np.float32),
        interval_s=config.frame_s,
        start_time=np.datetime64(config.start, "s"),
    )
