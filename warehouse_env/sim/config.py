"""The simulator's settings and an episode's outcome: plain values, free of the simulator's code.

:class:`SimConfig` is read by the scenarios, the envs and the benchmarks, which build simulators
without needing the simulator's machinery, and :class:`EpisodeResult` is what
:meth:`~warehouse_env.sim.simulator.Simulator.run` returns; both are re-exported by
:mod:`~warehouse_env.sim.simulator` and by :mod:`warehouse_env`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warehouse_env.sim.metrics import EpisodeMetrics, Trace

TRAFFIC_MODELS = ("none", "pibt")


@dataclass(frozen=True)
class SimConfig:
    """Simulation settings.

    Attributes:
        decision_interval_s: Time between allocation rounds.
        speed_mps: Robot speed.
        load_s: Service time at the pickup.
        unload_s: Service time at the drop-off.
        max_duration_s: The episode is cut (truncated) at this time; None = the last publish
            plus one day.
        traffic: "none" (robots pass through each other, free flow) or "pibt" (one robot per
            cell, moves planned collision-free by PIBT; :mod:`warehouse_env.sim.traffic`).
        stuck_s: Under traffic, a robot that gets no nearer its target for this long counts one
            stuck event (``EpisodeMetrics.stuck_events``).
    """

    decision_interval_s: float = 5.0
    speed_mps: float = 1.0
    load_s: float = 10.0
    unload_s: float = 10.0
    max_duration_s: float | None = None
    traffic: str = "none"
    stuck_s: float = 120.0

    def __post_init__(self) -> None:
        if self.traffic not in TRAFFIC_MODELS:
            raise ValueError(
                f"SimConfig.traffic must be one of {', '.join(TRAFFIC_MODELS)}; got "
                f"{self.traffic!r}"
            )
        if not (np.isfinite(self.stuck_s) and self.stuck_s > 0):
            raise ValueError(f"SimConfig.stuck_s must be a finite number > 0; got {self.stuck_s}")
        for name in ("decision_interval_s", "speed_mps"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"SimConfig.{name} must be a finite number > 0; got {value}")
        for name in ("load_s", "unload_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"SimConfig.{name} must be a finite number >= 0; got {value}")
        if self.max_duration_s is not None and not self.max_duration_s > 0:
            raise ValueError(f"SimConfig.max_duration_s must be > 0; got {self.max_duration_s}")


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """The outcome of :meth:`~warehouse_env.sim.simulator.Simulator.run`."""

    metrics: EpisodeMetrics
    trace: Trace
    steps: int
    wall_s: float
    truncated: bool
