"""The decision core shared by the Gymnasium and PettingZoo adapters.

One decision step of the environments is one allocation round of the simulator
(:mod:`warehouse_env.sim.simulator`). The core turns the simulator state into fixed-shape arrays
(observations), a per-robot discrete action into an
:class:`~warehouse_env.sim.allocation.Assignment`, and the step into a reward. The adapters only
wrap it in their APIs.

Candidates of robot ``r`` (the action of one robot is an index into them):

* ``0``: keep the current plan;
* ``1 .. K``: fetch the task in open-task slot ``k - 1`` (slots hold the oldest ``K =
  max_open_tasks`` published tasks not yet picked up, in publish order);
* ``K + 1 .. K + λ``: pre-position at the centre of sector ``s`` (until ``horizon_frames`` frames
  from now; the same choice again renews the hold);
* ``K + λ + 1 .. K + λ + λ·C``: pre-position at node candidate ``c`` of sector ``s`` (index
  ``K + λ + 1 + s·C + c``), serving that sector. The ``C = node_candidates`` candidates of a
  sector are its first anchor nodes (greedy p-median of its storage nodes,
  :mod:`warehouse_env.world.placement`): where the sector's next task is likely. The set is fixed
  per map, so the spaces stay bounded; their coordinates are in the observation.

Invalid choices never crash and never corrupt state: a masked or out-of-range choice is treated
as keep-current and counted in ``info["invalid_actions"]``; a task slot chosen by several robots
goes to the lowest-numbered of them, the others keep their plan, counted in
``info["conflicts"]``. A loaded robot can only keep its plan. Choosing a task another robot holds
takes it from that robot (which stops where it is), as the simulator's rules say.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from gymnasium import spaces

from warehouse_env.sim.allocation import AssignKind, Assignment
from warehouse_env.sim.mapscenario import (
    MAP_FILE_ROBOTS,
    MAP_FILE_TASKS,
    cached_calibration,
    estimated_window_s,
)
from warehouse_env.sim.metrics import EpisodeMetrics
from warehouse_env.sim.scenario import Scenario, ScenarioConfig, build_scenario, load_window_s
from warehouse_env.sim.simulator import SimConfig, Simulator
from warehouse_env.types import RobotState
from warehouse_env.world.distances import NodeDistances
from warehouse_env.world.layouts import DEFAULT_LOAD, PRESETS, check_load, preset
from warehouse_env.world.mapfile import bundled_maps, resolve_map_path
from warehouse_env.world.placement import sector_anchors
from warehouse_env.world.warehouse import Warehouse

HISTORY_FRAMES = 12
MAX_COUNT = 1.0e4  # upper bound of a count in an observation (Box spaces need finite bounds)


@dataclass(frozen=True, kw_only=True)
class EnvConfig:
    """Settings of the pre-scheduling environments (see the env class docstrings).

    Attributes:
        preset: ``small``, ``middle`` or ``large`` (ignored when ``map_file`` is given).
        map_file: An octile ``.map`` or roadmap ``.json`` file, or the name of a bundled map
            (``warehouse_small``, ``warehouse_large``), instead of a preset.
        sectors: Sector count for ``map_file`` (default about sqrt(storage / 10)).
        robots: Fleet size (the preset's when None; 20 for map files).
        tasks: Real tasks per episode (the preset's when None; 2000 for map files).
        arrival_window_s: Publish window (when None: the preset's window at ``load``, scaled to
            the fleet and tasks; for a map file, the window of ``load`` from the map's cached
            load calibration, else an estimate with a warning: :func:`map_file_window_s`).
        load: The load (:data:`~warehouse_env.world.layouts.LOADS`), default ``moderate``.
        decision_interval_s: Seconds per step.
        frame_s: Frame of the task flow (history window, forecasts).
        horizon_frames: How long a pre-positioning holds, and the forecast horizon.
        max_open_tasks: Open-task slots ``K`` in the observation and action.
        node_candidates: Node candidates ``C`` per sector in the action (0: sector centres only).
        wait_penalty: Reward penalty per waiting task per step, relative to one empty robot.
        max_episode_steps: Truncation (TimeLimit) after this many steps; None = the arrival
            window plus 4 hours.
        traffic: The simulator's traffic model, "none" (free flow) or "pibt" (one robot per
            cell, planned collision-free; :mod:`warehouse_env.sim.traffic`). The spaces are the
            same under both.
    """

    preset: str = "small"
    map_file: str | None = None
    sectors: int | None = None
    robots: int | None = None
    tasks: int | None = None
    arrival_window_s: float | None = None
    load: str = DEFAULT_LOAD
    decision_interval_s: float = 5.0
    frame_s: float = 30.0
    horizon_frames: int = 10
    max_open_tasks: int = 64
    node_candidates: int = 2
    wait_penalty: float = 0.1
    max_episode_steps: int | None = None
    traffic: str = "none"

    def __post_init__(self) -> None:
        SimConfig(decision_interval_s=self.decision_interval_s, traffic=self.traffic)
        if self.map_file is None and self.preset not in PRESETS:
            raise ValueError(f"unknown preset {self.preset!r}; known presets: {', '.join(PRESETS)}")
        if self.map_file is not None and not resolve_map_path(self.map_file).exists():
            raise ValueError(
                f"map_file {self.map_file!r} is neither a file nor a bundled map "
                f"({', '.join(bundled_maps())})"
            )
        for name in ("robots", "tasks", "sectors", "max_episode_steps"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int | np.integer) or value < 1):
                raise ValueError(f"EnvConfig.{name} must be a positive integer; got {value!r}")
        for name in ("decision_interval_s", "frame_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"EnvConfig.{name} must be > 0; got {getattr(self, name)}")
        if self.arrival_window_s is not None and not self.arrival_window_s > 0:
            raise ValueError(f"EnvConfig.arrival_window_s must be > 0; got {self.arrival_window_s}")
        if not isinstance(self.horizon_frames, int | np.integer) or self.horizon_frames < 1:
            raise ValueError(f"EnvConfig.horizon_frames must be >= 1; got {self.horizon_frames!r}")
        if not isinstance(self.max_open_tasks, int | np.integer) or self.max_open_tasks < 1:
            raise ValueError(f"EnvConfig.max_open_tasks must be >= 1; got {self.max_open_tasks!r}")
        check_load(self.load)
        if not isinstance(self.node_candidates, int | np.integer) or self.node_candidates < 0:
            raise ValueError(
                f"EnvConfig.node_candidates must be an integer >= 0; got {self.node_candidates!r}"
            )
        if not self.wait_penalty >= 0:
            raise ValueError(f"EnvConfig.wait_penalty must be >= 0; got {self.wait_penalty}")

    def scenario_config(self) -> ScenarioConfig:
        if self.map_file is None:
            spec = preset(self.preset)
            robots, tasks = self.robots or spec.robots, self.tasks or spec.tasks
            window = load_window_s(spec, self.load, robots, tasks)
        elif self.arrival_window_s is None:
            raise ValueError(
                "a map file's arrival window depends on the map: build the env (its "
                "DecisionCore resolves it, map_file_window_s) or give arrival_window_s"
            )
        else:
            robots, tasks = self.robots or MAP_FILE_ROBOTS, self.tasks or MAP_FILE_TASKS
            window = self.arrival_window_s
        return ScenarioConfig(
            robots=robots,
            tasks=tasks,
            arrival_window_s=self.arrival_window_s or window,
            frame_s=self.frame_s,
        )

    def default_max_steps(self) -> int:
        """The scenario's own limit: its arrival window plus 4 hours, in decision steps."""
        window = self.scenario_config().arrival_window_s
        return int(np.ceil((window + 4 * 3600.0) / self.decision_interval_s))

    def max_steps(self) -> int:
        """The episode limit: ``max_episode_steps``, or the scenario's default when None."""
        return int(self.max_episode_steps or self.default_max_steps())


def episode_of(np_random: np.random.Generator, options: dict[str, Any] | None) -> tuple[int, int]:
    """The scenario seed and run of an env's ``reset``: drawn from the env's ``np_random``, or
    ``options={"scenario_seed": S, "run": R}`` (the draw is made either way, so the env's random
    stream does not depend on the options).

    Raises:
        ValueError: An option other than those two; the message lists them.
    """
    scenario_seed = int(np_random.integers(0, 2**31 - 1))
    run = 0
    if options:
        unknown = set(options) - {"scenario_seed", "run"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: scenario_seed, run")
        scenario_seed = int(options.get("scenario_seed", scenario_seed))
        run = int(options.get("run", 0))
    return scenario_seed, run


def map_file_window_s(warehouse: Warehouse, config: EnvConfig) -> float:
    """The arrival window of ``config.load`` on a map file: the map's load calibration for the
    fleet and task count when one is cached (:mod:`warehouse_env.sim.mapscenario`; this package
    cannot run classic-km to measure it), else the uncalibrated estimate, with a warning saying how
    to measure it once."""
    robots, tasks = config.robots or MAP_FILE_ROBOTS, config.tasks or MAP_FILE_TASKS
    calibration = cached_calibration(warehouse, robots, tasks)
    if calibration is not None:
        return calibration.window_s(config.load)
    window = estimated_window_s(warehouse, robots, tasks, config.load)
    sectors = f" --sectors {config.sectors}" if config.sectors is not None else ""
    warnings.warn(
        f"{warehouse.name}: no load calibration cached for {robots} robots and {tasks} tasks, "
        f"so the window of load {config.load!r} is estimated from task distances "
        f"({window / 3600:.2f} h; classic-km may be some points off the load). Measure it once "
        f"with: warehouse-bench simulate --map {config.map_file}{sectors} --robots {robots} "
        f"--tasks {tasks} --load {config.load} (cached for every later env), or give "
        "arrival_window_s.",
        UserWarning,
        stacklevel=4,  # the code that built the env
    )
    return window


class DecisionCore:
    """Simulator + observation/action/reward mapping, shared by the env adapters."""

    def __init__(self, config: EnvConfig, warehouse: Warehouse | None = None) -> None:
        if warehouse is None:
            if config.map_file is not None:
                warehouse = Warehouse.from_file(config.map_file, sectors=config.sectors)
            else:
                warehouse = Warehouse.from_preset(config.preset)
        if config.map_file is not None and config.arrival_window_s is None:
            config = replace(config, arrival_window_s=map_file_window_s(warehouse, config))
        self.config = config  # a map file's window resolved: the adapters adopt this config
        self.warehouse = warehouse
        self.scenario_config = config.scenario_config()
        self.sim_config = SimConfig(
            decision_interval_s=config.decision_interval_s, traffic=config.traffic
        )
        self.num_robots = self.scenario_config.robots
        self.num_sectors = warehouse.sectors.num_sectors
        self.num_slots = config.max_open_tasks
        per_sector = config.node_candidates
        if per_sector:
            anchors = sector_anchors(warehouse, per_sector)
            self.candidate_nodes = anchors.nodes.reshape(-1)  # (λ·C,) sector-major
        else:
            self.candidate_nodes = np.zeros(0, dtype=np.int64)
        self.candidate_sector = np.repeat(np.arange(self.num_sectors), per_sector)  # (λ·C,)
        self.num_targets = self.num_sectors + self.candidate_nodes.size  # pre-positioning targets
        self.num_cost_columns = self.num_slots + self.num_targets
        self.num_candidates = 1 + self.num_cost_columns
        roadmap = warehouse.roadmap
        self.extent_m = float(max(1.0, roadmap.xy.max()))
        to_centres = warehouse.distances.rows(warehouse.sectors.centre)
        # The pre-positioning targets (centres, then candidates), read node by node.
        fixed_targets = np.concatenate([warehouse.sectors.centre, self.candidate_nodes])
        self._to_targets = NodeDistances(warehouse.distances, fixed_targets)
        self._max_distance = float(max(1.0, to_centres[np.isfinite(to_centres)].max()))
        self.scenario: Scenario | None = None
        self.sim: Simulator | None = None
        self.last_forecast: Any = None  # set by ForecastObservation, read by the viewer
        self._viewer: Any = None
        self._slots = np.zeros(0, dtype=np.int64)
        self.observation_space = self._observation_space()
        self.action_space = spaces.MultiDiscrete(
            np.full(self.num_robots, self.num_candidates, dtype=np.int64)
        )

    # ------------------------------------------------------------------ spaces
    def _observation_space(self) -> spaces.Dict:
        r, k, lam = self.num_robots, self.num_slots, self.num_sectors
        n = self.warehouse.roadmap.num_nodes
        far = self.far_m = 4.0 * self._max_distance + 3600.0
        steps = self.config.max_steps()
        max_time = self.max_time_s = float(steps * self.config.decision_interval_s + 86400.0)
        return spaces.Dict(
            {
                "robot_node": spaces.Box(0, n - 1, shape=(r,), dtype=np.int64),
                "robot_xy": spaces.Box(0.0, self.extent_m, shape=(r, 2), dtype=np.float32),
                "robot_state": spaces.MultiDiscrete(np.full(r, len(RobotState), dtype=np.int64)),
                "robot_ready_s": spaces.Box(0.0, far, shape=(r,), dtype=np.float32),
                "task_valid": spaces.MultiBinary(k),
                "task_assigned": spaces.MultiBinary(k),
                "task_xy": spaces.Box(0.0, self.extent_m, shape=(k, 2), dtype=np.float32),
                "task_sector": spaces.Box(-1, lam - 1, shape=(k,), dtype=np.int64),
                "task_wait_s": spaces.Box(0.0, max_time, shape=(k,), dtype=np.float32),
                "history": spaces.Box(
                    0.0, MAX_COUNT, shape=(lam, HISTORY_FRAMES), dtype=np.float32
                ),
                "robot_task_slot": spaces.Box(-1, k - 1, shape=(r,), dtype=np.int64),
                "candidate_xy": spaces.Box(
                    0.0, self.extent_m, shape=(self.candidate_nodes.size, 2), dtype=np.float32
                ),
                "cost": spaces.Box(0.0, far, shape=(r, self.num_cost_columns), dtype=np.float64),
                "action_mask": spaces.MultiBinary((r, self.num_candidates)),
            }
        )

    # ------------------------------------------------------------------ episodes
    def new_episode(self, seed: int, run: int = 0) -> None:
        """Draws the scenario of ``seed`` (robot starts of ``run``) and starts its simulator."""
        self.scenario = build_scenario(self.warehouse, self.scenario_config, seed=seed, run=run)
        self.sim = self.scenario.simulator(self.sim_config)
        self._loaded_before = 0.0
        self.last_forecast = None

    def set_max_episode_steps(self, steps: int) -> None:
        """Replaces the config's episode limit and the observation bounds that follow it."""
        self.config = replace(self.config, max_episode_steps=steps)
        self.observation_space = self._observation_space()

    def _require_sim(self) -> Simulator:
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        return self.sim

    # ------------------------------------------------------------------ observations
    def observe(self) -> dict[str, np.ndarray]:
        sim = self._require_sim()
        roadmap = self.warehouse.roadmap
        r, k = self.num_robots, self.num_slots
        node, ready = sim.robot_positions()
        state = sim.robot_state
        open_ids = sim.open_task_ids()[:k]
        self._slots = open_ids
        m = open_ids.size
        valid = np.zeros(k, dtype=np.int8)
        valid[:m] = 1
        assigned = np.zeros(k, dtype=np.int8)
        assigned[:m] = sim.task_robot[open_ids] >= 0
        task_xy = np.zeros((k, 2), dtype=np.float32)
        task_xy[:m] = roadmap.xy[sim.tasks.pickup[open_ids]]
        task_sector = np.full(k, -1, dtype=np.int64)
        task_sector[:m] = sim.tasks.sector[open_ids]
        wait = np.zeros(k, dtype=np.float32)
        wait[:m] = sim.now_s - sim.tasks.publish_s[open_ids]
        delay = np.maximum(0.0, ready - sim.now_s)
        cost = np.zeros((r, self.num_cost_columns))
        delay_m = delay[:, None] * sim.config.speed_mps
        pickups = sim.tasks.pickup[open_ids]
        cost[:, :m] = self.warehouse.distances.matrix(node, pickups) + delay_m
        cost[:, k:] = self._to_targets.to_given_targets(node) + delay_m
        mask = np.zeros((r, self.num_candidates), dtype=np.int8)
        mask[:, 0] = 1
        free = state != RobotState.LOADED
        mask[free, 1 : 1 + m] = 1
        mask[free, 1 + k :] = 1
        slot_of = np.full(len(sim.tasks), -1, dtype=np.int64)
        slot_of[open_ids] = np.arange(m)
        task = sim.robot_task
        fetching = (state == RobotState.TO_PICKUP) & (task >= 0)
        task_slot = np.full(r, -1, dtype=np.int64)
        task_slot[fetching] = slot_of[task[fetching]]
        return {
            "robot_node": node.astype(np.int64),
            "robot_xy": roadmap.xy[node].astype(np.float32),
            "robot_state": state.astype(np.int64),
            "robot_ready_s": np.minimum(delay, self.far_m).astype(np.float32),
            "task_valid": valid,
            "task_assigned": assigned,
            "task_xy": task_xy,
            "task_sector": task_sector,
            "task_wait_s": np.minimum(wait, self.max_time_s).astype(np.float32),
            "history": np.minimum(sim.published_history(HISTORY_FRAMES).T, MAX_COUNT),
            "robot_task_slot": task_slot,
            "candidate_xy": roadmap.xy[self.candidate_nodes].astype(np.float32),
            "cost": np.minimum(cost, self.far_m),
            "action_mask": mask,
        }

    # ------------------------------------------------------------------ actions
    def decode(self, action: Any) -> tuple[Assignment, dict[str, int]]:
        """Turns a per-robot candidate choice into an assignment (rules: module docstring).

        Raises:
            ValueError: For an action of the wrong shape or a non-integer dtype.
        """
        sim = self._require_sim()
        act = np.asarray(action)
        if act.shape != (self.num_robots,):
            raise ValueError(
                f"action must have shape ({self.num_robots},), one candidate index per robot; "
                f"got shape {act.shape}"
            )
        if not np.issubdtype(act.dtype, np.integer):
            if (
                np.issubdtype(act.dtype, np.floating)
                and np.all(np.isfinite(act))
                and np.all(act == np.round(act))
            ):
                act = act.astype(np.int64)
            else:
                raise ValueError(
                    f"action must hold integer candidate indices; got dtype {act.dtype}"
                )
        act = act.astype(np.int64)
        k, m = self.num_slots, self._slots.size
        loaded = sim.robot_state == RobotState.LOADED
        in_range = (act >= 0) & (act < self.num_candidates)
        is_task = in_range & (act >= 1) & (act <= k)
        is_sector = in_range & (act > k) & (act <= k + self.num_sectors)
        is_node = in_range & (act > k + self.num_sectors)
        invalid = (
            ~in_range | (is_task & (act - 1 >= m)) | ((is_task | is_sector | is_node) & loaded)
        )
        is_task &= ~invalid
        is_sector &= ~invalid
        is_node &= ~invalid
        robots_t = np.flatnonzero(is_task)
        tasks = self._slots[act[robots_t] - 1]
        _, first = np.unique(tasks, return_index=True)
        keep = np.zeros(robots_t.size, dtype=bool)
        keep[first] = True  # lowest robot index wins each task (robots_t is ascending)
        conflicts = int((~keep).sum())
        robots_t, tasks = robots_t[keep], tasks[keep]
        already = sim.robot_task[robots_t] == tasks
        robots_t, tasks = robots_t[~already], tasks[~already]
        robots_s = np.flatnonzero(is_sector)
        sectors = act[robots_s] - 1 - k
        hold = sim.now_s + self.config.horizon_frames * self.config.frame_s
        robots_n = np.flatnonzero(is_node)
        pick = act[robots_n] - 1 - k - self.num_sectors
        assignment = Assignment.concat(
            [
                Assignment.tasks(robots_t, tasks),
                Assignment.sectors(robots_s, sectors, hold),
                Assignment.nodes(
                    robots_n, self.candidate_nodes[pick], hold, self.candidate_sector[pick]
                ),
            ]
        )
        return assignment, {"invalid_actions": int(invalid.sum()), "conflicts": conflicts}

    def encode(self, assignment: Assignment) -> np.ndarray:
        """The action that makes the environment apply ``assignment`` (tasks must be in a slot;
        releases become keep-current). # (num_robots,) int64"""
        action = np.zeros(self.num_robots, dtype=np.int64)
        slot_of = {int(t): i for i, t in enumerate(self._slots.tolist())}
        for robot, kind, target in zip(
            assignment.robot.tolist(),
            assignment.kind.tolist(),
            assignment.target.tolist(),
            strict=True,
        ):
            if kind == AssignKind.TASK and target in slot_of:
                action[robot] = 1 + slot_of[target]
            elif kind == AssignKind.SECTOR:
                action[robot] = 1 + self.num_slots + target
            elif kind == AssignKind.NODE:
                hit = np.flatnonzero(self.candidate_nodes == target)
                if hit.size:  # a node that is one of the candidates
                    action[robot] = 1 + self.num_slots + self.num_sectors + int(hit[0])
        return action

    # ------------------------------------------------------------------ steps
    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]:
        """Applies an action, advances one decision interval; returns obs, reward, done, info."""
        sim = self._require_sim()
        assignment, counts = self.decode(action)
        sim.step(assignment)
        return self._after_step(counts)

    def _after_step(
        self, counts: dict[str, int]
    ) -> tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]:
        sim = self._require_sim()
        dt = self.config.decision_interval_s
        loaded = sim.loaded_robot_seconds()
        empty_robot_s = self.num_robots * dt - (loaded - self._loaded_before)
        self._loaded_before = loaded
        waiting = sim.open_task_ids().size
        reward = -empty_robot_s / dt / self.num_robots - self.config.wait_penalty * waiting / max(
            1, self.num_robots
        )
        terminated = sim.done
        info: dict[str, Any] = {
            "time_s": sim.now_s,
            "delivered": sim.delivered,
            "open_tasks": waiting,
            "empty_robot_s": empty_robot_s,
            **counts,
        }
        if terminated:
            info["metrics"] = self.metrics().to_dict()
        return self.observe(), float(reward), terminated, info

    def render(self, mode: str) -> np.ndarray | None:
        """Draws the current frame (``rgb_array``: returned; ``human``: shown when a display
        exists, see :mod:`warehouse_env.envs.viewer`)."""
        from warehouse_env.envs.viewer import Viewer

        if self._viewer is None:
            self._viewer = Viewer(self.warehouse)
        frame = self._viewer.draw(self)
        if mode == "human":
            self._viewer.show(frame)
            return None
        return frame

    def close_viewer(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def metrics(self) -> EpisodeMetrics:
        return self._require_sim().metrics()
