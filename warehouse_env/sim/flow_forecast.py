"""The flow oracle of a scenario: the most a forecast of its task flow can know.

``oracle-km`` knows the episode's realised counts, which no forecaster can: its gain over
``dwell-km`` mixes what is predictable with the luck of each Poisson draw. The flow oracle of a
wave-flow scenario (:meth:`~warehouse_env.flow.waves.WaveFlowModel.oracle_forecast`) knows the
waves and bursts that started before the forecast time exactly, and only the expectation of
those still to come: the most a forecaster reading the past could ever know. Through
``hybrid-km`` it measures the ceiling of foresight by forecast (``--predictor flow-oracle`` in
``simulate``, ``tables`` and the studies). It is privileged, a bound like ``oracle-km``: it reads
the scenario's generator, not the history.

The episode keeps ``flow_keep`` of the tasks the flow releases over its window
(:mod:`warehouse_env.sim.scenario`), so the forecast is the flow oracle's times ``flow_keep``
(its spread as a thinned Poisson count's). It does not know where the arrival window ends, as
no forecaster does.
"""

from __future__ import annotations

import numpy as np

from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.flow.waves import WaveFlowModel
from warehouse_env.sim.scenario import Scenario
from warehouse_env.types import Forecast

__all__ = ["FlowOracleForecaster"]

ORIGINS_PER_CALL = 256  # forecasts made per oracle call and cached (its cost is per call)


class FlowOracleForecaster:
    """``predict(history) -> Forecast`` from the scenario's wave flow (module docstring).

    Args:
        scenario: A wave-flow scenario (its ``flow`` is a :class:`WaveFlowModel`).
        horizon_frames: Frames forecast (>= 1).

    Raises:
        ValueError: A Poisson-flow scenario (no waves to know), or a bad horizon.
    """

    name = "flow-oracle"

    def __init__(self, scenario: Scenario, horizon_frames: int) -> None:
        if not isinstance(scenario.flow, WaveFlowModel):
            raise ValueError(
                "flow-oracle forecasts from a wave-flow scenario's generator; this scenario "
                "runs the Poisson flow (flow='poisson'), which has no waves to know"
            )
        h = horizon_frames
        if isinstance(h, bool) or not isinstance(h, int | np.integer) or h < 1:
            raise ValueError(f"horizon_frames must be an integer >= 1; got {h!r}")
        self.scenario = scenario
        self.horizon = int(h)
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def origin(self, history: TaskFlowDataset) -> int:
        """The model frame the forecast starts at: the one after ``history``'s last.

        Raises:
            ValueError: A history on another frame length, whose start is not a whole number
                of frames after the flow's calendar start, or that ends before the episode
                starts (an episode-only history, without the scenario's past, dates from the
                calendar's start): not this scenario's.
        """
        frame_s = self.scenario.config.frame_s
        if abs(history.interval_s - frame_s) > 1e-9:
            raise ValueError(
                f"flow-oracle: the history's frames are {history.interval_s} s, the "
                f"scenario's {frame_s} s"
            )
        calendar_start = np.datetime64(self.scenario.flow.config.start, "s")
        offset_s = float((history.start_time - calendar_start) / np.timedelta64(1, "s"))
        first = offset_s / frame_s
        if abs(first - round(first)) > 1e-6 or round(first) < 0:
            raise ValueError(
                f"flow-oracle: history {history.name!r} starts {offset_s:.0f} s after the flow's "
                "calendar start, not a whole number of frames on or after it: it is not this "
                "scenario's past (give hybrid-km the scenario's history as its past)"
            )
        origin = round(first) + history.num_frames
        start = self.scenario.config.start_frame
        if origin < start:
            raise ValueError(
                f"flow-oracle: history {history.name!r} ends at model frame {origin}, before the "
                f"episode's first frame {start}: it is not this scenario's past followed by the "
                "episode (give hybrid-km the scenario's history as its past)"
            )
        return origin

    def predict(self, history: TaskFlowDataset) -> Forecast:
        """The flow oracle's expectation over the next ``horizon`` frames, thinned to the
        episode's ``flow_keep``; ``mean`` and ``std`` of shape (λ, horizon)."""
        origin = self.origin(history)
        if origin not in self._cache:
            origins = origin + np.arange(ORIGINS_PER_CALL)
            flow: WaveFlowModel = self.scenario.flow  # type: ignore[assignment]
            mean, std = flow.oracle_forecast(origins, self.horizon, self.scenario.flow_scale)
            keep = self.scenario.flow_keep
            # A thinned count: mean k m, variance k^2 s^2 + k (1 - k) m.
            spread = np.sqrt(keep**2 * std**2 + keep * (1.0 - keep) * mean)
            for i, o in enumerate(origins.tolist()):
                self._cache[o] = (keep * mean[i].T, spread[i].T)
        mean, spread = self._cache[origin]
        return Forecast(
            mean=mean.copy(),
            std=spread.copy(),
            frame=history.num_frames,
            frame_s=history.interval_s,
        )
