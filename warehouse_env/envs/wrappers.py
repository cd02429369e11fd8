"""Wrappers: forecasts in the observation, and the oracle forecaster for upper bounds.

:class:`ForecastObservation` calls any object with ``predict(history) -> Forecast`` once per
task-flow frame (every ``frame_s`` seconds of simulated time) and adds the forecast's mean and
uncertainty per sector and horizon frame to the observation. ``history`` is a
:class:`~warehouse_env.flow.formats.TaskFlowDataset` holding ``history_days`` of the scenario's past
(drawn from the same task-flow model as the episode, never the episode itself) followed by the
episode's complete frames so far, so predictors that need a day back (seasonal naive) or the
calendar (historical average) work from the first step.

:class:`OracleForecaster` reads the true future flow from the simulator: wrapped with it, the
environment shows what a perfect predictor would; it is the upper bound of what prediction can
give (oracle-km).
"""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from warehouse_env.envs.core import MAX_COUNT, DecisionCore
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.types import Forecast


class Forecaster(Protocol):
    """Anything that predicts the coming task flow from the past."""

    def predict(self, history: TaskFlowDataset) -> Forecast: ...


class OracleForecaster:
    """The true future task counts of the running episode (privileged; an upper bound).

    Args:
        env: The environment (any wrapper of a PreSchedule env, or its ``DecisionCore``).
        horizon_frames: Frames to reveal; the env's ``horizon_frames`` when None.
    """

    name = "oracle"

    def __init__(self, env: Any, horizon_frames: int | None = None) -> None:
        self._core = _core_of(env)
        self.horizon = horizon_frames or self._core.config.horizon_frames

    def predict(self, history: TaskFlowDataset) -> Forecast:
        sim = self._core._require_sim()
        # The frame after the last complete one is the current frame: reveal it and what follows.
        future = sim.future_counts(self.horizon).T.astype(np.float64)  # (λ, horizon)
        return Forecast(
            mean=future,
            std=np.zeros_like(future),
            frame=history.num_frames,
            frame_s=history.interval_s,
        )


def _core_of(env: Any) -> DecisionCore:
    if isinstance(env, DecisionCore):
        return env
    core = getattr(getattr(env, "unwrapped", env), "core", None)
    if not isinstance(core, DecisionCore):
        raise TypeError(f"{env!r} is not a warehouse_env PreSchedule environment")
    return core


class ForecastObservation(
    gym.ObservationWrapper[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]
):
    """Adds ``forecast_mean`` and ``forecast_std`` (λ, horizon) to a PreSchedule observation.

    Args:
        env: A ``warehouse_env/PreSchedule-*`` environment.
        predictor: Any object with ``predict(history) -> Forecast``.
        horizon_frames: Forecast frames shown; the env's ``horizon_frames`` when None. The
            predictor must return at least this many.
        history_days: Days of pre-episode history in front of the episode's frames.

    The forecast is shown in the units of the env's other task counts: divided by the env's
    ``count_scale`` where it has one (``PreScheduleSectors``, whose observation is
    normalised), raw counts otherwise.

    Raises:
        ValueError: When the predictor returns a forecast of the wrong shape or with NaN (the
            message names the predictor and the shape).
    """

    def __init__(
        self,
        env: gym.Env,
        predictor: Forecaster,
        horizon_frames: int | None = None,
        history_days: float = 1.0,
    ) -> None:
        super().__init__(env)
        self.core = _core_of(env)
        self.predictor = predictor
        self.horizon = horizon_frames or self.core.config.horizon_frames
        self.history_days = history_days
        lam = self.core.num_sectors
        self.scale = float(getattr(env.unwrapped, "count_scale", 1.0))
        high = MAX_COUNT / self.scale
        box = spaces.Box(0.0, high, shape=(lam, self.horizon), dtype=np.float32)
        inner = env.observation_space
        assert isinstance(inner, spaces.Dict)
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {**inner.spaces, "forecast_mean": box, "forecast_std": box}
        )
        self._past: TaskFlowDataset | None = None
        self._frame = -1
        self._forecast: Forecast | None = None

    def reset(self, **kwargs: Any) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        scenario = self.core.scenario
        assert scenario is not None
        self._past = scenario.history(self.history_days)
        self._frame = -1
        return self.observation(obs), info

    def history(self) -> TaskFlowDataset:
        """The pre-episode history plus the episode's complete frames so far."""
        sim = self.core._require_sim()
        assert self._past is not None
        frames = int(np.floor(sim.now_s / sim.tasks.frame_s))
        return self._past.extended(sim.published_history(frames))

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        sim = self.core._require_sim()
        frame = int(np.floor(sim.now_s / sim.tasks.frame_s))
        if frame != self._frame or self._forecast is None:
            forecast = self.predictor.predict(self.history())
            name = getattr(self.predictor, "name", type(self.predictor).__name__)
            if not isinstance(forecast, Forecast):
                raise ValueError(
                    f"predictor {name} returned {type(forecast).__name__}, not a Forecast"
                )
            if (
                forecast.num_sectors != self.core.num_sectors
                or forecast.horizon_frames < self.horizon
            ):
                raise ValueError(
                    f"predictor {name} returned a forecast of shape {forecast.mean.shape}; the env "
                    f"needs ({self.core.num_sectors}, >= {self.horizon})"
                )
            self._forecast = forecast
            self._frame = frame
            self.core.last_forecast = forecast
        f, scale = self._forecast, self.scale
        high = MAX_COUNT / scale
        return {
            **observation,
            "forecast_mean": np.clip(f.mean[:, : self.horizon] / scale, 0.0, high).astype(
                np.float32
            ),
            "forecast_std": np.clip(f.std[:, : self.horizon] / scale, 0.0, high).astype(np.float32),
        }
