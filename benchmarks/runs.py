"""One policy on one scenario: what ``simulate``, ``quickstart`` and the tables' cells share.

:func:`run_policy` builds the scenario (a preset at a load, or a map file at the load's
calibrated window, :mod:`warehouse_env.sim.mapscenario`, unless a window is given) and calls
:func:`run_on_scenario`, which builds the policy and simulates the episode:

* ``greedy``, ``classic-km`` (with its options, e.g. ``rematch``, ``age_weight``): as registered;
* the pre-scheduling family, all on Hybrid-KM's matcher: ``null-km`` (zero forecast: the
  control that differs only in foresight), ``dwell-km`` (idle robots held at home positions
  planned from the scenario's past: the best control without foresight), ``hybrid-km`` (a
  predictor fitted on the scenario's past, or a checkpoint), ``oracle-km`` (the true future
  counts per sector) and ``clairvoyant-km`` (the true future tasks, node by node, ``horizon``
  frames ahead). ``hybrid-km`` with ``predictor="flow-oracle"`` forecasts from the scenario's
  wave flow itself (privileged: the ceiling of a forecast). Anchor nodes
  come from the past tasks' pickups (``Scenario.history_pickups``), never from the episode;
* ``ppo:MODEL.zip``: a trained PPO agent played through the environment; likewise
  ``residual-ppo:MODEL.zip`` and ``maskable-ppo:MODEL.zip`` (:mod:`benchmarks.rl.agents`).

A hybrid-km forecaster is wrapped in :class:`~predictors.precomputed.PrecomputedForecaster`: the
forecasts of all the episode's frames are made in one batched pass (each still from its own past
only), instead of one forward pass per 30 s frame.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np

import allocators
from benchmarks.labels import agent_name, policy_label
from benchmarks.studies.load_calibration import map_load_scenario
from warehouse_env.flow.common import FlowName
from warehouse_env.flow.waves import WaveFlowModel
from warehouse_env.sim.flow_forecast import FlowOracleForecaster
from warehouse_env.sim.mapscenario import MAP_FILE_ROBOTS, MAP_FILE_TASKS
from warehouse_env.sim.scenario import Scenario, ScenarioConfig, build_scenario, preset_scenario
from warehouse_env.sim.simulator import SimConfig
from warehouse_env.world.layouts import DEFAULT_LOAD
from warehouse_env.world.warehouse import Warehouse

PRESCHEDULING = ("null-km", "dwell-km", "hybrid-km", "oracle-km", "clairvoyant-km")
DEFAULT_PREDICTOR = "graph-wavenet"
"""hybrid-km's predictor when none is named: the learned model recommended for pre-scheduling
(trained with MSE on the scenario's past; docs/dwell.md says why)."""
FLOW_ORACLE = "flow-oracle"
"""hybrid-km's privileged predictor in the simulator: the scenario's own flow oracle
(:mod:`warehouse_env.sim.flow_forecast`), the most a forecast can know: a
bound, like oracle-km."""
EPISODE_TAIL_S = 4 * 3600.0  # frames after the last publish that the batched forecast covers


def run_policy(
    preset_name: str | None,
    policy: str,
    seed: int,
    *,
    run: int = 0,
    robots: int | None = None,
    tasks: int | None = None,
    window_h: float | None = None,
    load: str = DEFAULT_LOAD,
    map_file: str | None = None,
    sectors: int | None = None,
    connectivity: int = 4,
    sim_config: SimConfig | None = None,
    warehouse: Warehouse | None = None,
    progress: bool = False,
    max_steps: int | None = None,
    predictor: str | None = None,
    horizon: int = 10,
    history_days: float = 7.0,
    train_epochs: int = 2,
    train_loss: str = "mse",
    options: dict[str, Any] | None = None,
    flow: FlowName = "wave",
    record: str | Path | None = None,
) -> dict[str, Any]:
    """Runs one policy on one scenario and returns the metrics and settings as a dict.

    ``record``: write the episode's recording (:mod:`warehouse_env.recording.episode`) to this file.

    A ``map_file`` (default :data:`MAP_FILE_ROBOTS` robots, :data:`MAP_FILE_TASKS` tasks) is
    published over ``window_h`` when given, else over the calibrated window of ``load``
    (:func:`benchmarks.studies.load_calibration.map_load_scenario`: measured once per map, fleet and
    task count, then cached).

    ``hybrid-km`` takes a ``predictor`` (:data:`DEFAULT_PREDICTOR` when None): a registered
    name (fitted first on ``history_days`` of
    the scenario's own past, never the evaluated episode; learned models train for
    ``train_epochs`` with ``train_loss``, ``mse`` by default: pre-scheduling acts on the expected
    count, which MSE estimates and MAE does not) or a checkpoint path. The other policies need none.
    """
    start = time.perf_counter()
    window_s = None if window_h is None else window_h * 3600.0
    if map_file:
        warehouse = warehouse or Warehouse.from_file(
            map_file, sectors=sectors, connectivity=connectivity, progress=progress
        )
        robots, tasks = robots or MAP_FILE_ROBOTS, tasks or MAP_FILE_TASKS
        if window_s is None:  # the load's calibrated window (benchmarks.studies.load_calibration)
            scenario = map_load_scenario(
                warehouse,
                robots,
                tasks,
                load,
                seed=seed,
                run=run,
                flow=flow,
            )
        else:
            config = ScenarioConfig(robots=robots, tasks=tasks, arrival_window_s=window_s)
            scenario = build_scenario(warehouse, config, seed=seed, run=run, flow=flow)
    else:
        assert preset_name is not None
        scenario = preset_scenario(
            preset_name,
            seed=seed,
            run=run,
            robots=robots,
            tasks=tasks,
            arrival_window_s=window_s,
            load=load,
            warehouse=warehouse,
            progress=progress,
            flow=flow,
        )
    out = run_on_scenario(
        scenario,
        policy,
        sim_config=sim_config,
        progress=progress,
        max_steps=max_steps,
        predictor=predictor,
        horizon=horizon,
        history_days=history_days,
        train_epochs=train_epochs,
        train_loss=train_loss,
        options=options,
        record=record,
    )
    out["load"] = None if window_h is not None else load
    out["wall_s"] = time.perf_counter() - start
    return out


def run_on_scenario(
    scenario: Scenario,
    policy: str,
    *,
    sim_config: SimConfig | None = None,
    progress: bool = False,
    max_steps: int | None = None,
    predictor: str | None = None,
    horizon: int = 10,
    history_days: float = 7.0,
    train_epochs: int = 2,
    train_loss: str = "mse",
    options: dict[str, Any] | None = None,
    record: str | Path | None = None,
) -> dict[str, Any]:
    """Runs one policy on a built scenario (a preset's, a map file's or a lifelong one).

    Returns the policy (and its table label), scenario identity, fleet and load, the episode's
    metrics and, for the pre-scheduling family, the predictor's settings.
    """
    identity: dict[str, Any] = {
        "policy": policy,
        "policy_label": policy_label(
            {"policy": policy, "options": options, "agent": agent_name(policy)}
        ),
        "map": scenario.warehouse.name,
        "seed": scenario.seed,
        "run": scenario.run,
        "flow": "wave" if isinstance(scenario.flow, WaveFlowModel) else "poisson",
        "robots": scenario.config.robots,
        "tasks": scenario.config.tasks,
        "arrival_window_s": scenario.config.arrival_window_s,
        # Only traffic enters the identity, so rows without it keep the keys they had.
        **({"traffic": sim_config.traffic} if sim_config and sim_config.traffic != "none" else {}),
    }
    is_agent = policy.startswith("ppo:") or policy.partition(":")[0] in (
        "residual-ppo",
        "maskable-ppo",
    )
    if is_agent and "traffic" in identity:
        raise ValueError(
            f"{policy}: trained agents play through their env without traffic here; run them "
            "with --traffic none"
        )
    if policy.startswith("ppo:"):
        if record is not None:
            raise ValueError("--record does not apply to ppo: policies (they run in the env)")
        return {
            **identity,
            **_run_ppo(policy[4:], scenario, sim_config or SimConfig(), max_steps),
        }
    if policy.partition(":")[0] in ("residual-ppo", "maskable-ppo"):
        from benchmarks.rl.agents import play_agent

        if record is not None:
            raise ValueError("--record does not apply to RL agents (they run in the env)")
        interval = (sim_config or SimConfig()).decision_interval_s
        return {**identity, **play_agent(policy, scenario, interval, max_steps)}
    extra: dict[str, Any] = {}
    if policy in PRESCHEDULING:
        allocator, extra = prescheduling_policy(
            policy,
            scenario,
            predictor,
            horizon,
            history_days,
            train_epochs,
            progress,
            options or {},
            train_loss,
        )
    else:
        allocator = allocators.make(policy, **(options or {}))
    if record is None:
        result = scenario.simulator(sim_config).run(allocator, progress=progress)
    else:
        result = _run_and_record(scenario, allocator, sim_config, progress, identity, record)
    if "forecaster" in extra:
        wrapper = extra.pop("forecaster")
        extra["forecast_lookups"] = wrapper.lookups
        extra["forecast_direct"] = wrapper.direct
    return {
        **identity,
        **result.metrics.to_dict(),
        **extra,
        "steps": result.steps,
        "truncated": bool(result.truncated),
        "sim_wall_s": result.wall_s,
    }


def _run_and_record(
    scenario: Scenario,
    allocator: Any,
    sim_config: SimConfig | None,
    progress: bool,
    identity: dict[str, Any],
    record: str | Path,
) -> Any:
    """Runs the episode recorded (bit for bit the plain run) and writes the recording."""
    from warehouse_env.recording.episode import run_recorded, save_recording

    result, recording = run_recorded(
        scenario.simulator(sim_config), allocator, progress=progress, meta=dict(identity)
    )
    save_recording(recording, record)
    return result


def episode_counts(scenario: Scenario, tail_s: float = EPISODE_TAIL_S) -> np.ndarray:
    """Tasks published per frame and sector over the episode and ``tail_s`` after its last
    publish: what the simulator will have published by each frame. # (frames, λ) float32"""
    tasks = scenario.tasks
    frame_s = tasks.frame_s
    last = float(tasks.publish_s[-1]) if len(tasks) else 0.0
    frames = int(np.ceil((last + tail_s) / frame_s)) + 1
    counts = np.zeros((frames, scenario.warehouse.sectors.num_sectors), dtype=np.float32)
    if len(tasks):
        np.add.at(counts, (np.floor(tasks.publish_s / frame_s).astype(np.int64), tasks.sector), 1)
    return counts


def prescheduling_policy(
    policy: str,
    scenario: Scenario,
    predictor: str | None,
    horizon: int,
    history_days: float,
    train_epochs: int,
    progress: bool,
    options: dict[str, Any],
    train_loss: str = "mse",
) -> tuple[Any, dict[str, Any]]:
    """Builds null-km, dwell-km (its plan from the scenario's past), hybrid-km (its predictor
    fitted on the scenario's past), oracle-km or clairvoyant-km; returns the allocator and what
    to record about it."""
    info: dict[str, Any] = {"horizon_frames": horizon}
    if policy == "null-km":
        return allocators.make("null-km", horizon_frames=horizon, **options), info
    if policy == "clairvoyant-km":
        lookahead = horizon * scenario.config.frame_s
        return allocators.make("clairvoyant-km", lookahead_s=lookahead, **options), info
    pickups = scenario.history_pickups(history_days)
    if policy == "dwell-km":  # its plan from the scenario's past only
        made = allocators.make(
            "dwell-km",
            past=scenario.history(history_days),
            pickup_counts=pickups,
            horizon_frames=horizon,
            **options,
        )
        return made, info
    if policy == "oracle-km":
        made = allocators.make(
            "oracle-km", horizon_frames=horizon, pickup_counts=pickups, **options
        )
        return made, info
    predictor = predictor or DEFAULT_PREDICTOR
    from allocators.hybrid_config import HybridKMConfig
    from predictors.precomputed import PrecomputedForecaster

    start = time.perf_counter()
    history = scenario.history(history_days)  # a learned predictor is fitted on all of it
    keep = int(options.get("past_frames", HybridKMConfig().past_frames))
    past = history.slice_frames(max(0, history.num_frames - keep), history.num_frames)
    forecaster: Any
    if predictor == FLOW_ORACLE:  # privileged: the scenario's generator, nothing to fit
        forecaster = FlowOracleForecaster(scenario, horizon)
        source = "privileged: the scenario's wave flow (warehouse_env.sim.flow_forecast)"
    else:
        model, source = fitted_predictor(
            predictor, history, horizon, train_epochs, progress, train_loss
        )
        forecaster = PrecomputedForecaster(
            model, past.extended(episode_counts(scenario)), first_frame=past.num_frames
        )
    allocator = allocators.make(
        "hybrid-km",
        forecaster=forecaster,
        past=past,
        horizon_frames=horizon,
        pickup_counts=pickups,
        **options,
    )
    info.update(
        predictor=predictor,
        predictor_source=source,
        predictor_setup_s=time.perf_counter() - start,
    )
    if isinstance(forecaster, PrecomputedForecaster):  # its lookup counts are recorded
        info["forecaster"] = forecaster
    return allocator, info


def fitted_predictor(
    predictor: str,
    past: Any,
    horizon: int,
    train_epochs: int = 2,
    progress: bool = False,
    train_loss: str = "mse",
    options: dict[str, Any] | None = None,
) -> tuple[Any, str]:
    """The predictor hybrid-km forecasts with: a checkpoint loaded, or a registered name fitted
    on ``past`` (a learned one for ``train_epochs`` with ``train_loss``); and where it came from.
    ``options`` are more ``predictors.make`` keywords (e.g. ``input_frames``), for any predictor.

    Raises:
        ValueError: It forecasts fewer than ``horizon`` frames.
    """
    import predictors
    from predictors.neural import NeuralPredictor

    if Path(predictor).exists():
        model = predictors.load(predictor)
        source = "checkpoint"
    else:
        fit_options = {
            "epochs": train_epochs,
            "max_windows": 2000,
            "progress": progress,
            "loss": train_loss,
        }
        model = predictors.make(
            predictor, **training_options(predictor, fit_options), **(options or {})
        )
        model.fit(past)
        days = past.num_frames * past.interval_s / 86400.0
        source = f"fitted on {days:g} days of the scenario's past"
        if isinstance(model, NeuralPredictor):
            source += f" ({train_loss} loss)"
    if isinstance(model, NeuralPredictor) and model.train_config.mc_samples:
        # The forecast's spread from the validation residuals only: MC-dropout passes make
        # every frame its own forward passes (no batching), about 50x the episode's time.
        model.train_config = dataclasses.replace(model.train_config, mc_samples=0)
    if getattr(model, "horizon", horizon) < horizon:
        raise ValueError(
            f"predictor {predictor} forecasts {model.horizon} frames; --horizon is {horizon}"
        )
    return model, source


def training_options(name: str, options: dict[str, Any]) -> dict[str, Any]:
    """``options`` for a learned predictor, none for a statistical one (which takes no
    training settings)."""
    import predictors
    from predictors.neural import NeuralPredictor

    return options if isinstance(predictors.make(name), NeuralPredictor) else {}


def _run_ppo(
    model_path: str, scenario: Scenario, sim_config: SimConfig, max_steps: int | None
) -> dict[str, Any]:
    """Plays a saved PPO model on ``scenario`` through the environment."""
    from benchmarks.rl.ppo import load_ppo, run_env_episode
    from warehouse_env.envs import PreScheduleEnv

    model, settings = load_ppo(model_path)
    env = PreScheduleEnv(
        robots=scenario.config.robots,
        tasks=scenario.config.tasks,
        arrival_window_s=scenario.config.arrival_window_s,
        decision_interval_s=sim_config.decision_interval_s,
        max_open_tasks=int(settings.get("max_open_tasks", 64)),
        horizon_frames=int(settings.get("horizon_frames", 10)),
        warehouse=scenario.warehouse,
    )
    expected = model.observation_space["robot_state"].shape
    if env.core.observation_space["robot_state"].shape != expected:
        raise ValueError(
            f"the PPO model {model_path} was trained for {expected[0]} robots; this scenario has "
            f"{scenario.config.robots} (pass --robots {expected[0]})"
        )
    start = time.perf_counter()
    out = run_env_episode(
        env,
        lambda obs: model.predict(obs, deterministic=True)[0],
        scenario.seed,
        scenario.run,
        max_steps=max_steps,
    )
    out["sim_wall_s"] = time.perf_counter() - start
    return out
