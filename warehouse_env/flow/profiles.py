"""The synthetic data-set profiles and their generator: ``synthetic-tg``, ``-ja`` and ``-bb``.

Each profile is a **synthetic stand-in** for one of the paper's private factory data sets TG, JA
and BB (2 months at 30 s, 172,800 frames). The default flow is wave-released
(:mod:`warehouse_env.flow.waves`); the legacy Poisson generator's profiles stay selectable with
``flow="poisson"`` (``--flow poisson``) to reproduce earlier results.

Calibration (the paper's Table II, read through ``mean |y| = MAE / WMAPE`` of its own rows): about
1.7 tasks per sector-frame on TG and JA and about 2 on BB, and a predictability curve where the
flow oracle (waves in progress known, later ones not) reaches WMAPE at most 0.20 at horizon 3 and
at most 0.55 at horizon 15, while ``historical-average`` and ``last-value`` stay at least 1.5x
the oracle's WMAPE at horizon 3. Each profile keeps its legacy calendar (shifts, weekdays,
merchants, burst timing) with the volume raised to that mean (burst sizes in proportion, so bursts
keep their share). ``python -m benchmarks.studies.flow_calibration`` measures the table; the figures
in the comments below are its output (seed 0, 28 days, the test part of the 7:2:1 split).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from warehouse_env.flow.common import FLOWS, FlowName, check_flow
from warehouse_env.flow.dataset import TaskFlowDataset
from warehouse_env.flow.merchant_config import TaskFlowConfig
from warehouse_env.flow.poisson import POISSON_PROFILES, generate_poisson_dataset
from warehouse_env.flow.wave_config import WaveFlowConfig
from warehouse_env.flow.waves import FlowSource, WaveFlowModel

__all__ = ["FLOWS", "PROFILES", "generate_dataset", "profile"]


def _scaled_calendar(name: str, mean_rate: float) -> TaskFlowConfig:
    """A legacy profile's calendar at ``mean_rate`` tasks per sector-frame, bursts in proportion."""
    legacy = POISSON_PROFILES[name]
    ratio = mean_rate / legacy.mean_rate
    return replace(legacy, mean_rate=mean_rate, burst_size=legacy.burst_size * ratio)


PROFILES: dict[str, WaveFlowConfig] = {
    # TG: a large two-shift factory, ten merchants, waves every 15-40 min over 24 sectors.
    "synthetic-tg": WaveFlowConfig(
        calendar=_scaled_calendar("synthetic-tg", 1.7),
        wave_period_min=(15.0, 40.0),
        wave_duration=(0.7, 1.0),
        wave_size_shape=4.0,
        wave_concentration=0.3,
        noise_share=0.05,
    ),
    # JA: a day-shift site with a lunch break, five merchants, short sharp waves (12-28 min).
    "synthetic-ja": WaveFlowConfig(
        calendar=_scaled_calendar("synthetic-ja", 1.7),
        wave_period_min=(12.0, 28.0),
        wave_duration=(0.7, 1.0),
        wave_size_shape=3.0,
        wave_concentration=0.25,
        noise_share=0.03,
    ),
    # BB: a small round-the-clock site, four merchants, slow waves (30-45 min), big bursts.
    "synthetic-bb": WaveFlowConfig(
        calendar=_scaled_calendar("synthetic-bb", 2.0),
        wave_period_min=(30.0, 45.0),
        wave_duration=(0.8, 1.0),
        wave_size_shape=5.0,
        wave_concentration=0.5,
        noise_share=0.06,
    ),
}


def profile(name: str, flow: FlowName = "wave") -> WaveFlowConfig:
    """The wave-flow configuration of a profile (``flow="wave"``).

    Raises:
        ValueError: Unknown name or flow; the message lists the known ones.
    """
    check_flow(flow)
    try:
        return PROFILES[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown task-flow profile {name!r}; known: {', '.join(sorted(PROFILES))}"
        ) from None


def generate_dataset(
    name: str, days: float = 60.0, seed: int = 0, flow: FlowName = "wave"
) -> TaskFlowDataset:
    """Generate a synthetic stand-in for one of the paper's private factory data sets.

    Args:
        name: Profile name (see :data:`PROFILES`).
        days: Length in days (> 0); ``round(days * frames_per_day)`` frames.
        seed: Seed of everything.
        flow: ``"wave"`` (the default, :mod:`warehouse_env.flow.waves`) or ``"poisson"`` (the
            legacy generator, :mod:`warehouse_env.flow.poisson`).

    Returns:
        A data set named ``name``, starting at the profile's ``start``, without adjacency. A wave
        flow's data set carries its realisation as ``source`` (for ``flow-oracle``).
    """
    config = profile(name, flow)
    if not (
        isinstance(days, (int, float, np.integer, np.floating))
        and not isinstance(days, bool)
        and math.isfinite(days)
        and days > 0
    ):
        raise ValueError(f"days must be a positive finite number, got {days!r}")
    num_frames = round(days * config.frames_per_day)
    if num_frames < 1:
        raise ValueError(f"days={days!r} gives no frame of {config.frame_s} s")
    if flow == "poisson":
        return generate_poisson_dataset(name, num_frames, seed)
    model = WaveFlowModel.from_seed(config, np.random.SeedSequence(seed))
    counts = model.sample_counts(0, num_frames)
    return TaskFlowDataset(
        name=name,
        counts=counts.astype(np.float32),
        interval_s=config.frame_s,
        start_time=np.datetime64(config.start, "s"),
        source=FlowSource(model=model),
    )
