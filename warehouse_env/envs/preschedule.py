"""The Gymnasium environment: one step is one hybrid allocation round."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from warehouse_env.envs.core import DecisionCore, EnvConfig, episode_of
from warehouse_env.world.warehouse import Warehouse


class PreScheduleEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """Robots on a warehouse roadmap serving a sparse, periodic task flow.

    ## Description
    A fleet of robots serves tasks (pick up at a storage node, drop off at a station) published
    by a task flow of several merchants with shifts, order waves and bursts. Every
    ``decision_interval_s`` seconds the agent decides, for each robot, whether to keep its plan,
    fetch one of the open real tasks, or pre-position where tasks are expected (a sector's centre,
    or one of its node candidates, where its next task is likely): the
    hybrid allocation decision of *Foresee and Act Ahead* (Cao et al.). Motion, service times and
    metrics come from :mod:`warehouse_env.sim.simulator`; collisions are not modelled (v0).

    ## Action Space
    ``MultiDiscrete([1 + K + λ + λ·C] * R)``: for each of the ``R`` robots a candidate index.
    ``0`` keeps the current plan; ``1..K`` fetches the task in open-task slot ``k - 1``;
    ``K+1..K+λ`` pre-positions at the centre of sector ``s``; ``K+λ+1 ..`` pre-positions at node
    candidate ``c`` of sector ``s`` (index ``K+λ+1+s·C+c``), serving that sector; both hold the
    robot until ``horizon_frames`` frames from now. ``K`` is ``max_open_tasks``, ``λ`` the
    number of sectors, ``C`` ``node_candidates`` (a sector's first anchor nodes: a greedy
    p-median of its storage nodes, fixed per map). Invalid choices (masked, out of range, a
    padding slot, a loaded robot) become keep-current and are counted in
    ``info["invalid_actions"]``; a task chosen by several robots goes to the lowest-numbered one
    (``info["conflicts"]`` counts the others). An action of the wrong shape or dtype raises
    ``ValueError``.

    ## Observation Space
    A ``Dict``:

    | key | shape | meaning |
    |---|---|---|
    | ``robot_node`` | (R,) int64 | node each robot stands at or reaches next |
    | ``robot_xy`` | (R, 2) float32 | its coordinates, metres |
    | ``robot_state`` | (R,) MultiDiscrete(4) | idle, to_pickup, prepositioning, loaded |
    | ``robot_ready_s`` | (R,) float32 | seconds until it is at ``robot_node`` and free |
    | ``task_valid`` | (K,) MultiBinary | slot holds an open task |
    | ``task_assigned`` | (K,) MultiBinary | a robot is fetching it |
    | ``task_xy`` | (K, 2) float32 | pickup coordinates |
    | ``task_sector`` | (K,) int64 | pickup sector, -1 for padding |
    | ``task_wait_s`` | (K,) float32 | seconds since it was published |
    | ``history`` | (λ, 12) float32 | tasks published per sector in the last 12 frames |
    | ``robot_task_slot`` | (R,) int64 | open-task slot each robot is fetching, -1 if none |
    | ``candidate_xy`` | (λ·C, 2) float32 | coordinates of the node candidates, sector-major |
    | ``cost`` | (R, K + λ + λ·C) float64 | distance (m) from each robot, once free, to each |
    |  |  | pickup, sector centre and node candidate; 0 on padding |
    | ``action_mask`` | (R, 1 + K + λ + λ·C) MultiBinary | valid candidates per robot |

    With :class:`~warehouse_env.envs.wrappers.ForecastObservation`, also ``forecast_mean`` and
    ``forecast_std`` of shape (λ, horizon).

    ## Starting State
    ``reset(seed=...)`` draws a scenario seed from ``self.np_random``: the task flow of the
    episode (and its history) and the robots' start nodes (random aisle nodes). All robots idle.
    ``reset(options={"scenario_seed": S, "run": R})`` plays the scenario that
    ``warehouse-bench simulate --seed S --run R`` simulates, to compare a policy with the
    simulator runs of the heuristics.

    ## Rewards
    Per step, ``r = -E / (R * Δ) - wait_penalty * W / R``: ``E`` is the robot-time (s) spent
    idle or moving empty during the step (so the first term is minus the step's ERR), ``W`` the
    number of published tasks not yet picked up at the end of the step, ``Δ`` the decision
    interval. The metrics of DESIGN 3.5 (ERR, MPT, MTR, throughput, ...) are in
    ``info["metrics"]`` at the end of the episode.

    ## Episode End
    ``terminated`` when every task of the episode is delivered. Truncation by ``TimeLimit``
    after ``max_episode_steps`` steps; by default the scenario's own limit, its arrival window
    plus 4 hours of steps (``ceil((arrival_window_s + 14400) / decision_interval_s)``, so it
    follows the ``tasks`` / ``arrival_window_s`` / ``robots`` / ``decision_interval_s``
    keywords). ``gymnasium.make(..., max_episode_steps=N)`` sets it in the env's config too
    (observation bounds, :func:`benchmarks.rl.ppo.run_env_episode`); see
    :mod:`warehouse_env.envs.limits`.

    ## Arguments
    ``gymnasium.make("warehouse_env/PreSchedule-v0", preset="small", map_file=None, sectors=None,
    robots=None, tasks=None, arrival_window_s=None, load="moderate", decision_interval_s=5.0,
    frame_s=30.0, horizon_frames=10, max_open_tasks=64, node_candidates=2, wait_penalty=0.1,
    seed=None, render_mode=None)``; ``load`` names the preset's load (classic-km utilisation:
    ``light`` ~60 %, ``moderate`` ~75 %, ``heavy`` ~90 %, ``saturated`` ~95 %).
    ``PreSchedule-{small,middle,large}-v0`` fix the preset. ``seed`` seeds the first reset when
    ``reset`` is called without one. ``render_mode`` is ``"rgb_array"`` or ``"human"``.

    ## Version History
    * v0: initial version; node candidates, ``robot_task_slot`` and ``candidate_xy`` and the
      ``load`` argument (default ``moderate``) added with node-level pre-positioning.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 8}  # noqa: RUF012

    def __init__(
        self,
        seed: int | None = None,
        render_mode: str | None = None,
        warehouse: Warehouse | None = None,
        **settings: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None; "
                f"got {render_mode!r}"
            )
        self.config = EnvConfig(**settings)  # the keywords of EnvConfig; validated there
        self.core = DecisionCore(self.config, warehouse)
        self.config = self.core.config  # with a map file's window resolved
        self.observation_space = self.core.observation_space  # type: ignore[assignment]
        self.action_space = self.core.action_space
        self.render_mode = render_mode
        self._default_seed = seed

    @property
    def warehouse(self) -> Warehouse:
        return self.core.warehouse

    def max_episode_steps(self) -> int:
        """The episode limit of the config (the scenario's default when none was given)."""
        return self.config.max_steps()

    def set_max_episode_steps(self, steps: int) -> None:
        """Sets the episode limit in the config and the observation bounds that follow it.

        :class:`~warehouse_env.envs.limits.ScenarioTimeLimit` calls it, so that
        ``gymnasium.make(..., max_episode_steps=N)`` reaches the config.
        """
        self.core.set_max_episode_steps(steps)
        self.config = self.core.config
        self.observation_space = self.core.observation_space  # type: ignore[assignment]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        if seed is None and self._default_seed is not None:
            seed, self._default_seed = self._default_seed, None
        super().reset(seed=seed)
        scenario_seed, run = episode_of(self.np_random, options)
        self.core.new_episode(scenario_seed, run)
        obs = self.core.observe()
        info = {
            "scenario_seed": scenario_seed,
            "time_s": 0.0,
            "tasks": self.core.scenario_config.tasks,
        }
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, info = self.core.step(action)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return self.core.render(self.render_mode)

    def close(self) -> None:
        self.core.close_viewer()
