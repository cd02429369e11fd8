"""The units of work of ``warehouse-bench tables``: what one cell computes, in any process.

A cell is a plain ``dict`` configuration (JSON-safe, so it is also its key in the results store)
with a ``kind``:

* ``predict`` (Table II): fit one predictor on one synthetic data set's training part and score
  MAE / RMSE / WMAPE at each horizon on its test part; it also keeps a short slice of predicted
  against true flow (``flow/<dataset>/<predictor>.npz``) for the plot.
* ``train`` (Tables III and IV): fit a learned predictor on ``history_days`` of a scenario's own
  past and save the checkpoint under ``checkpoints/``, so every horizon and run of that scenario
  reuses it.
* ``simulate`` (Tables III, V, VI): one policy (with its ``options``) on one preset scenario,
  load and run. Its ``map`` is a preset (``small``, ``middle``, ``large``) or a map file: a
  bundled map by name (``warehouse_small``, ``warehouse_large``) or a path to a ``.map``; a map
  file's cell also carries its ``robots`` and ``tasks`` (:func:`map_fields`), and its scenario is
  built at the load's calibrated window (:mod:`warehouse_env.sim.mapscenario`).
* ``lifelong`` (Table IV): one policy on a multi-day scenario of one preset.

:func:`execute` runs any of them and returns ``(metrics, wall seconds)``; it only reads and
writes files under the output folder it is given, and never the results store (the process that
owns the store appends the row), so it is safe in worker processes and on Ray.
"""

from __future__ import annotations

import hashlib
import re
import time
from functools import cache
from pathlib import Path
from typing import Any, cast

import numpy as np

from warehouse_env.flow.common import FlowName, check_flow
from warehouse_env.sim.config import SimConfig

__all__ = [
    "FLOW_FRAMES",
    "FLOW_SECTORS",
    "checkpoint_path",
    "execute",
    "flow_sample_path",
    "predict_checkpoint_folder",
]

FLOW_SECTORS = 3  # busiest sectors kept for the predicted-against-true plot
FLOW_FRAMES = 240  # forecast windows kept (evenly spread over the test part when subsampled)
PLOT_HORIZON = 3


def is_preset(name: str) -> bool:
    """Whether a cell's ``map`` names a generated preset (else a map file)."""
    from warehouse_env.world.layouts import PRESETS

    return name in PRESETS


@cache
def _warehouse(name: str) -> Any:
    """One warehouse per map and process (workers run many cells of the same map)."""
    from warehouse_env.world.warehouse import Warehouse

    return Warehouse.from_preset(name) if is_preset(name) else Warehouse.from_file(name)


def map_fields(map_name: str, robots: int | None = None) -> dict[str, Any]:
    """The key fields a map adds to its cells: none for a preset (its cells keep the keys they
    always had), the fleet and tasks of a map file
    (:func:`benchmarks.studies.load_calibration.map_fleet`), so a cell stored with other defaults is
    never taken for this one. ``robots`` sets another fleet, with the tasks in proportion (the
    same tasks per robot, so the same load)."""
    if is_preset(map_name):
        return {}
    from benchmarks.studies.load_calibration import bundled_fleet, estimated_fleet

    # A bundled map's fleet is a constant: its warehouse (and distance table) is not loaded.
    fleet, tasks = bundled_fleet(map_name) or estimated_fleet(_warehouse(map_name))
    if robots is not None:
        if robots < 1:
            raise ValueError(f"--map-robots must be >= 1; got {robots}")
        fleet, tasks = robots, round(tasks * robots / fleet)
    return {"robots": fleet, "tasks": tasks}


def prepare_maps(cells: list[dict[str, Any]]) -> None:
    """Calibrates, in this process, the load of every map file among ``cells`` (once per map,
    fleet and flow: cached on disk), so workers read it instead of each measuring it. Needs the
    cells' :func:`map_fields`."""
    from benchmarks.studies.load_calibration import map_calibration

    wanted = {
        (c["map"], c["robots"], c["tasks"], cell_flow(c))
        for c in cells
        if "map" in c and "robots" in c and not is_preset(c["map"])
    }
    for name, robots, tasks, flow in sorted(wanted):
        map_calibration(_warehouse(name), robots, tasks, flow)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]+", "_", text)


def checkpoint_path(out: Path, cell: dict[str, Any]) -> Path:
    """Where a ``train`` cell keeps its checkpoint."""
    load = f"-{cell['load']}" if cell.get("load") else ""
    name = (
        f"{_slug(cell['map'])}-{cell['scenario']}{load}-seed{cell['seed']}-{_slug(cell['predictor'])}"
        f"-e{cell['epochs']}-w{cell['max_windows']}-d{cell['history_days']:g}"
        f"{'-' + cell['loss'] if cell.get('loss') else ''}.pt"
    )
    return out / "checkpoints" / name


def simulate_cell(
    table: str, map_name: str, seed: int, load: str, run: int = 0, **fields: Any
) -> dict[str, Any]:
    """The configuration of a ``simulate`` cell: one preset scenario (seed, load, run) and the
    policy fields given (``policy``, ``horizon``, ``options``, ...)."""
    return {
        "table": table,
        "kind": "simulate",
        "map": map_name,
        "seed": seed,
        "run": run,
        "load": load,
        **fields,
    }


def flow_fields(flow: str) -> dict[str, Any]:
    """The key fields of a cell's task flow: ``{"flow": flow}``, or none for ``"poisson"``, the
    flow of every cell stored before the wave flow existed (a cell without it is a Poisson one;
    :func:`cell_flow` reads it back)."""
    return {} if flow == "poisson" else {"flow": flow}


def traffic_fields(traffic: str) -> dict[str, Any]:
    """The key field of a simulated cell's traffic model: none for ``"none"`` (every cell stored
    before traffic existed ran without it), else ``{"traffic": traffic}``."""
    return {} if traffic == "none" else {"traffic": traffic}


def cell_flow(config: dict[str, Any]) -> FlowName:
    """The task flow of a cell's configuration: its ``flow`` field, else ``"poisson"``."""
    flow = str(config.get("flow", "poisson"))
    check_flow(flow)
    return cast(FlowName, flow)


def cell_digest(cell: dict[str, Any]) -> str:
    """A short hash of the cell's whole configuration: its files' names carry it, so cells of
    different sweeps (scales, budgets) in one output folder never share a file."""
    from benchmarks.tables.store import cell_key

    return hashlib.sha1(cell_key(cell).encode()).hexdigest()[:12]


def _cell_stem(cell: dict[str, Any]) -> str:
    """A ``predict`` cell's file name stem: its predictor and configuration digest."""
    return f"{_slug(cell['predictor'])}-{cell_digest(cell)}"


def predict_checkpoint_folder(out: Path, cell: dict[str, Any]) -> Path:
    """Where a Table II cell of a learned model keeps its training checkpoints (``last.pt``,
    ``best.pt``) under the sweep's output folder ``out``."""
    return out / "checkpoints" / "table2" / _cell_stem(cell)


def flow_sample_path(out: Path, cell: dict[str, Any]) -> Path:
    """Where a ``predict`` cell keeps its predicted-against-true slice."""
    return out / "flow" / cell["dataset"] / f"{_cell_stem(cell)}.npz"


def _threads() -> None:
    import torch

    torch.set_num_threads(1)  # one process per core: the sweep parallelises across cells


def _scenario(cell: dict[str, Any]) -> Any:
    from warehouse_env.sim.scenario import lifelong_scenario, preset_scenario
    from warehouse_env.world.layouts import DEFAULT_LOAD

    warehouse = _warehouse(cell["map"])
    run = cell.get("run", 0)
    flow = cell_flow(cell)
    if not is_preset(cell["map"]):
        from benchmarks.studies.load_calibration import map_load_scenario

        if cell.get("scenario", "preset") != "preset":
            raise ValueError(
                f"{cell['scenario']} scenarios need a preset map (small, middle, large); "
                f"got the map file {cell['map']!r}"
            )
        fleet = cell if "robots" in cell else map_fields(cell["map"])
        load = cell.get("load", DEFAULT_LOAD)
        return map_load_scenario(
            warehouse, fleet["robots"], fleet["tasks"], load, seed=cell["seed"], run=run, flow=flow
        )
    if cell.get("scenario", "preset") == "preset":
        load = cell.get("load", DEFAULT_LOAD)
        return preset_scenario(
            cell["map"], seed=cell["seed"], run=run, load=load, warehouse=warehouse, flow=flow
        )
    days = float(cell["scenario"].removeprefix("lifelong-").removesuffix("d"))
    load = cell.get("load", "saturated")
    return lifelong_scenario(
        cell["map"], days, seed=cell["seed"], run=run, load=load, warehouse=warehouse, flow=flow
    )


def _predict(cell: dict[str, Any], out: Path) -> dict[str, Any]:
    import predictors
    from benchmarks.plugins import ensure_predictor
    from benchmarks.predict import fit_and_score, own_training
    from predictors.data import load_dataset

    _threads()
    ensure_predictor(cell["predictor"])
    dataset = load_dataset(
        cell["dataset"], days=cell["days"], seed=cell["seed"], flow=cell_flow(cell)
    )
    model = predictors.make(cell["predictor"])
    folder = predict_checkpoint_folder(out, cell)
    # The converged protocol's fields are in a cell only when set (plan_table2).
    protocol: dict[str, Any] = {
        name: cell[name] for name in ("patience", "time_budget_s") if name in cell
    }
    # From the model's own training settings (a plug-in's may set its learning rate, say).
    config = own_training(
        model,
        epochs=cell["epochs"],
        max_windows=cell["max_windows"],
        max_val_windows=cell["max_windows"],
        seed=cell.get("train_seed", cell["seed"]),
        device="cpu",  # the same numbers on every machine of a sweep (pool or Ray)
        checkpoint_dir=str(folder),
        progress=False,
        mc_samples=0,  # the table scores the mean forecast only
        **protocol,
    )
    # An interrupted training run of this very cell continues from its last finished epoch.
    scored = fit_and_score(
        model,
        dataset,
        config,
        tuple(cell["horizons"]),
        max_eval_windows=cell["max_eval_windows"],
        resume=(folder / "last.pt").exists(),
    )
    report, frames, y_true, y_pred = scored.report, scored.frames, scored.y_true, scored.y_pred
    metrics: dict[str, Any] = {f"h{h}": per for h, per in scored.metrics.items()}
    metrics.update(
        num_parameters=report.num_parameters,
        seconds_per_epoch=report.mean_epoch_seconds,
        epochs_run=report.epochs,
        best_epoch=report.best_epoch,
        test_windows=len(frames),
        sectors=dataset.num_sectors,
        stopped=report.stop_reason,
        fit_seconds=scored.fit_seconds,  # this call's, scoring included
        train_seconds=report.train_seconds,  # every epoch's, those before a resume included
        train_cpu_seconds=report.train_cpu_seconds,  # their CPU time (None: not recorded)
        resumed_from=report.resumed_from,
        # The learning curves (mean loss per epoch, resumed epochs included): what tells a
        # model that trains slowly from one that cannot fit (benchmarks.studies.fit_curves).
        train_loss=[float(v) for v in report.train_loss],
        val_loss=[float(v) for v in report.val_loss],
    )
    if len(frames):
        busiest = np.argsort(-y_true[:, 0].sum(axis=0), kind="stable")[:FLOW_SECTORS]
        n = min(FLOW_FRAMES, len(frames))
        path = flow_sample_path(out, cell)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(
            path,
            frames=frames[:n] + PLOT_HORIZON - 1,
            sectors=busiest,
            true=y_true[:n, PLOT_HORIZON - 1][:, busiest],
            pred=y_pred[:n, PLOT_HORIZON - 1][:, busiest],
        )
    return metrics


def _train(cell: dict[str, Any], out: Path) -> dict[str, Any]:
    import predictors
    from benchmarks.plugins import ensure_predictor

    _threads()
    ensure_predictor(cell["predictor"])
    path = checkpoint_path(out, cell)
    scenario = _scenario(cell)
    model = predictors.make(
        cell["predictor"],
        epochs=cell["epochs"],
        max_windows=cell["max_windows"],
        seed=cell["seed"],
        device="cpu",
        progress=False,
        **({"loss": cell["loss"]} if cell.get("loss") else {}),
    )
    report = model.fit(scenario.history(cell["history_days"]))
    path.parent.mkdir(parents=True, exist_ok=True)  # also for a plug-in's own save()
    model.save(path)  # whole or absent: Predictor.save writes atomically
    return {
        "checkpoint": str(path.relative_to(out)),
        "num_parameters": report.num_parameters,
        "seconds_per_epoch": report.mean_epoch_seconds,
        "epochs_run": report.epochs,
        "fit_seconds": report.fit_seconds,
    }


# Scenario identity and predictor provenance are in the cell's configuration already.
_NOT_METRICS = ("policy", "policy_label", "map", "seed", "run", "predictor", "predictor_source")


def _simulate(cell: dict[str, Any], out: Path) -> dict[str, Any]:
    from benchmarks.plugins import ensure_policy, ensure_predictor
    from benchmarks.runs import run_on_scenario

    policy = cell["policy"]
    ensure_policy(policy)
    source = cell.get("predictor")
    if source:
        ensure_predictor(source)  # a plug-in resolves in this process too
        _threads()
    if cell.get("checkpoint"):
        path = out / cell["checkpoint"]
        if not path.exists():
            raise FileNotFoundError(
                f"checkpoint {path} is missing: its train cell ({source} on {cell['map']} "
                f"seed {cell['seed']}) failed or was not run; rerun the sweep"
            )
        source = str(path)
    row = run_on_scenario(
        _scenario(cell),
        policy,
        predictor=source,
        horizon=cell.get("horizon", 10),
        history_days=cell.get("history_days", 7.0),
        train_epochs=cell.get("train_epochs", 1),
        # A cell that fits its predictor in place: MAE unless it says (the keys stored before
        # the loss was a setting were MAE fits).
        train_loss=cell.get("train_loss", "mae"),
        options=cell.get("options"),
        sim_config=SimConfig(traffic=cell.get("traffic", "none")),
    )
    return {k: v for k, v in row.items() if k not in _NOT_METRICS}


def execute(cell: dict[str, Any], out: str | Path) -> tuple[dict[str, Any], float]:
    """Runs one cell and returns its metrics and wall time (see the module docstring).

    Raises:
        ValueError: An unknown kind, or whatever the cell's configuration gets wrong (an unknown
            policy or predictor, a missing checkpoint), with the cell named in the message.
    """
    out = Path(out)
    start = time.perf_counter()
    runners = {"predict": _predict, "train": _train, "simulate": _simulate, "lifelong": _simulate}
    try:
        runner = runners[cell["kind"]]
    except KeyError:
        raise ValueError(f"cell of unknown kind {cell.get('kind')!r}: {cell}") from None
    try:
        metrics = runner(cell, out)
    except (ValueError, FileNotFoundError) as err:
        raise ValueError(f"cell {cell}: {err}") from err
    return metrics, time.perf_counter() - start
