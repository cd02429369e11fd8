"""The residual pre-scheduling environment: an agent holds robots in sectors, null-km does the rest.

The per-robot environment (:mod:`warehouse_env.envs.preschedule`) asks an agent for every
robot's move every 5 s: a large, mostly trivial decision (real tasks are best served by a
matching). Here the agent only decides what foresight adds on top of ``null-km`` (Hybrid-KM with
a zero forecast): once per prediction frame, how many robots to hold in each sector. Real tasks
are always served by ``null-km``'s matcher (:class:`~warehouse_env.sim.matching.RealTaskMatcher`,
the code ``allocators`` uses too), so an agent that always answers 0 plays ``null-km``'s episode
bit for bit, and what it gains or loses is attributable to where it holds robots.

**Within a step** (one frame, ``frame_s / decision_interval_s`` decision steps), at each decision
step: (1) the real-task matcher decides on the allocation view, as ``null-km`` would; (2) the
robots it left idle fill the held targets by a min-cost matching (``linear_sum_assignment`` on
the distance once free): a sector short of its target gets robots sent, empty, to its free
anchor nodes (the ``k``-th held robot of a sector waits at its ``k``-th anchor, a greedy p-median
of its storage nodes, :mod:`warehouse_env.world.placement`, as Hybrid-KM places its robots), held
until told otherwise; a sector over its target gives up the robots at its last anchors, which
may fill another sector or are released. (1) and (2) go to the simulator as one assignment. A
held robot is a candidate of the real-task matcher like any robot not carrying a task: it takes
a real task when the matcher says so (paying Hybrid-KM's cost of leaving its sector), and a
robot waiting at its anchor takes a task published there at publish (the simulator's rule).
With every target 0, step (2) never assigns anything and the assignment is step (1)'s.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, fields, replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from warehouse_env.envs.core import HISTORY_FRAMES, DecisionCore, EnvConfig, episode_of
from warehouse_env.envs.floors import FLOORS, DwellFloor, HoldFloor, NullFloor
from warehouse_env.sim.allocation import Assignment
from warehouse_env.sim.dwell_plan import DwellConfig
from warehouse_env.sim.holding import fill_held_targets
from warehouse_env.sim.matching import RealTaskMatcher
from warehouse_env.sim.metrics import EpisodeMetrics
from warehouse_env.types import RobotState
from warehouse_env.world.layouts import DEFAULT_LOAD
from warehouse_env.world.warehouse import Warehouse

IDLE, TO_PICKUP, PREPOSITIONING, LOADED = (int(s) for s in RobotState)
REWARDS = ("wait", "vs_floor_frame", "vs_floor_episode")


@dataclass(frozen=True, kw_only=True)
class SectorsEnvConfig:
    """Settings of the residual environment (class docstring of :class:`PreScheduleSectorsEnv`).

    Attributes:
        preset, map_file, sectors, robots, tasks, arrival_window_s, load, decision_interval_s,
            frame_s, horizon_frames, traffic: The world, as in
            :class:`~warehouse_env.envs.core.EnvConfig` (``horizon_frames``: the forecast
            horizon of a predictor wrapper; ``traffic``: "none" or "pibt").
        max_held_per_sector: ``H``: a sector's target is ``0 .. H`` held robots (the null
            floor), or dwell-km's quota moved by ``-H .. H`` (the dwell floor).
        floor: ``"null"`` (the action is the target: the zero action is null-km) or
            ``"dwell"`` (the action moves dwell-km's quota: the zero action is dwell-km),
            :mod:`warehouse_env.envs.floors`.
        reward: ``"wait"`` (minus the waiting time of the frame), ``"vs_floor_episode"`` (the
            waiting time of the same frame in the floor's own episode of the scenario, action
            0 throughout, played once at reset, minus the agent's) or ``"vs_floor_frame"``
            (the waiting time of the same frame played with action 0 from the same state, on
            a copy of the simulator, minus the agent's). Class docstring, Rewards.
        history_days: Days of pre-episode history dwell-km's plan is made of (the dwell
            floor; ``simulate``'s ``--history-days``).
        max_episode_steps: Truncation after this many steps (frames); None = the arrival window
            plus 4 hours.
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
    max_held_per_sector: int = 2
    max_episode_steps: int | None = None
    traffic: str = "none"
    floor: str = "null"
    history_days: float = 7.0
    reward: str = "wait"

    def __post_init__(self) -> None:
        self.env_config()  # validates the world settings
        if self.floor not in FLOORS:
            raise ValueError(f"floor must be one of {FLOORS}; got {self.floor!r}")
        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}; got {self.reward!r}")
        days = self.history_days
        if isinstance(days, bool) or not isinstance(days, int | float) or not 0 < days < np.inf:
            raise ValueError(f"history_days must be a positive number of days; got {days!r}")
        held = self.max_held_per_sector
        if not isinstance(held, int | np.integer) or held < 1:
            raise ValueError(f"max_held_per_sector must be a positive integer; got {held!r}")
        steps = self.max_episode_steps
        if steps is not None and (not isinstance(steps, int | np.integer) or steps < 1):
            raise ValueError(f"max_episode_steps must be a positive integer; got {steps!r}")
        ratio = self.frame_s / self.decision_interval_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"frame_s ({self.frame_s}) must be a multiple of decision_interval_s "
                f"({self.decision_interval_s}): a step is a whole number of decision steps"
            )

    def env_config(self) -> EnvConfig:
        """The world part, as the per-robot env's config (which validates it)."""
        shared = {f.name for f in fields(EnvConfig)} - {"max_episode_steps"}
        world = {name: getattr(self, name) for name in shared if hasattr(self, name)}
        return EnvConfig(**world, node_candidates=0, max_open_tasks=1)

    @property
    def decision_steps(self) -> int:
        """Decision steps per env step."""
        return round(self.frame_s / self.decision_interval_s)

    def default_max_steps(self) -> int:
        """The scenario's own limit: its arrival window plus 4 hours, in frames."""
        window = self.env_config().scenario_config().arrival_window_s
        return int(np.ceil((window + 4 * 3600.0) / self.frame_s))

    def max_steps(self) -> int:
        """The episode limit: ``max_episode_steps``, or the scenario's default when None."""
        return int(self.max_episode_steps or self.default_max_steps())


def play_frame(
    sim: Any, matcher: RealTaskMatcher, floor: HoldFloor, action: np.ndarray, steps: int
) -> float:
    """Plays one frame (``steps`` decision steps, fewer when the episode ends): at each, the
    real-task matcher, then the floor's held targets filled (module docstring). Returns the
    waiting time (s) of published tasks not yet picked up, accumulated over the frame."""
    publish = sim.tasks.publish_s
    t0 = float(sim.now_s)
    before = sim.open_task_ids()  # open at t0
    first_new = int(np.searchsorted(publish, t0, side="right"))
    for _ in range(steps):
        if sim.done:
            break
        view = sim.view()
        real = matcher(view)
        target = floor.targets(view, action)
        hold = fill_held_targets(view, real, floor.homes, target)
        sim.step(real if len(hold) == 0 else Assignment.concat([real, hold]))
    t1 = float(sim.now_s)
    new = np.arange(first_new, int(np.searchsorted(publish, t1, side="right")))
    ids = np.concatenate([before, new])
    picked = sim.task_pickup_s[ids]
    end = np.where(np.isnan(picked), t1, np.minimum(picked, t1))
    return float(np.maximum(0.0, end - np.maximum(publish[ids], t0)).sum())


class PreScheduleSectorsEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """Residual pre-scheduling: hold robots in sectors on top of ``null-km``.

    ## Description
    The warehouse of ``warehouse_env/PreSchedule-v0`` (same scenarios, same simulator), with a
    smaller decision: once per prediction frame (``frame_s``, 30 s) the agent sets, per sector,
    how many robots are held there, waiting at the sector's anchor nodes for tasks to come. Real
    tasks are always served by ``null-km``'s matcher; the held targets are filled from the robots
    it leaves idle (module docstring of :mod:`warehouse_env.envs.residual`). An agent that
    always answers 0 is ``null-km``, bit for bit; foresight pays where holding robots where tasks
    are about to appear cuts the wait.

    ## Action Space
    ``MultiDiscrete([H + 1] * λ)``: the target of held robots per sector, ``0 .. H`` (``H =
    max_held_per_sector``, default 2; ``λ`` sectors). It stands for the whole step and is
    filled as robots become idle; lowering it releases the robots at the sector's last anchors.
    Values out of range are clipped and counted in ``info["invalid_actions"]``; an action of the
    wrong shape or a non-integer dtype raises ``ValueError``.

    With ``floor="dwell"``: ``MultiDiscrete([2H + 1] * λ)``, a deviation from ``dwell-km``'s
    quota per sector, zigzag coded (``0, 1, 2, 3, 4 -> 0, +1, -1, +2, -2``), clipped to ``0 ..
    4`` robots at dwell-km's homes with its release margin: the zero action is ``dwell-km`` bit
    for bit (:mod:`warehouse_env.envs.floors`).

    ## Observation Space
    A ``Dict`` of float32 arrays, normalised: task counts are divided by ``count_scale`` (the
    scenario's mean tasks per sector and frame, ``tasks * frame_s / (window * λ)``, so 1 is an
    average frame), robot counts by the fleet size ``R``.

    | key | shape | meaning |
    |---|---|---|
    | ``history`` | (λ, 12) | tasks published per sector in the last 12 frames / count_scale |
    | ``waiting`` | (λ,) | published tasks not yet picked up, per sector / count_scale |
    | ``idle`` | (λ,) | idle robots by the sector they stand in / R |
    | ``held`` | (λ,) | robots held for the sector (heading there or waiting) / R |
    | ``busy`` | (λ,) | robots with a task, by the sector where they are next free (the |
    |  |  | pickup's when fetching, the drop-off station's when loaded) / R |
    | ``target`` | (λ,) | the held target in force / H (dwell floor: quota + deviation / 4) |
    | ``clock`` | (1,) | time / (max_episode_steps * frame_s), in [0, 1] |
    | ``quota`` | (λ,) | dwell floor only: dwell-km's quota for the coming frame / 4 |

    A node outside the sectors (aisle, station) counts for the sector whose centre is nearest.
    With :class:`~warehouse_env.envs.wrappers.ForecastObservation`, also ``forecast_mean`` and
    ``forecast_std`` of shape (λ, horizon), divided by ``count_scale`` too.

    ## Rewards
    ``reward="wait"`` (the default): ``r = -W / (R * frame_s)``, ``W`` the waiting time (s) of
    published tasks not yet picked up, accumulated over the step (each task counts the part of
    ``[publish, pickup)`` that falls in the step). So ``r`` is minus the mean number of waiting
    tasks per robot over the step, and the return of a finished episode is ``-N * MPT / (R *
    frame_s)`` (``N`` tasks, ``MPT`` the mean pickup time in seconds): maximising it minimises
    MPT. ``reward="vs_floor_episode"``: ``r = (W_0 - W) / (R * frame_s)``, ``W_0`` the waiting
    time of the same frame in the floor's own episode of the scenario (action 0 throughout,
    played on a copy of the simulator at reset; ``info["floor_wait_s"]``). ``W_0`` depends on
    the scenario and the frame only, never on the agent, so it is a baseline: the return is
    ``N * (MPT_floor - MPT) / (R * frame_s)`` and the best policy is unchanged, while the
    return no longer swings with how busy the scenario is. ``reward="vs_floor_frame"``: ``W_0``
    the waiting time of the same frame played from the same state with action 0 (a copy of
    the simulator each step): 0 whenever the agent plays the floor, but myopic, since what a
    deviation changes after its frame is in the state both share.

    ## Starting State
    As ``warehouse_env/PreSchedule-v0``: ``reset(seed=...)`` draws a scenario seed from
    ``self.np_random``; ``reset(options={"scenario_seed": S, "run": R})`` plays the scenario of
    ``warehouse-bench simulate --seed S --run R``. All robots idle, every target 0.

    ## Episode End
    ``terminated`` when every task is delivered (possibly within a step: the step then stops
    there). Truncation by a ``TimeLimit`` after ``max_episode_steps`` steps; by default the
    scenario's own, ``ceil((arrival_window_s + 14400) / frame_s)``
    (:mod:`warehouse_env.envs.limits`). The metrics (DESIGN 3.5) are in ``info["metrics"]`` at
    the end.

    ## Arguments
    ``gymnasium.make("warehouse_env/PreScheduleSectors-v0", preset="small", map_file=None,
    sectors=None, robots=None, tasks=None, arrival_window_s=None, load="moderate",
    decision_interval_s=5.0, frame_s=30.0, horizon_frames=10, max_held_per_sector=2,
    traffic="none", floor="null", history_days=7.0, reward="wait", seed=None,
    render_mode=None)``; ``PreScheduleSectors-{small,middle,large}-v0`` fix the preset.

    ## Version History
    * v0: initial version; ``floor="dwell"`` added (the default ``"null"`` is unchanged).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 4}  # noqa: RUF012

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
        self.config = SectorsEnvConfig(**settings)  # validated there
        self.core = DecisionCore(self.config.env_config(), warehouse)
        window = self.core.config.arrival_window_s  # a map file's, resolved
        self.config = replace(self.config, arrival_window_s=window)
        self.render_mode = render_mode
        self._default_seed = seed
        wh = self.core.warehouse
        self.num_robots, self.num_sectors = self.core.num_robots, self.core.num_sectors
        self.max_held = int(self.config.max_held_per_sector)
        self.floor: HoldFloor
        if self.config.floor == "dwell":
            self.floor = DwellFloor(
                wh,
                self.num_robots,
                self.max_held,
                self.config.frame_s,
                self.config.history_days,
                DwellConfig(horizon_frames=self.config.horizon_frames),
            )
        else:
            self.floor = NullFloor(wh, self.max_held)
        own = wh.roadmap.sector.astype(np.int64)  # (num_nodes,) -1 outside the sectors
        nearest = np.argmin(wh.distances.rows(wh.sectors.centre), axis=0)  # (num_nodes,)
        self.node_sector = np.where(own >= 0, own, nearest).astype(np.int64)  # (num_nodes,)
        scenario = self.core.scenario_config
        self.count_scale = float(
            scenario.tasks * self.config.frame_s / (scenario.arrival_window_s * self.num_sectors)
        )
        self.matcher = RealTaskMatcher()
        self._action = np.zeros(self.num_sectors, dtype=np.int64)  # (λ,) in force
        self._steps = self.config.decision_steps
        self._frame_index = 0  # steps played in the episode
        self._floor_waits = np.zeros(0)  # (frames,) the floor's episode, vs_floor_episode only
        self.action_space = spaces.MultiDiscrete(
            np.full(self.num_sectors, self.floor.codes, dtype=np.int64)
        )
        self._episode_s = self.config.max_steps() * self.config.frame_s  # the clock's 1
        self.observation_space = self._observation_space()  # type: ignore[assignment]

    # ------------------------------------------------------------------ limits
    def max_episode_steps(self) -> int:
        """The episode limit of the config (the scenario's default when none was given)."""
        return self.config.max_steps()

    def set_max_episode_steps(self, steps: int) -> None:
        """Sets the episode limit in the config (``ScenarioTimeLimit`` calls it)."""
        self.config = replace(self.config, max_episode_steps=int(steps))  # validated again
        self._episode_s = self.config.max_steps() * self.config.frame_s
        self.observation_space = self._observation_space()  # type: ignore[assignment]

    def _observation_space(self) -> spaces.Dict:
        lam = self.num_sectors
        most = float(self.core.scenario_config.tasks / self.count_scale)

        def box(high: float, shape: tuple[int, ...]) -> spaces.Box:
            return spaces.Box(0.0, high, shape=shape, dtype=np.float32)

        keys: dict[str, spaces.Space[Any]] = {
            "history": box(most, (lam, HISTORY_FRAMES)),
            "waiting": box(most, (lam,)),
            "idle": box(1.0, (lam,)),
            "held": box(1.0, (lam,)),
            "busy": box(1.0, (lam,)),
            "target": box(1.0, (lam,)),
            "clock": box(1.0, (1,)),
        }
        if self.config.floor == "dwell":
            keys["quota"] = box(1.0, (lam,))
        return spaces.Dict(keys)

    # ------------------------------------------------------------------ episodes
    @property
    def warehouse(self) -> Warehouse:
        return self.core.warehouse

    @property
    def anchors(self) -> np.ndarray:
        """The home nodes held robots wait at, per sector, best first. # (λ, H)"""
        return self.floor.homes

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        if seed is None and self._default_seed is not None:
            seed, self._default_seed = self._default_seed, None
        super().reset(seed=seed)
        scenario_seed, run = episode_of(self.np_random, options)
        self.core.new_episode(scenario_seed, run)
        self.matcher.reset(self.core.warehouse, self.num_robots)
        assert self.core.scenario is not None  # new_episode made it
        self.floor.reset(self.core.scenario)
        self._action = np.zeros(self.num_sectors, dtype=np.int64)
        self._frame_index = 0
        if self.config.reward == "vs_floor_episode":
            self._floor_waits = np.asarray(self._floor_frames(self.config.max_steps()))
        info = {"scenario_seed": scenario_seed, "time_s": 0.0, "tasks": len(self._sim().tasks)}
        if self.render_mode == "human":
            self.render()
        return self._observe(), info

    def _sim(self) -> Any:
        return self.core._require_sim()

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        sim = self._sim()
        self._action, invalid = self._decode(action)
        floor_wait_s = None
        if self.config.reward == "vs_floor_frame":  # the same frame from the same state, action 0
            floor_wait_s = self._floor_frames(1)[0]
        elif self.config.reward == "vs_floor_episode":  # the same frame of the floor's episode
            k = self._frame_index
            floor_wait_s = float(self._floor_waits[k]) if k < self._floor_waits.size else 0.0
        wait_s = play_frame(sim, self.matcher, self.floor, self._action, self._steps)
        self._frame_index += 1
        t1 = float(sim.now_s)
        reward = -wait_s / (self.num_robots * self.config.frame_s)
        if floor_wait_s is not None:
            reward = (floor_wait_s - wait_s) / (self.num_robots * self.config.frame_s)
        terminated = bool(sim.done)
        held = (sim.robot_state == PREPOSITIONING) & (sim.robot_sector >= 0)
        info: dict[str, Any] = {
            "time_s": t1,
            "delivered": sim.delivered,
            "open_tasks": int(sim.open_task_ids().size),
            "held": int(held.sum()),
            "wait_s": wait_s,
            "invalid_actions": invalid,
        }
        if floor_wait_s is not None:
            info["floor_wait_s"] = floor_wait_s
        if terminated:
            info["metrics"] = self.metrics().to_dict()
        if self.render_mode == "human":
            self.render()
        return self._observe(), float(reward), terminated, False, info

    def _floor_frames(self, frames: int) -> list[float]:
        """The waiting time of each of the next ``frames`` frames (fewer when the episode ends)
        played with action 0 from the current state, on a copy of the simulator, matcher and
        floor; the episode itself is left as it is."""
        sim = self._sim()
        memo = {id(self.core.warehouse): self.core.warehouse, id(sim.tasks): sim.tasks}
        shadow = copy.deepcopy(sim, memo=memo)
        matcher, floor = copy.copy(self.matcher), copy.copy(self.floor)
        zero = np.zeros_like(self._action)
        waits = []
        for _ in range(frames):
            if shadow.done:
                break
            waits.append(play_frame(shadow, matcher, floor, zero, self._steps))
        return waits

    def metrics(self) -> EpisodeMetrics:
        """The metrics of the episode so far (DESIGN 3.5)."""
        return self.core.metrics()

    # ------------------------------------------------------------------ actions
    def _decode(self, action: Any) -> tuple[np.ndarray, int]:
        act = np.asarray(action)
        if act.shape != (self.num_sectors,):
            raise ValueError(
                f"action must have shape ({self.num_sectors},), one target per sector; got "
                f"shape {act.shape}"
            )
        integral = np.issubdtype(act.dtype, np.integer) or (
            np.issubdtype(act.dtype, np.floating)
            and bool(np.all(np.isfinite(act)) and np.all(act == np.round(act)))
        )
        if not integral:
            raise ValueError(f"action must hold integer targets; got dtype {act.dtype}")
        act = act.astype(np.int64)
        code = np.clip(act, 0, self.floor.codes - 1)  # (λ,)
        return code, int(np.count_nonzero(code != act))

    # ------------------------------------------------------------------ observations
    def _observe(self) -> dict[str, np.ndarray]:
        sim = self._sim()
        lam, r = self.num_sectors, float(self.num_robots)
        node, _ = sim.robot_positions()
        state, task = sim.robot_state, sim.robot_task
        at = self.node_sector[node]  # (R,) sector each robot is in or next free in
        fetching = (state == TO_PICKUP) & (task >= 0)
        busy_sector = np.where(fetching, sim.tasks.sector[np.maximum(task, 0)], at)
        busy = (state == TO_PICKUP) | (state == LOADED)
        held = (state == PREPOSITIONING) & (sim.robot_sector >= 0)
        open_ids = sim.open_task_ids()
        most = float(self.core.scenario_config.tasks / self.count_scale)
        history = sim.published_history(HISTORY_FRAMES).T / self.count_scale  # (λ, 12)
        waiting = np.bincount(sim.tasks.sector[open_ids], minlength=lam) / self.count_scale
        clock = sim.now_s / self._episode_s

        def share(mask: np.ndarray, where: np.ndarray) -> np.ndarray:
            return (np.bincount(where[mask], minlength=lam) / r).astype(np.float32)

        floor = self.floor.observe(float(sim.now_s), self._action)  # "target" and its own
        return {
            "history": np.minimum(history, most).astype(np.float32),
            "waiting": np.minimum(waiting, most).astype(np.float32),
            "idle": share(state == IDLE, at),
            "held": share(held, sim.robot_sector),
            "busy": share(busy, busy_sector),
            "target": floor.pop("target"),
            "clock": np.array([min(1.0, clock)], dtype=np.float32),
            **floor,
        }

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return self.core.render(self.render_mode)

    def close(self) -> None:
        self.core.close_viewer()
