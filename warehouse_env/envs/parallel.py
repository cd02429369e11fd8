"""The PettingZoo ``ParallelEnv``: one agent per robot over the same decision core."""

from __future__ import annotations

import functools
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from warehouse_env.envs.core import DecisionCore, EnvConfig
from warehouse_env.world.warehouse import Warehouse

SHARED_KEYS = (
    "robot_xy",
    "robot_state",
    "task_valid",
    "task_assigned",
    "task_xy",
    "task_sector",
    "task_wait_s",
    "history",
    "candidate_xy",
)


class PreScheduleParallelEnv(ParallelEnv):
    """Multi-agent version of :class:`~warehouse_env.envs.preschedule.PreScheduleEnv`.

    Agents ``robot_0 .. robot_{R-1}``. Each agent's action is one ``Discrete(1 + K + λ + λ·C)``
    candidate (keep, a task slot, a sector centre, a node candidate: the same rules as the
    single-agent env, conflicts resolved the same way). Each agent observes a ``Dict`` with the
    shared part of the single-agent observation (all robots' positions and states, the open-task
    slots, the sector history, the node candidates) plus its own ``node``, ``xy``, ``state``,
    ``ready_s``, ``cost`` row (K + λ + λ·C,) and ``action_mask`` (1 + K + λ + λ·C,). The reward
    is shared: every agent gets the team reward of the single-agent env. ``terminations`` are all
    True when every task is delivered, ``truncations`` all True after ``max_episode_steps``.
    Same arguments as the single-agent env.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array", "human"],
        "name": "preschedule_v0",
        "render_fps": 8,
    }

    def __init__(
        self,
        seed: int | None = None,
        render_mode: str | None = None,
        warehouse: Warehouse | None = None,
        **settings: Any,
    ) -> None:
        self.config = EnvConfig(**settings)  # the keywords of EnvConfig; validated there
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.core = DecisionCore(self.config, warehouse)
        self.config = self.core.config  # with a map file's window resolved
        self.render_mode = render_mode
        self.possible_agents = [f"robot_{i}" for i in range(self.core.num_robots)]
        self.agents: list[str] = []
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self._max_steps = self.config.max_steps()
        self._steps = 0
        self._default_seed = seed
        self._rng = np.random.default_rng(seed)
        global_space = self.core.observation_space
        k_plus = self.core.num_cost_columns
        self._agent_space = spaces.Dict(
            {
                **{key: global_space[key] for key in SHARED_KEYS},
                "node": spaces.Box(
                    0, self.core.warehouse.roadmap.num_nodes - 1, shape=(), dtype=np.int64
                ),
                "xy": spaces.Box(0.0, self.core.extent_m, shape=(2,), dtype=np.float32),
                "state": spaces.Discrete(4),
                "ready_s": spaces.Box(0.0, self.core.far_m, shape=(), dtype=np.float32),
                "cost": spaces.Box(0.0, self.core.far_m, shape=(k_plus,), dtype=np.float64),
                "action_mask": spaces.MultiBinary(self.core.num_candidates),
            }
        )

    @functools.cache  # noqa: B019 - one space object per agent, as PettingZoo asks
    def observation_space(self, agent: str) -> spaces.Dict:
        self._check_agent(agent)
        return self._agent_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Discrete:
        self._check_agent(agent)
        return spaces.Discrete(self.core.num_candidates)

    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise KeyError(
                f"unknown agent {agent!r}; agents are robot_0..robot_{len(self._index) - 1}"
            )

    def _split(self, obs: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
        shared = {key: obs[key] for key in SHARED_KEYS}
        out = {}
        for agent in self.agents:
            i = self._index[agent]
            out[agent] = {
                **shared,
                "node": np.asarray(obs["robot_node"][i], dtype=np.int64),
                "xy": obs["robot_xy"][i],
                "state": int(obs["robot_state"][i]),
                "ready_s": np.asarray(obs["robot_ready_s"][i], dtype=np.float32),
                "cost": obs["cost"][i],
                "action_mask": obs["action_mask"][i],
            }
        return out

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
        if seed is None and self._default_seed is not None:
            seed, self._default_seed = self._default_seed, None
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        scenario_seed = int(self._rng.integers(0, 2**31 - 1))
        self.core.new_episode(scenario_seed)
        self.agents = list(self.possible_agents)
        self._steps = 0
        obs = self._split(self.core.observe())
        infos = {agent: {"scenario_seed": scenario_seed} for agent in self.agents}
        return obs, infos

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, dict[str, Any]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.agents:
            raise RuntimeError("the episode is over; call reset()")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions for unknown or finished agents: {sorted(unknown)}")
        action = np.zeros(self.core.num_robots, dtype=np.int64)  # missing agents keep their plan
        for agent, choice in actions.items():
            value = np.asarray(choice)
            if value.shape != () or not np.issubdtype(value.dtype, np.integer):
                raise ValueError(
                    f"{agent}: an action is one integer candidate index; got {choice!r}"
                )
            action[self._index[agent]] = int(value)
        obs, reward, terminated, info = self.core.step(action)
        self._steps += 1
        truncated = not terminated and self._steps >= self._max_steps
        agents = list(self.agents)
        observations = self._split(obs)
        rewards = {agent: reward for agent in agents}
        terminations = {agent: terminated for agent in agents}
        truncations = {agent: truncated for agent in agents}
        infos = {agent: dict(info) for agent in agents}
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.core.render(self.render_mode)

    def close(self) -> None:
        self.core.close_viewer()
