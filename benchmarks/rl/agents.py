"""The residual and maskable PPO agents: their environments, their files, and playing them.

Two training scripts write these agents, each as ``NAME.zip`` (stable-baselines3 / sb3-contrib)
with ``NAME.json`` beside it holding what rebuilds the environment it was trained in:

``MODEL.zip`` may also be the bare name of an agent shipped in ``benchmarks/rl/shipped/``
(:func:`~benchmarks.rl.ppo.shipped_agents`): ``residual-ppo:NAME``.

* ``residual-ppo:MODEL.zip`` (``benchmarks/rl/train_residual.py``): PPO on
  ``warehouse_env/PreScheduleSectors-v0``, the residual env (how many robots to hold per sector
  every 30 s frame, real tasks served by null-km's matcher), optionally with a forecast in the
  observation (:data:`FORECASTS`);
* ``maskable-ppo:MODEL.zip`` (``benchmarks/rl/train_maskable.py``): sb3-contrib's MaskablePPO on
  the per-robot env ``warehouse_env/PreSchedule-v0``, the env's ``action_mask`` flattened as
  MaskablePPO wants it (:class:`FlatActionMask`).

``warehouse-bench simulate --policy residual-ppo:MODEL.zip`` (and ``tables``, the leaderboard,
through :func:`benchmarks.runs.run_on_scenario`) calls :func:`play_agent`: the env is rebuilt for
the scenario simulate built (its fleet, tasks, window and warehouse, reset to its seed and run,
and checked to hold the very same tasks), the agent plays it deterministically, and the
simulator's episode metrics come back. A model trained for another fleet or map, or whose
observation or action space differs from the env's, is a ``ValueError`` saying so.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import warehouse_env  # registers the environments
from benchmarks.rl.ppo import env_settings_path, resolve_model, shipped_agents
from warehouse_env.flow.waves import WaveFlowModel

AGENT_KINDS = ("residual-ppo", "maskable-ppo")
ENV_IDS = {
    "residual-ppo": "warehouse_env/PreScheduleSectors-v0",
    "maskable-ppo": "warehouse_env/PreSchedule-v0",
}
FORECASTS = ("none", "historical-average", "moving-average", "oracle")
Observation = dict[str, np.ndarray]


def agent_kind(policy: str) -> str | None:
    """``"residual-ppo"`` for ``"residual-ppo:MODEL.zip"`` (likewise maskable-ppo), else None."""
    kind, sep, _ = policy.partition(":")
    return kind if sep and kind in AGENT_KINDS else None


# ---------------------------------------------------------------------- environments
class PastFittedPredictor:
    """A registered predictor fitted on each episode's own past, never on the episode itself.

    :class:`~warehouse_env.envs.wrappers.ForecastObservation` calls :meth:`predict` once per frame;
    when the env has started a new scenario since the last fit, the predictor is fitted afresh
    on ``fit_days`` of that scenario's history (as ``simulate``'s hybrid-km is). Cheap for the
    statistical predictors (historical-average: milliseconds on 7 days of 30 s frames).

    Args:
        name: A registered predictor (``predictors.available()``).
        env: The PreSchedule or PreScheduleSectors env (any wrapper chain over one).
        horizon: Frames it forecasts.
        fit_days: Days of the scenario's past it is fitted on.
    """

    def __init__(self, name: str, env: gym.Env[Any, Any], horizon: int, fit_days: float) -> None:
        self.name = name
        self.horizon = horizon
        self.fit_days = fit_days
        self._core = env.unwrapped.core  # type: ignore[attr-defined]
        self._fitted_on: Any = None
        self._model: Any = None

    def predict(self, history: Any) -> Any:
        import predictors

        scenario = self._core.scenario
        if scenario is not self._fitted_on:
            self._model = predictors.make(self.name, horizon=self.horizon)
            self._model.fit(scenario.history(self.fit_days))
            self._fitted_on = scenario
        return self._model.predict(history)


def make_env(settings: dict[str, Any], warehouse: Any = None) -> gym.Env[Any, Any]:
    """The environment an agent of ``settings`` (its JSON file) is trained and played in.

    Args:
        settings: ``kind``, ``env`` (the ``gymnasium.make`` keywords) and, for residual-ppo,
            ``forecast`` (one of :data:`FORECASTS`) with ``forecast_history_days`` (days of past
            in front of the episode in the forecaster's input) and ``fit_days``.
        warehouse: A built warehouse to reuse (simulate's), instead of building the preset's.

    Raises:
        ValueError: An unknown kind or forecast.
    """
    kind = settings.get("kind")
    if kind not in ENV_IDS:
        raise ValueError(f"unknown agent kind {kind!r}; known: {', '.join(AGENT_KINDS)}")
    extra = {} if warehouse is None else {"warehouse": warehouse}
    env = gym.make(ENV_IDS[kind], **settings["env"], **extra)
    if kind == "maskable-ppo":
        return FlatActionMask(env)
    forecast = settings.get("forecast", "none")
    if forecast == "none":
        return env
    from warehouse_env.envs.wrappers import ForecastObservation, OracleForecaster

    horizon = int(settings["env"].get("horizon_frames", 10))
    predictor: Any
    if forecast == "oracle":
        predictor = OracleForecaster(env, horizon)
    elif forecast in FORECASTS:
        predictor = PastFittedPredictor(
            forecast, env, horizon, float(settings.get("fit_days", 7.0))
        )
    else:
        raise ValueError(f"unknown forecast {forecast!r}; one of {', '.join(FORECASTS)}")
    days = float(settings.get("forecast_history_days", 1.0))
    return ForecastObservation(env, predictor, horizon_frames=horizon, history_days=days)


def flat_mask(observation: Observation) -> np.ndarray:
    """The per-robot env's ``action_mask`` (R, 1+K+λ+λ·C) as MaskablePPO takes it for its
    ``MultiDiscrete([1+K+λ+λ·C] * R)`` action: robot-major, one flag per candidate. # (R·n,)"""
    return np.asarray(observation["action_mask"], dtype=bool).reshape(-1)


class FlatActionMask(gym.Wrapper[Observation, np.ndarray, Observation, np.ndarray]):
    """Adds ``action_masks()`` (what sb3-contrib's MaskablePPO calls before each step): the
    flattened ``action_mask`` of the latest observation (:func:`flat_mask`)."""

    def __init__(self, env: gym.Env[Observation, np.ndarray]) -> None:
        super().__init__(env)
        self._last: Observation | None = None

    def reset(self, **kwargs: Any) -> tuple[Observation, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._last = obs
        return obs, info

    def step(self, action: np.ndarray) -> tuple[Observation, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._last = obs
        return obs, reward, terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """The valid candidates of every robot, flattened. # (R·n,) bool"""
        if self._last is None:
            raise RuntimeError("call reset() before action_masks()")
        return flat_mask(self._last)


def describe_env(env: gym.Env[Any, Any]) -> dict[str, Any]:
    """What a model is tied to beyond its spaces: the fleet size and the map's name."""
    base = env.unwrapped
    return {"robots": int(base.core.num_robots), "map": str(base.core.warehouse.name)}  # type: ignore[attr-defined]


# ---------------------------------------------------------------------- files
def save_agent(model: Any, path: str | Path, settings: dict[str, Any]) -> Path:
    """Saves ``model`` as ``path`` (``.zip`` added when missing) and ``settings`` beside it as
    JSON; returns the ``.zip`` path."""
    stem = Path(path).with_suffix("") if Path(path).suffix == ".zip" else Path(path)
    stem.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(stem))
    zipped = Path(f"{stem}.zip")
    if settings.get("name") and stem.name != "best_model":
        # best_model is the agent; another file of the same training (last_model) is named
        # apart, so the two never share a row of a table.
        settings = {**settings, "name": f"{settings['name']}/{stem.name}"}
    env_settings_path(zipped).write_text(json.dumps(settings, indent=2))
    return zipped


def model_file(kind: str, model: str | Path) -> Path:
    """The archive of ``model``: a path (``.zip`` optional) or the name of a shipped agent.

    Raises:
        ValueError: Neither a file nor a shipped agent (the message lists those).
    """
    path = resolve_model(model)
    if path.is_file():
        return path
    shipped = ", ".join(shipped_agents()) or "none"
    raise ValueError(f"no {kind} model at {path} (and no shipped agent of that name: {shipped})")


def load_agent(kind: str, model_path: str | Path) -> tuple[Any, dict[str, Any]]:
    """Loads a saved residual-ppo or maskable-ppo model and its settings.

    Raises:
        ValueError: The file or its settings JSON is missing, the settings are another kind's,
            or the archive does not load (the message says which).
    """
    path = model_file(kind, model_path)
    json_path = env_settings_path(path)
    if not json_path.exists():
        raise ValueError(
            f"{json_path} is missing: a {kind} model needs the env settings its training script "
            "saved beside it"
        )
    settings = json.loads(json_path.read_text())
    if settings.get("kind") != kind:
        raise ValueError(
            f"{path} was saved as a {settings.get('kind') or 'ppo'} model (its {json_path.name}); "
            f"play it as {settings.get('kind') or 'ppo'}:{path}"
        )
    algorithm: Any
    if kind == "maskable-ppo":
        try:
            import sb3_contrib
        except ImportError as exc:
            raise ValueError("maskable-ppo needs sb3-contrib: pip install -e '.[rl]'") from exc
        algorithm = sb3_contrib.MaskablePPO
    else:
        import stable_baselines3

        algorithm = stable_baselines3.PPO
    try:
        model = algorithm.load(str(path), device="cpu")
    except Exception as exc:  # sb3 raises zipfile/pickle/key errors for bad archives
        raise ValueError(f"{path} is not a loadable {kind} model: {exc}") from exc
    return model, settings


def agent_policy(kind: str, model: Any) -> Callable[[Observation], np.ndarray]:
    """The deterministic action of ``model`` for an observation (masked for maskable-ppo)."""
    if kind == "maskable-ppo":
        return lambda obs: model.predict(obs, deterministic=True, action_masks=flat_mask(obs))[0]
    return lambda obs: model.predict(obs, deterministic=True)[0]


def _space_mismatch(model_space: Any, env_space: Any) -> str | None:
    """The first difference between two spaces that a trained policy cannot absorb."""
    if isinstance(env_space, gym.spaces.Dict) and isinstance(model_space, gym.spaces.Dict):
        if set(model_space.spaces) != set(env_space.spaces):
            return f"keys {sorted(model_space.spaces)} vs {sorted(env_space.spaces)}"
        for key, space in env_space.spaces.items():
            if model_space[key].shape != space.shape:
                return f"{key!r} of shape {model_space[key].shape} vs {space.shape}"
        return None
    if isinstance(env_space, gym.spaces.MultiDiscrete):
        if not isinstance(model_space, gym.spaces.MultiDiscrete):
            return f"{model_space} vs {env_space}"
        if not np.array_equal(model_space.nvec, env_space.nvec):
            return f"MultiDiscrete{model_space.nvec.tolist()} vs {env_space.nvec.tolist()}"
        return None
    return None if model_space.shape == env_space.shape else f"{model_space} vs {env_space}"


def check_compatible(
    kind: str, model_path: str | Path, model: Any, settings: dict[str, Any], env: gym.Env[Any, Any]
) -> None:
    """Raises ``ValueError`` when ``model`` was trained for another fleet, map or spaces."""
    here = describe_env(env)
    robots, map_name = settings.get("robots"), settings.get("map")
    if (robots, map_name) != (here["robots"], here["map"]):
        hint = f"--robots {robots}" + (
            f" --preset {map_name}" if map_name in warehouse_env.PRESETS else ""
        )
        raise ValueError(
            f"the {kind} model {model_path} was trained for {robots} robots on the {map_name} "
            f"map; this scenario has {here['robots']} robots on {here['map']} (pass {hint})"
        )
    for what, mine, theirs in (
        ("observation", model.observation_space, env.observation_space),
        ("action", model.action_space, env.action_space),
    ):
        diff = _space_mismatch(mine, theirs)
        if diff:
            raise ValueError(
                f"the {kind} model {model_path} does not fit this environment: its {what} space "
                f"differs ({diff}, model vs env); retrain it for these settings"
            )


# ---------------------------------------------------------------------- playing
def play_agent(
    policy: str, scenario: Any, decision_interval_s: float, max_steps: int | None = None
) -> dict[str, Any]:
    """Plays ``residual-ppo:MODEL.zip`` or ``maskable-ppo:MODEL.zip`` on ``scenario``.

    The env keeps the model's own settings (its spaces) with the world replaced by the
    scenario's: fleet, tasks, window, frame, warehouse, and ``decision_interval_s``.

    Returns:
        The simulator's episode metrics, ``steps``, ``truncated`` and ``sim_wall_s``.

    Raises:
        ValueError: Not an agent name, a model for another fleet / map / spaces, or an env that
            did not rebuild the scenario's tasks (e.g. a Poisson-flow or lifelong scenario).
    """
    import time

    import torch

    from benchmarks.rl.ppo import run_env_episode

    kind = agent_kind(policy)
    if kind is None:
        names = ", ".join(f"{k}:MODEL.zip" for k in AGENT_KINDS)
        raise ValueError(f"{policy!r} is not one of {names}")
    path = policy.partition(":")[2]
    model, settings = load_agent(kind, path)
    if not isinstance(scenario.flow, WaveFlowModel):
        raise ValueError(f"{kind} agents play the wave flow only (the env's); drop --flow poisson")
    config = scenario.config
    world = {
        "robots": int(config.robots),
        "tasks": int(config.tasks),
        "arrival_window_s": float(config.arrival_window_s),
        "frame_s": float(config.frame_s),
        "decision_interval_s": float(decision_interval_s),
    }
    played = {**settings, "env": {**settings["env"], **world}}
    if kind == "residual-ppo":  # the reward does not change a played episode; skip its cost
        played["env"]["reward"] = "wait"
    env = make_env(played, warehouse=scenario.warehouse)
    check_compatible(kind, path, model, settings, env)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one small forward pass per step: more threads only contend
    try:
        start = time.perf_counter()
        act = agent_policy(kind, model)
        out = run_env_episode(env, act, scenario.seed, scenario.run, max_steps)
        out["sim_wall_s"] = time.perf_counter() - start
    finally:
        torch.set_num_threads(threads)
    rebuilt = env.unwrapped.core.scenario.tasks  # type: ignore[attr-defined]
    same = len(rebuilt) == len(scenario.tasks) and all(
        np.array_equal(getattr(rebuilt, name), getattr(scenario.tasks, name))
        for name in ("publish_s", "pickup", "sector")
    )
    if not same:
        raise ValueError(
            f"the {kind} environment did not rebuild this scenario's tasks (RL agents play the "
            "preset's wave flow only; not a Poisson-flow or lifelong scenario)"
        )
    return out
