"""Recording RL episodes: a wrapper that writes each episode of an environment as a recording.

``RecordEpisode(env, "runs/episode-{episode}.rec")`` snapshots the simulator behind any of the
package's environments (the per-robot ``PreSchedule`` env, the residual ``PreScheduleSectors``
env, with or without wrappers) after every ``step``, exactly as ``warehouse-bench simulate
--record`` does for an allocator (:class:`~warehouse_env.recording.episode.EpisodeRecorder`), and
when the episode ends (terminated or truncated) writes the recording there and puts its path in the
final step's ``info["recording"]``. ``warehouse-bench replay`` plays it beside any other
recording of the same scenario. The wrapper changes no observation, action or reward.

An env step may span several decision steps (the residual env's frame); the recording then holds
one snapshot per env step, and the robots' legs (rebuilt from the simulator's trace) still give
their exact positions at any time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from warehouse_env.recording.episode import EpisodeRecorder, save_recording
from warehouse_env.sim.metrics import compute_metrics
from warehouse_env.sim.simulator import EpisodeResult, Simulator

__all__ = ["RecordEpisode"]


def _simulator_of(env: gym.Env[Any, Any]) -> Simulator:
    core = getattr(env.unwrapped, "core", None)
    sim = getattr(core, "sim", None)
    if not isinstance(sim, Simulator):
        raise ValueError(
            f"RecordEpisode needs one of the package's environments (with a simulator core); "
            f"{type(env.unwrapped).__name__} has none, or reset() was not called"
        )
    return sim


class RecordEpisode(gym.Wrapper[Any, Any, Any, Any]):
    """Writes every episode of ``env`` as a recording (see the module docstring).

    Args:
        env: A ``warehouse_env`` environment, possibly wrapped.
        path: Where to write; ``{episode}`` (0, 1, ...) is replaced by the episode's index.
        meta: Extra metadata stored in every recording (JSON-serialisable values).
    """

    def __init__(
        self, env: gym.Env[Any, Any], path: str | Path, meta: dict[str, Any] | None = None
    ) -> None:
        super().__init__(env)
        self.path = str(path)
        self.meta = dict(meta or {})
        self.episode = -1
        self._recorder: EpisodeRecorder | None = None
        self.last_path: Path | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        observation, info = self.env.reset(**kwargs)
        self.episode += 1
        self._recorder = EpisodeRecorder(_simulator_of(self.env))
        return observation, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        if self._recorder is None:
            raise RuntimeError("call reset() before step()")
        observation, reward, terminated, truncated, info = self.env.step(action)
        self._recorder.observe()
        if terminated or truncated:
            info = dict(info)
            info["recording"] = str(self._write(truncated))
        return observation, reward, terminated, truncated, info

    def _write(self, truncated: bool) -> Path:
        assert self._recorder is not None
        sim = self._recorder.sim
        trace = sim.trace()
        result = EpisodeResult(
            metrics=compute_metrics(trace),
            trace=trace,
            steps=sim.steps,
            wall_s=0.0,
            truncated=truncated,
        )
        meta = {"policy": "env", "episode": self.episode, **self.meta}
        recording = self._recorder.finish(result, meta)
        self._recorder = None
        target = Path(self.path.format(episode=self.episode))
        target.parent.mkdir(parents=True, exist_ok=True)
        self.last_path = save_recording(recording, target)
        return self.last_path
