"""The episode limit of the registered environments, kept in step with their config.

Why a wrapper of our own: a registered spec holds one ``max_episode_steps`` per id, fixed when the
id is registered, but the limit the envs document is the scenario's own (its arrival window plus
4 hours of steps), which moves with the ``tasks`` / ``arrival_window_s`` / ``robots`` /
``decision_interval_s`` keywords given to ``gymnasium.make``. And ``gymnasium.make(...,
max_episode_steps=N)`` only wraps the env in a ``TimeLimit``: it never passes ``N`` to the env,
whose observation bounds (``task_wait_s``) and evaluation helper
(:func:`benchmarks.rl.ppo.run_env_episode`) read the limit from the env's config.

So the ids are registered with no ``max_episode_steps`` and with :class:`ScenarioTimeLimit` as an
additional wrapper, which ``gymnasium.make`` puts on top of everything else. It takes the limit from
a ``TimeLimit`` below it (the one ``make(..., max_episode_steps=N)`` added) or else from the env's
own config, writes it into the env's config (which rebuilds the observation space) and truncates
there. ``env.spec.max_episode_steps`` reports it, and ``gymnasium.make(env.spec)`` rebuilds the same
env (the spec also carries a map file's resolved arrival window). ``max_episode_steps=-1`` cannot
switch the limit off: it only removes gymnasium's ``TimeLimit``, and this one then applies the
scenario's default.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec, WrapperSpec
from gymnasium.wrappers import TimeLimit

WRAPPER_SPEC = WrapperSpec(
    name="ScenarioTimeLimit",
    entry_point="warehouse_env.envs.limits:ScenarioTimeLimit",
    kwargs={},
)


@runtime_checkable
class LimitedEnv(Protocol):
    """An env whose config knows its episode limit (the PreSchedule envs)."""

    def max_episode_steps(self) -> int:
        """The limit in the env's config (the scenario's default when none was given)."""

    def set_max_episode_steps(self, steps: int) -> None:
        """Writes ``steps`` into the env's config (and the spaces that depend on it)."""


def _limit_below(env: gym.Env[Any, Any]) -> int | None:
    """The ``max_episode_steps`` of the outermost ``TimeLimit`` in ``env``'s chain, if any."""
    current: Any = env
    while isinstance(current, gym.Wrapper):
        if isinstance(current, TimeLimit):
            return int(current._max_episode_steps)
        current = current.env
    return None


class ScenarioTimeLimit(TimeLimit[Any, Any]):
    """A ``TimeLimit`` that follows, and is followed by, the env's config.

    Args:
        env: A PreSchedule env (any wrapper chain over one).
        max_episode_steps: The limit; when None, that of a ``TimeLimit`` already in the chain,
            else the env config's own (the scenario's default).

    Raises:
        TypeError: When the unwrapped env has no config limit (not a PreSchedule env).
    """

    def __init__(self, env: gym.Env[Any, Any], max_episode_steps: int | None = None) -> None:
        target = env.unwrapped
        if not isinstance(target, LimitedEnv):
            raise TypeError(f"{type(target).__name__} has no max_episode_steps in its config")
        steps = max_episode_steps or _limit_below(env) or target.max_episode_steps()
        target.set_max_episode_steps(int(steps))
        super().__init__(env, int(steps))

    @property
    def spec(self) -> EnvSpec | None:  # type: ignore[override]  # as TimeLimit's
        """The env's spec with this wrapper listed and ``max_episode_steps`` set to its limit."""
        if self._cached_spec is not None:
            return self._cached_spec
        spec = gym.Wrapper.spec.fget(self)  # type: ignore[attr-defined]  # a deep copy, ours
        if spec is not None:
            spec.max_episode_steps = self._max_episode_steps
            # A map file's window is resolved when the env is built (its load calibration, or
            # an estimate): the spec carries it, so gymnasium.make(env.spec) is the same env.
            config = getattr(self.env.unwrapped, "config", None)
            window = getattr(config, "arrival_window_s", None)
            if window is not None:
                spec.kwargs = {**spec.kwargs, "arrival_window_s": window}
        self._cached_spec = spec
        return spec
