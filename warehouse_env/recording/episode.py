"""Episode recordings: what happened in a simulated episode, step by step, in one file.

A recording is what ``warehouse-bench simulate --record FILE`` writes and ``warehouse-bench
replay`` plays. It is observed from outside the simulator: :func:`run_recorded` runs the same
loop as :meth:`Simulator.run <warehouse_env.sim.simulator.Simulator.run>` (so the episode and its
metrics are bit for bit those of ``run``) and reads the simulator's public state after every
decision step. After the run, robot legs are rebuilt node by node (:mod:`recording_legs`) and
the metrics over time are computed from the trace.

File format (version :data:`FORMAT_VERSION`): a compressed NumPy ``.npz`` archive (read with
``allow_pickle=False``) holding one JSON entry ``meta`` (UTF-8 bytes as uint8: ``format_version``,
``steps``, ``num_robots``, ``num_sectors``, ``num_tasks``, ``decision_interval_s``, ``speed_mps``,
``load_s``, ``unload_s``, ``frame_s``, ``end_s``, ``rolling_window_s``, ``state_names``, the
scenario identity and the episode's metrics) and these arrays (``S`` snapshots: one after reset
and one after each decision step; ``R`` robots; ``N`` tasks; ``L`` legs; ``λ`` sectors):

=====================  ===============  =====================================================
map: ``node_xy``       (nodes, 2) f32   node coordinates, metres
``node_role``          (nodes,) i8      :class:`~warehouse_env.types.NodeRole`
``node_sector``        (nodes,) i32     sector of a storage node, else -1
``edge_indptr``        (nodes+1,) i64   CSR out-edges (``edge_indices``: (edges,) i32)
``sector_centre``      (λ,) i32         centre node of each sector
``robot_start``        (R,) i32         start node of each robot
``step_s``             (S,) f64         simulation time of each snapshot
``robot_state``        (S, R) i8        :class:`~warehouse_env.types.RobotState`
``robot_target``       (S, R) i32       node a robot heads for (pickup, pre-positioning
                                        target, drop-off), -1 when idle
``robot_task``         (S, R) i32       its task, -1 if none
``robot_sector``       (S, R) i16       sector a pre-positioning robot serves, else -1
``open_tasks``         (S,) i32         published tasks not yet picked up
``sector_open``        (S, λ) i16       the same per sector
``delivered``          (S,) i32         tasks delivered so far
``rolling_mpt_min``    (S,) f32         mean pickup time of the tasks picked up in the last
                                        ``rolling_window_s`` (NaN when none)
``state_share``        (S, 4) f32       share of robots in each state, averaged over the last
                                        ``rolling_window_s`` of snapshots
``task_*``             (N,)             ``publish_s``, ``pickup_node``, ``dropoff_node``,
                                        ``sector``, ``assign_s``, ``pickup_s``,
                                        ``delivered_s`` (NaN if not yet), ``robot`` (-1)
``leg_*``              (L,)             see :class:`~warehouse_env.recording.legs.Legs`:
                                        ``robot``, ``kind``, ``start_s``, ``end_s``,
                                        ``move_s``, ``distance_m``, ``misled`` (misguided
                                        pre-positioning), ``task``, ``goal``, ``path_ptr``
                                        (L+1,); ``path_node``, ``path_m`` (P,)
``forecast_step``      (F,) i32         snapshot at which a forecast was made (only when the
``forecast_sum``       (F, λ) f32       policy exposes ``last_forecast``): expected tasks per
                                        sector summed over its horizon
``tick_nodes``         (K+1, R) i32     under traffic only (meta ``traffic``, ``tick_s``): the
                                        node of every robot at every tick, the start included
``tick_blocked``       (K, R) u1        under traffic only: robots blocked in each tick
=====================  ===============  =====================================================

A robot's position at time ``t`` (:meth:`Recording.positions`) follows its last leg that
started by ``t``: ``min((t - move_s) * speed, path end)`` metres along the leg's path, at the
start node before its first leg. Under traffic it is read from ``tick_nodes`` instead: the robot
moves cell by cell, between its nodes of the ticks around ``t``.
"""

from __future__ import annotations

import json
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from warehouse_env.recording.legs import build_legs
from warehouse_env.recording.over_time import metrics_over_time
from warehouse_env.sim.allocation import Allocator
from warehouse_env.sim.metrics import compute_metrics
from warehouse_env.sim.simulator import EpisodeResult, Simulator
from warehouse_env.sim.traffic import TrafficSimulator
from warehouse_env.types import RobotState

FORMAT_VERSION = 1
STATE_NAMES = tuple(s.name.lower() for s in RobotState)
LOADED, PREPOSITIONING = int(RobotState.LOADED), int(RobotState.PREPOSITIONING)
REQUIRED = (
    "node_xy",
    "node_role",
    "node_sector",
    "edge_indptr",
    "edge_indices",
    "sector_centre",
    "robot_start",
    "step_s",
    "robot_state",
    "robot_target",
    "robot_task",
    "robot_sector",
    "open_tasks",
    "sector_open",
    "delivered",
    "rolling_mpt_min",
    "state_share",
    "task_publish_s",
    "task_pickup_node",
    "task_dropoff_node",
    "task_sector",
    "task_assign_s",
    "task_pickup_s",
    "task_delivered_s",
    "task_robot",
    "leg_robot",
    "leg_kind",
    "leg_start_s",
    "leg_end_s",
    "leg_move_s",
    "leg_distance_m",
    "leg_misled",
    "leg_task",
    "leg_goal",
    "leg_path_ptr",
    "leg_path_node",
    "leg_path_m",
)


@dataclass(frozen=True)
class RecordingConfig:
    """How metrics over time are summarised.

    Attributes:
        rolling_window_s: Window of the rolling mean pickup time and robot-time shares.
    """

    rolling_window_s: float = 900.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.rolling_window_s) and self.rolling_window_s > 0):
            raise ValueError(
                f"RecordingConfig.rolling_window_s must be > 0; got {self.rolling_window_s}"
            )


@dataclass(frozen=True, eq=False)
class Recording:
    """A recorded episode: the arrays of the module docstring and the metadata.

    Attributes:
        meta: The JSON metadata (``format_version``, ``speed_mps``, metrics, ...).
        arrays: Name -> array, as listed in the module docstring.
    """

    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    @property
    def num_robots(self) -> int:
        return int(self.arrays["robot_start"].size)

    @property
    def num_steps(self) -> int:
        return int(self.arrays["step_s"].size)

    def positions(self, times: np.ndarray | float) -> np.ndarray:
        """Every robot's position (metres) at each of ``times``. # (T, R, 2) float64"""
        a = self.arrays
        t = np.atleast_1d(np.asarray(times, dtype=np.float64))
        if "tick_nodes" in a:
            return self._tick_positions(t)
        r_count = self.num_robots
        xy = a["node_xy"].astype(np.float64)
        out = np.broadcast_to(xy[a["robot_start"]], (t.size, r_count, 2)).copy()
        robot, start = a["leg_robot"].astype(np.int64), a["leg_start_s"]
        if robot.size == 0:
            return out
        span = float(max(np.nanmax(a["leg_end_s"]), t.max(), 0.0)) + 1.0
        key = robot * span + start  # sorted: legs are ordered by robot, then start
        rr = np.broadcast_to(np.arange(r_count), (t.size, r_count))
        tt = np.broadcast_to(t[:, None], (t.size, r_count))
        leg = np.searchsorted(key, rr * span + tt, side="right") - 1
        has = (leg >= 0) & (robot[np.maximum(leg, 0)] == rr)
        leg = leg[has]
        ptr, node, metres = a["leg_path_ptr"], a["leg_path_node"], a["leg_path_m"]
        lo, hi = ptr[leg], ptr[leg + 1] - 1
        speed = float(self.meta["speed_mps"])
        d = np.clip((tt[has] - a["leg_move_s"][leg]) * speed, 0.0, metres[hi])
        # Locate d on each leg's path: a global search on (leg, metres).
        top = float(metres.max()) + 1.0 if metres.size else 1.0
        leg_of = np.repeat(np.arange(robot.size), np.diff(ptr))
        gkey = leg_of * top + metres
        j = np.clip(np.searchsorted(gkey, leg * top + d, side="right") - 1, lo, hi)
        k = np.minimum(j + 1, hi)
        gap = metres[k].astype(np.float64) - metres[j]
        f = np.where(gap > 0, (d - metres[j]) / np.where(gap > 0, gap, 1.0), 0.0)
        f = np.clip(f, 0.0, 1.0)[:, None]
        out[has] = xy[node[j]] * (1.0 - f) + xy[node[k]] * f
        return out

    def _tick_positions(self, t: np.ndarray) -> np.ndarray:
        a = self.arrays
        xy = a["node_xy"].astype(np.float64)
        return _tick_positions_of(xy, a["tick_nodes"].astype(np.int64), self.meta["tick_s"], t)


def _tick_positions_of(
    xy: np.ndarray, tick_nodes: np.ndarray, tick_s: float, t: np.ndarray
) -> np.ndarray:
    """Positions under traffic: between each robot's nodes at the ticks around each time."""
    last = tick_nodes.shape[0] - 1
    f = np.clip(t / tick_s, 0.0, float(last))
    i0 = np.floor(f).astype(np.int64)
    i1 = np.minimum(i0 + 1, last)
    w = (f - i0)[:, None, None]
    return xy[tick_nodes[i0]] * (1.0 - w) + xy[tick_nodes[i1]] * w


class EpisodeRecorder:
    """Reads a simulator's public state after each decision step (see the module docstring).

    Args:
        sim: The simulator (already reset).
        allocator: The policy; its ``last_forecast`` is recorded when it has one.
    """

    def __init__(self, sim: Simulator, allocator: Allocator | None = None) -> None:
        self.sim = sim
        self.allocator = allocator
        self._rows = 0
        self._buf: dict[str, np.ndarray] = {}
        self._times: list[float] = []
        self._forecast_step: list[int] = []
        self._forecast_sum: list[np.ndarray] = []
        self._last_forecast: Any = None
        self._grow(1024)
        self.observe()

    def _grow(self, rows: int) -> None:
        r = self.sim.num_robots
        spec = {"state": np.int8, "node": np.int64, "goal": np.int64, "target": np.int64}
        spec.update(task=np.int64, sector=np.int64)
        for name, dtype in spec.items():
            new = np.empty((rows, r), dtype=dtype)
            if name in self._buf:
                new[: self._rows] = self._buf[name][: self._rows]
            self._buf[name] = new

    def observe(self) -> None:
        """Takes one snapshot of the simulator's state (cheap: a few array copies)."""
        sim, k, b = self.sim, self._rows, self._buf
        if k == b["state"].shape[0]:
            self._grow(2 * k)
        b["state"][k] = sim.robot_state
        b["node"][k] = sim.robot_node
        b["goal"][k] = sim.robot_goal
        b["target"][k] = sim.robot_target_node
        b["task"][k] = sim.robot_task
        b["sector"][k] = sim.robot_sector
        self._times.append(sim.now_s)
        self._rows = k + 1
        forecast = getattr(self.allocator, "last_forecast", None)
        if forecast is not None and forecast is not self._last_forecast:
            self._last_forecast = forecast
            self._forecast_step.append(k)
            self._forecast_sum.append(np.asarray(forecast.mean, dtype=np.float32).sum(axis=1))

    def finish(
        self,
        result: EpisodeResult,
        meta: dict[str, Any] | None = None,
        config: RecordingConfig | None = None,
    ) -> Recording:
        """The recording of the episode ``result`` ends (legs and metrics over time built)."""
        config = config or RecordingConfig()
        sim, trace = self.sim, result.trace
        snap = {name: buf[: self._rows] for name, buf in self._buf.items()}
        steps = np.asarray(self._times, dtype=np.float64)
        state = snap["state"]
        target = np.where(
            state == LOADED,
            snap["node"],
            np.where(state == PREPOSITIONING, snap["target"], snap["goal"]),
        )
        roadmap, tasks = sim.warehouse.roadmap, sim.tasks
        legs = build_legs(
            sim.warehouse,
            {k: getattr(trace, k) for k in vars(trace) if k.startswith(("seg_", "task_"))},
            np.asarray(tasks.pickup),
            np.asarray(tasks.dropoff),
            snap["node"][0],
            {"step_s": steps, "state": state, "node": snap["node"], "goal": target},
            sim.config.load_s,
        )
        arrays: dict[str, np.ndarray] = {
            "node_xy": roadmap.xy.astype(np.float32),
            "node_role": roadmap.role.astype(np.int8),
            "node_sector": roadmap.sector.astype(np.int32),
            "edge_indptr": roadmap.indptr.astype(np.int64),
            "edge_indices": roadmap.indices.astype(np.int32),
            "sector_centre": sim.warehouse.sectors.centre.astype(np.int32),
            "robot_start": snap["node"][0].astype(np.int32),
            "step_s": steps,
            "robot_state": state.astype(np.int8),
            "robot_target": np.where(state == 0, -1, target).astype(np.int32),
            "robot_task": snap["task"].astype(np.int32),
            "robot_sector": snap["sector"].astype(np.int16),
            "task_publish_s": np.asarray(tasks.publish_s, dtype=np.float64),
            "task_pickup_node": np.asarray(tasks.pickup, dtype=np.int32),
            "task_dropoff_node": np.asarray(tasks.dropoff, dtype=np.int32),
            "task_sector": np.asarray(tasks.sector, dtype=np.int16),
            "task_assign_s": trace.task_assign_s,
            "task_pickup_s": trace.task_pickup_s,
            "task_delivered_s": trace.task_delivered_s,
            "task_robot": trace.task_robot.astype(np.int32),
        }
        arrays.update({f"leg_{k}": v for k, v in vars(legs).items()})
        arrays.update(
            metrics_over_time(
                arrays, sim.warehouse.sectors.num_sectors, config.rolling_window_s, len(STATE_NAMES)
            )
        )
        traffic: dict[str, Any] = {}
        if isinstance(sim, TrafficSimulator):
            arrays["tick_nodes"] = sim.tick_nodes().astype(np.int32)
            arrays["tick_blocked"] = sim.tick_blocked().astype(np.uint8)
            traffic = {"traffic": "pibt", "tick_s": sim.tick_s}
        if self._forecast_step:
            arrays["forecast_step"] = np.asarray(self._forecast_step, dtype=np.int32)
            arrays["forecast_sum"] = np.stack(self._forecast_sum).astype(np.float32)
        info = {
            "format_version": FORMAT_VERSION,
            "steps": int(steps.size),
            "num_robots": sim.num_robots,
            "num_sectors": int(sim.warehouse.sectors.num_sectors),
            "num_tasks": len(tasks),
            "num_nodes": int(roadmap.num_nodes),
            "map": sim.warehouse.name,
            "decision_interval_s": sim.config.decision_interval_s,
            "speed_mps": sim.config.speed_mps,
            "load_s": sim.config.load_s,
            "unload_s": sim.config.unload_s,
            "frame_s": tasks.frame_s,
            "end_s": float(sim.now_s),
            "truncated": bool(result.truncated),
            "rolling_window_s": config.rolling_window_s,
            "state_names": list(STATE_NAMES),
            "metrics": result.metrics.to_dict(),
            **traffic,
            **(meta or {}),
        }
        return Recording(meta=info, arrays=arrays)


def run_recorded(
    sim: Simulator,
    allocator: Allocator,
    progress: bool = False,
    meta: dict[str, Any] | None = None,
    config: RecordingConfig | None = None,
) -> tuple[EpisodeResult, Recording]:
    """Runs an episode exactly as :meth:`Simulator.run` does, recording it.

    The loop is ``run``'s own (reset, allocator reset, ``step(allocator(view()))`` until every
    task is delivered or ``max_duration_s``), with one snapshot after each step, so the result
    is bit for bit that of ``run``.

    Args:
        sim: The simulator.
        allocator: The policy.
        progress: Show a progress bar of delivered tasks.
        meta: Extra metadata to store (policy, seed, ...): JSON-serialisable values.
        config: How metrics over time are summarised.

    Returns:
        The episode result (``wall_s`` is the simulation alone) and its recording.
    """
    from tqdm.auto import tqdm

    start = time.perf_counter()
    sim.reset()
    allocator.reset(sim.warehouse, sim.num_robots)
    recorder = EpisodeRecorder(sim, allocator)
    limit = sim.max_duration_s
    with tqdm(
        total=len(sim.tasks), disable=not progress, desc=allocator.name, unit="task", leave=False
    ) as bar:
        while not sim.done and sim.now_s < limit:
            sim.step(allocator(sim.view()))
            recorder.observe()
            if progress and sim.steps % 50 == 0:
                bar.n = sim.delivered
                bar.refresh()
    trace = sim.trace()
    result = EpisodeResult(
        metrics=compute_metrics(trace),
        trace=trace,
        steps=sim.steps,
        wall_s=time.perf_counter() - start,
        truncated=not sim.done,
    )
    return result, recorder.finish(result, meta, config)


def save_recording(recording: Recording, path: str | Path, compresslevel: int = 1) -> Path:
    """Writes ``recording`` to ``path`` (a compressed ``.npz``, whatever the suffix).

    Integer arrays are stored in the narrowest type that holds their values (node indices of a
    small map fit in 16 bits) and widened again by :func:`load_recording`; deflate level 1 is
    about three times faster to write than NumPy's default for a few percent more bytes.
    """
    path = Path(path)
    if path.parent != Path():
        path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(recording.meta, allow_nan=True, default=_json_default)
    members = {"meta": np.frombuffer(text.encode("utf-8"), dtype=np.uint8)}
    members.update({name: _narrow(a) for name, a in recording.arrays.items()})
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=compresslevel) as zf:
        for name, array in members.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(array), allow_pickle=False)
    return path


def _narrow(array: np.ndarray) -> np.ndarray:
    """``array`` in the narrowest signed integer type that holds its values."""
    if array.dtype.kind != "i" or array.size == 0 or array.dtype.itemsize <= 1:
        return array
    lo, hi = int(array.min()), int(array.max())
    for dtype in (np.int8, np.int16, np.int32):
        info = np.iinfo(dtype)
        if dtype().itemsize < array.dtype.itemsize and info.min <= lo and hi <= info.max:
            return array.astype(dtype)
    return array


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"recording metadata: {type(value).__name__} is not JSON-serialisable")


def load_recording(path: str | Path) -> Recording:
    """Reads a recording written by :func:`save_recording`, all arrays as numpy arrays.

    Raises:
        FileNotFoundError: No such file.
        ValueError: The file is not a recording, is truncated or corrupt, lacks arrays, or has
            a newer format version; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"recording {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: _widen(name, data[name]) for name in data.files}
    except Exception as exc:  # a damaged archive fails in many ways (zlib, zip headers, ...)
        raise ValueError(
            f"{path} is not a readable episode recording (truncated or corrupt?): {exc}"
        ) from exc
    if "meta" not in arrays:
        raise ValueError(f"{path} is not an episode recording: it has no 'meta' entry")
    try:
        meta = json.loads(arrays.pop("meta").tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: the recording's metadata is not valid JSON: {exc}") from exc
    version = meta.get("format_version") if isinstance(meta, dict) else None
    if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
        raise ValueError(
            f"{path}: recording format_version {version!r} is not supported (this package "
            f"reads versions 1..{FORMAT_VERSION}; upgrade warehouse-prescheduling?)"
        )
    missing = [name for name in REQUIRED if name not in arrays]
    if missing:
        raise ValueError(f"{path}: the recording lacks the arrays {missing}")
    if "tick_nodes" in arrays:
        ticks = arrays["tick_nodes"]
        robots = int(meta.get("num_robots", -1))
        if not float(meta.get("tick_s", 0) or 0) > 0 or ticks.ndim != 2 or ticks.shape[1] != robots:
            raise ValueError(
                f"{path}: its traffic arrays are inconsistent: tick_nodes of shape {ticks.shape} "
                f"for {robots} robots, tick_s {meta.get('tick_s')!r}"
            )
    return Recording(meta=meta, arrays=arrays)


# Documented integer types of the arrays (save_recording may store them narrower).
WIDE = {"edge_indptr": np.int64, "leg_path_ptr": np.int64, "node_role": np.int8}
WIDE.update(robot_state=np.int8, leg_kind=np.int8, robot_sector=np.int16, task_sector=np.int16)
WIDE.update(sector_open=np.int16)


def _widen(name: str, array: np.ndarray) -> np.ndarray:
    if array.dtype.kind != "i" or name == "meta":
        return array
    return array.astype(WIDE.get(name, np.int32), copy=False)
