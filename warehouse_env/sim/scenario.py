"""Scenarios: a warehouse, one episode's task set and robot starts, and the flow behind them.

A scenario draws a task-flow model for the warehouse's sectors (merchants clustered around the
sector centroids): by default the wave-released flow (:class:`~warehouse_env.flow.waves.
WaveFlowModel`, ``flow="wave"``), or the legacy Poisson one (:class:`~warehouse_env.flow.poisson.
TaskFlowModel`, ``flow="poisson"``). Then the episode's ``tasks`` real tasks over
``arrival_window_s`` seconds starting at ``start_day`` / ``start_hour`` of the model's calendar:

* **wave flow**: the tasks the waves, bursts and noise release over the window, realised at the
  scale (``flow_scale``) whose expectation is 15 % above ``tasks`` (raised by 30 % until the
  realisation holds enough), then ``tasks`` of them kept uniformly at random (``flow_keep`` is
  the share kept): the publish times are the paced release times, so the episode keeps the
  waves' persistence;
* **Poisson flow**: the (frame, sector) of each task is drawn in proportion to the model's
  intensity over the window (given the total, the arrivals of a Poisson process are independent
  draws from its normalised intensity), its publish time uniformly within the frame;
* the pickup node uniformly among the sector's storage nodes;
* the drop-off station with probability ``station_locality * w_k / sum(w) + (1 - locality) / K``,
  ``w_k = exp(-d(centre, station_k) / median distance)``: orders of a zone mostly go to the
  stations near it.

The same model, at the same scale (tasks per frame), yields the **history** of the days before the
episode (:meth:`Scenario.history`): what a predictor may be trained on, never the episode itself.
For the wave flow it is the same realisation's earlier days, thinned to the same ``flow_keep``.

Seeds: one integer ``seed`` feeds ``numpy.random.SeedSequence``; the flow model, the episode's
tasks, the history and the robot starts come from its children with spawn keys ``(0,)``,
``(1,)``, ``(2,)`` and ``(3, run)``. ``run`` varies only the robot starts, so "5 scenarios x 5
runs" is ``seed`` in 0..4 times ``run`` in 0..4.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from warehouse_env.flow.common import FlowName, check_flow
from warehouse_env.flow.formats import TaskFlowDataset
from warehouse_env.flow.merchant_config import TaskFlowConfig
from warehouse_env.flow.merchants import TaskFlowModel
from warehouse_env.flow.waves import WaveFlowConfig, WaveFlowModel
from warehouse_env.sim.factory import make_simulator
from warehouse_env.sim.simulator import SimConfig, Simulator
from warehouse_env.types import NodeRole, TaskSet
from warehouse_env.world.layouts import DEFAULT_LOAD, Preset, check_load, preset
from warehouse_env.world.warehouse import Warehouse

DAY_S = 86400.0
_WAVE_MARGIN = 1.15  # expected realised tasks over the tasks kept
_WAVE_RETRY = 1.3  # scale-up when a realisation holds too few tasks


@dataclass(frozen=True)
class ScenarioConfig:
    """How an episode is drawn.

    Attributes:
        robots: Fleet size.
        tasks: Real tasks in the episode.
        arrival_window_s: The tasks are published over ``[0, arrival_window_s)``: the load.
        start_day: Calendar day of the flow model at the episode start (day 0 is a Monday).
        start_hour: Hour of the day at the episode start.
        station_locality: Share of drop-offs drawn from the stations near the pickup sector.
        frame_s: Frame length of the task flow, seconds.
    """

    robots: int
    tasks: int
    arrival_window_s: float
    start_day: int = 14
    start_hour: float = 9.0
    station_locality: float = 0.8
    frame_s: float = 30.0

    def __post_init__(self) -> None:
        if self.robots < 1:
            raise ValueError(f"ScenarioConfig.robots must be >= 1; got {self.robots}")
        if self.tasks < 1:
            raise ValueError(f"ScenarioConfig.tasks must be >= 1; got {self.tasks}")
        if not self.arrival_window_s > 0:
            raise ValueError(
                f"ScenarioConfig.arrival_window_s must be > 0; got {self.arrival_window_s}"
            )
        if self.start_day < 0:
            raise ValueError(f"ScenarioConfig.start_day must be >= 0; got {self.start_day}")
        if not 0 <= self.start_hour < 24:
            raise ValueError(
                f"ScenarioConfig.start_hour must lie in [0, 24); got {self.start_hour}"
            )
        if not 0 <= self.station_locality <= 1:
            raise ValueError(
                f"ScenarioConfig.station_locality must lie in [0, 1]; got {self.station_locality}"
            )
        if not self.frame_s > 0:
            raise ValueError(f"ScenarioConfig.frame_s must be > 0; got {self.frame_s}")

    @property
    def start_frame(self) -> int:
        """Frame index of the episode start in the flow model's calendar."""
        return round((self.start_day * DAY_S + self.start_hour * 3600.0) / self.frame_s)

    @property
    def window_frames(self) -> int:
        return int(np.ceil(self.arrival_window_s / self.frame_s))


@dataclass(frozen=True, eq=False)
class Scenario:
    """A warehouse with one episode's tasks and robot starts (see the module docstring).

    Attributes:
        warehouse: The warehouse.
        config: How the episode was drawn.
        seed: The scenario seed.
        run: The run index (robot starts only).
        flow: The task-flow model behind the tasks (wave or Poisson).
        flow_scale: Multiplier from the model's intensity to this episode's tasks per frame
            (for the wave flow, the scale it was realised at, before ``flow_keep``).
        tasks: The episode's real tasks.
        robot_start: Start node of each robot. # (robots,) int64
    """

    warehouse: Warehouse
    config: ScenarioConfig
    seed: int
    run: int
    flow: TaskFlowModel | WaveFlowModel
    flow_scale: float
    tasks: TaskSet
    robot_start: np.ndarray
    flow_keep: float = 1.0

    def simulator(self, config: SimConfig | None = None) -> Simulator:
        """A fresh simulator of this episode (with traffic when ``config.traffic`` asks)."""
        return make_simulator(self.warehouse, self.tasks, self.robot_start, config)

    def history(self, days: float) -> TaskFlowDataset:
        """Per-sector task counts of the ``days`` days before the episode, at its scale.

        Drawn from the scenario's flow model with its own seed child; the episode's frames are
        never included. The sector adjacency (Eq. 1) comes with it.
        """
        frames = round(days * DAY_S / self.config.frame_s)
        if frames < 1:
            raise ValueError(f"history needs at least one frame; got days={days}")
        start = self.config.start_frame - frames
        if start < 0:
            raise ValueError(
                f"only {self.config.start_frame * self.config.frame_s / DAY_S:.2f} days of history "
                f"lie before the episode (start_day={self.config.start_day}); asked for {days}"
            )
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(2,)))
        if isinstance(self.flow, WaveFlowModel):
            released = self.flow.sample_counts(start, frames, scale=self.flow_scale)
            counts = rng.binomial(released, self.flow_keep)
        else:
            counts = self.flow.sample_counts(start, frames, rng, scale=self.flow_scale)
        start_time = np.datetime64(self.flow.config.start, "s") + np.timedelta64(
            round(start * self.config.frame_s), "s"
        )
        return TaskFlowDataset(
            name=f"{self.warehouse.name}-history-seed{self.seed}",
            counts=counts.astype(np.float32),
            interval_s=self.config.frame_s,
            start_time=start_time,
            adjacency=self.warehouse.sectors.adjacency.astype(np.float32),
        )

    def history_pickups(self, days: float) -> np.ndarray:
        """Pickups per node of the tasks of the ``days`` days before the episode. # (num_nodes,)

        The past tasks are those counted by :meth:`history` (the same draw); each one's pickup
        node is drawn as the episode's are, uniformly among its sector's storage nodes (seed
        child ``(4,)``). What an allocator may learn where in a sector tasks come from
        (:mod:`warehouse_env.world.placement`); never the episode itself.
        """
        per_sector = np.rint(self.history(days).counts.sum(axis=0)).astype(np.int64)  # (λ,)
        roadmap = self.warehouse.roadmap
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(4,)))
        out = np.zeros(roadmap.num_nodes, dtype=np.int64)
        storage = roadmap.storage_nodes
        for s, n in enumerate(per_sector.tolist()):
            members = np.sort(storage[roadmap.sector[storage] == s])
            if n and members.size:
                out[members] += rng.multinomial(n, np.full(members.size, 1.0 / members.size))
        return out


def build_scenario(
    warehouse: Warehouse,
    config: ScenarioConfig,
    seed: int = 0,
    run: int = 0,
    flow_config: TaskFlowConfig | WaveFlowConfig | None = None,
    flow: FlowName = "wave",
) -> Scenario:
    """Draws a scenario (see the module docstring).

    Args:
        flow_config: The flow's parameters; by default those of ``flow`` for the warehouse's
            sectors. A ``WaveFlowConfig`` means the wave flow, a ``TaskFlowConfig`` the Poisson
            one, whatever ``flow`` says.
        flow: ``"wave"`` (the default) or ``"poisson"`` (the legacy flow).
    """
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    if not isinstance(run, int | np.integer) or run < 0:
        raise ValueError(f"run must be a non-negative integer; got {run!r}")
    check_flow(flow)
    sectors = warehouse.sectors
    lam = sectors.num_sectors
    if flow_config is None:
        flow_config = (
            WaveFlowConfig.for_sectors(lam, frame_s=config.frame_s)
            if flow == "wave"
            else TaskFlowConfig(num_sectors=lam, frame_s=config.frame_s)
        )
    if flow_config.num_sectors != lam:
        raise ValueError(
            f"the flow config has {flow_config.num_sectors} sectors; the warehouse has {lam}"
        )
    model_seed = np.random.SeedSequence(seed, spawn_key=(0,))
    task_seed = np.random.SeedSequence(seed, spawn_key=(1,))
    keep = 1.0
    model: TaskFlowModel | WaveFlowModel
    if isinstance(flow_config, WaveFlowConfig):
        model = WaveFlowModel.from_seed(flow_config, model_seed, sector_xy=sectors.centroid)
        tasks, scale, keep = _release_tasks(warehouse, model, config, task_seed)
    else:
        model = TaskFlowModel.from_seed(flow_config, model_seed, sector_xy=sectors.centroid)
        tasks, scale = _draw_tasks(warehouse, model, config, task_seed)
    robot_start = _draw_starts(
        warehouse, config.robots, np.random.SeedSequence(seed, spawn_key=(3, run))
    )
    return Scenario(
        warehouse=warehouse,
        config=config,
        seed=int(seed),
        run=int(run),
        flow=model,
        flow_scale=scale,
        tasks=tasks,
        robot_start=robot_start,
        flow_keep=keep,
    )


def preset_scenario(
    name: str,
    seed: int = 0,
    run: int = 0,
    *,
    robots: int | None = None,
    tasks: int | None = None,
    arrival_window_s: float | None = None,
    load: str = DEFAULT_LOAD,
    warehouse: Warehouse | None = None,
    cache_dir: str | Path | bool | None = None,
    progress: bool = False,
    flow: FlowName = "wave",
) -> Scenario:
    """The scenario of a preset: its fleet and tasks at a calibrated load, unless overridden.

    Args:
        load: A name of :data:`~warehouse_env.world.layouts.LOADS` (``moderate`` by default);
            sets the arrival window (see :func:`load_window_s`) unless ``arrival_window_s`` is
            given.
        flow: The task flow, ``"wave"`` (default) or ``"poisson"`` (legacy).

    Raises:
        ValueError: An unknown preset or load (the message lists the valid ones).
    """
    spec = preset(name)
    check_load(load)
    warehouse = warehouse or Warehouse.from_preset(name, cache_dir=cache_dir, progress=progress)
    robots = robots if robots is not None else spec.robots
    tasks = tasks if tasks is not None else spec.tasks
    config = ScenarioConfig(
        robots=robots,
        tasks=tasks,
        arrival_window_s=(
            arrival_window_s
            if arrival_window_s is not None
            else load_window_s(spec, load, robots, tasks)
        ),
    )
    return build_scenario(warehouse, config, seed=seed, run=run, flow=flow)


def load_window_s(spec: Preset, load: str, robots: int, tasks: int) -> float:
    """The arrival window that puts ``tasks`` tasks for ``robots`` robots on a preset's map at
    ``load``: the preset's calibrated window of that load, scaled by ``(tasks / preset tasks) *
    (preset robots / robots)``. Away from saturation classic-km's utilisation is proportional to
    the tasks per robot per second, so a scaled fleet or task count keeps its load.

    Raises:
        ValueError: ``robots`` or ``tasks`` below 1 (no window puts a load on no fleet).
    """
    if robots < 1:
        raise ValueError(f"a scenario needs at least 1 robot; got robots={robots}")
    if tasks < 1:
        raise ValueError(f"a scenario needs at least 1 task; got tasks={tasks}")
    return spec.window_s(load) * (tasks / spec.tasks) * (spec.robots / robots)


def lifelong_scenario(
    name: str,
    days: float,
    seed: int = 0,
    run: int = 0,
    *,
    start_day: int = 14,
    load: str = "saturated",
    warehouse: Warehouse | None = None,
    progress: bool = False,
    flow: FlowName = "wave",
) -> Scenario:
    """A preset's fleet over ``days`` days of task flow from midnight (the paper's Table IV).

    The tasks follow the flow model's daily and weekly periods (shifts, waves, quiet nights,
    weekends), scaled so that the busiest hour of the week from ``start_day`` carries the
    preset's calibrated ``load`` (the same hour has the same rate whatever ``days`` is): the mean
    tasks per second of the preset's own window at that load (``start_hour`` 9), which keeps the
    fleet about 95 % busy there by default (``saturated``: a peak hour of a lifelong run is a
    peak). Quieter hours carry proportionally fewer tasks. The flow model, and so
    :meth:`Scenario.history`, is that of the preset scenario of ``seed``.

    Raises:
        ValueError: ``days`` is not positive, or an unknown load.
    """
    if not days > 0:
        raise ValueError(f"lifelong scenario needs days > 0; got {days}")
    base = preset_scenario(
        name, seed=seed, run=run, load=load, warehouse=warehouse, progress=progress, flow=flow
    )
    reference = base.config
    # The wave flow's reference is its regular flow: a burst (an anomaly) must not set the rate
    # of a whole run. The Poisson flow's includes its bursts, as it always did (its results stay
    # reproducible).
    flow_model = base.flow

    def regular(start: int, frames: int) -> np.ndarray:
        if isinstance(flow_model, WaveFlowModel):
            return flow_model.intensity(start, frames, bursts=False)
        return flow_model.intensity(start, frames)

    window = regular(reference.start_frame, reference.window_frames).sum(axis=1)
    config = replace(reference, arrival_window_s=days * DAY_S, start_day=start_day, start_hour=0.0)
    volume = base.flow.intensity(config.start_frame, config.window_frames).sum(axis=1)  # (T,)
    # The busiest hour of the week from the start day: a fixed reference, so the same hour gets
    # the same rate whatever ``days`` is.
    per_hour = max(1, round(3600.0 / config.frame_s))
    week = regular(config.start_frame, 7 * 24 * per_hour).sum(axis=1)
    peak = float(week.reshape(7 * 24, per_hour).mean(axis=1).max())
    # Tasks per unit of intensity that put the busiest hour at the window's calibrated rate.
    per_intensity = reference.tasks / float(window.sum()) * float(window.mean()) / peak
    config = replace(config, tasks=max(1, round(per_intensity * float(volume.sum()))))
    return build_scenario(base.warehouse, config, seed=seed, run=run, flow=flow)


def _draw_tasks(
    warehouse: Warehouse, flow: TaskFlowModel, config: ScenarioConfig, seed: np.random.SeedSequence
) -> tuple[TaskSet, float]:
    rng = np.random.default_rng(seed)
    lam = warehouse.sectors.num_sectors
    frames = config.window_frames
    intensity = flow.intensity(config.start_frame, frames)  # (frames, λ)
    # The last frame may be cut by the window's end.
    covered = np.minimum(
        config.frame_s, config.arrival_window_s - np.arange(frames) * config.frame_s
    )
    weight = intensity * (covered / config.frame_s)[:, None]
    total = float(weight.sum())
    if not total > 0:
        raise ValueError("the task-flow intensity is zero over the whole arrival window")
    counts = rng.multinomial(config.tasks, (weight / total).ravel())
    cells = np.repeat(np.arange(frames * lam), counts)
    frame, sector = np.divmod(cells, lam)
    publish = frame * config.frame_s + rng.uniform(0.0, 1.0, cells.size) * covered[frame]
    order = np.argsort(publish, kind="stable")
    publish, sector = publish[order], sector[order]
    return _task_set(warehouse, config, publish, sector, rng), config.tasks / total


def _release_tasks(
    warehouse: Warehouse, flow: WaveFlowModel, config: ScenarioConfig, seed: np.random.SeedSequence
) -> tuple[TaskSet, float, float]:
    """The wave flow's releases over the window, ``config.tasks`` of them kept (module docstring).

    Returns:
        The task set, the scale the flow was realised at and the share of its tasks kept.
    """
    rng = np.random.default_rng(seed)
    frames = config.window_frames
    covered = np.minimum(
        config.frame_s, config.arrival_window_s - np.arange(frames) * config.frame_s
    )
    expected = float((flow.intensity(config.start_frame, frames).sum(axis=1) * covered).sum())
    expected /= config.frame_s
    if not expected > 0:
        raise ValueError("the task-flow intensity is zero over the whole arrival window")
    scale = _WAVE_MARGIN * config.tasks / expected
    origin = config.start_frame * config.frame_s
    for _ in range(20):
        events = flow.events(config.start_frame, frames, scale)
        inside = np.flatnonzero(events.time_s < origin + config.arrival_window_s)
        if inside.size >= config.tasks:
            break
        scale *= _WAVE_RETRY
    else:  # pragma: no cover - needs a flow that keeps releasing nothing
        raise ValueError(f"the task flow releases fewer than {config.tasks} tasks in the window")
    chosen = inside[np.sort(rng.choice(inside.size, size=config.tasks, replace=False))]
    publish = events.time_s[chosen] - origin
    sector = events.sector[chosen]
    tasks = _task_set(warehouse, config, publish, sector, rng)
    return tasks, scale, config.tasks / inside.size


def _task_set(
    warehouse: Warehouse,
    config: ScenarioConfig,
    publish: np.ndarray,
    sector: np.ndarray,
    rng: np.random.Generator,
) -> TaskSet:
    """Tasks published at ``publish`` in ``sector`` (time order), with their pickup node and
    drop-off station drawn from ``rng``. # publish, sector: (tasks,)"""
    roadmap = warehouse.roadmap
    lam = warehouse.sectors.num_sectors
    # Pickup: uniform among the sector's storage nodes.
    storage = roadmap.storage_nodes
    by_sector = storage[np.argsort(roadmap.sector[storage], kind="stable")]
    size = np.bincount(roadmap.sector[storage], minlength=lam)
    offset = np.concatenate([[0], np.cumsum(size)[:-1]])
    pick = offset[sector] + np.floor(rng.uniform(0.0, 1.0, sector.size) * size[sector]).astype(
        np.int64
    )
    pickup = by_sector[np.minimum(pick, offset[sector] + size[sector] - 1)]
    # Drop-off: near stations are likelier.
    stations = roadmap.station_nodes
    to_station = warehouse.distances.matrix(warehouse.sectors.centre, stations)  # (λ, K)
    scale_m = float(np.median(to_station)) or 1.0
    near = np.exp(-to_station / scale_m)
    probs = (
        config.station_locality * near / near.sum(axis=1, keepdims=True)
        + (1.0 - config.station_locality) / stations.size
    )
    cum = np.cumsum(probs, axis=1)
    cum[:, -1] = 1.0
    u = rng.uniform(0.0, 1.0, sector.size)
    station_index = (cum[sector] < u[:, None]).sum(axis=1)
    tasks = TaskSet(
        publish_s=publish,
        pickup=pickup.astype(np.int64),
        dropoff=stations[station_index].astype(np.int64),
        sector=sector.astype(np.int64),
        start_frame=config.start_frame,
        frame_s=config.frame_s,
    )
    return tasks


def _draw_starts(warehouse: Warehouse, robots: int, seed: np.random.SeedSequence) -> np.ndarray:
    roadmap = warehouse.roadmap
    candidates = np.flatnonzero(roadmap.core_mask & (roadmap.role == NodeRole.AISLE))
    if candidates.size < robots:
        candidates = np.flatnonzero(roadmap.core_mask)
    if candidates.size < robots:
        raise ValueError(f"{robots} robots do not fit the {candidates.size} reachable nodes")
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(candidates, size=robots, replace=False)).astype(np.int64)
