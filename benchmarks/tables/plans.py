"""The cells of each table: the sweep's scales and what each table plans to run.

A plan is a list of cell dicts (:mod:`benchmarks.tables.cells` runs one); planning runs
nothing, so ``tables --dry-run``-style checks and the tests can read a whole sweep cheaply.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.cli_args import TRAIN_LOSSES
from benchmarks.labels import agent_name, policy_label
from benchmarks.tables.ablation import plan_table6
from benchmarks.tables.cells import checkpoint_path, flow_fields, map_fields, traffic_fields
from benchmarks.tables.headroom import HEADROOM_LOADS
from benchmarks.tables.render import PROFILES, REFERENCE_PREDICTORS, TABLE2_HORIZONS
from warehouse_env.flow.common import check_flow
from warehouse_env.world.layouts import DEFAULT_LOAD, check_load

__all__ = [
    "BACKBONES",
    "BUILTIN_POLICIES",
    "SCALES",
    "TABLE3_HORIZONS",
    "TABLES",
    "Scale",
    "Sweeps",
    "default_predictors",
    "plan_sweeps",
    "plan_table2",
    "plan_table3",
    "plan_table4",
    "plan_table5",
    "plan_table6",
]


BACKBONES = ("stgcn", "graph-wavenet", "ddstgcn", "stsgcn", "d2stgnn")
TABLE3_HORIZONS = (5, 10, 15)
BUILTIN_POLICIES = ("greedy", "classic-km", "null-km", "hybrid-km", "oracle-km", "clairvoyant-km")
TABLES = ("2", "3", "4", "5", "6")
TABLE5_PREDICTORS = ("historical-average",)  # plus the sweep's --predictor


@dataclass(frozen=True)
class Scale:
    """The size of a sweep.

    Attributes:
        name: ``smoke`` or ``paper``.
        dataset_days: Days of each synthetic data set (Table II).
        predict_epochs: Training epochs of Table II's learned predictors (early stopping on).
        predict_windows: Training windows per epoch (``None``: all).
        eval_windows: Test windows scored (``None``: all).
        maps: Presets of Table III.
        scenarios: Scenario seeds per map.
        runs: Runs (robot starts) per scenario.
        train_epochs: Epochs of the hybrid-km predictor on each scenario's past.
        train_windows: Its training windows per epoch (``None``: all).
        history_days: Days of each scenario's past it is fitted on.
        lifelong_map: The preset of Table IV.
        lifelong_days: Days of simulated time in Table IV.
        load: The load of Tables III and VI (Table V sweeps every load).
        loads: The loads of Table V.
        first_seed: The first scenario seed (seeds ``first_seed .. first_seed + scenarios - 1``):
            a sweep on seeds an allocator was not tuned on.
        train_loss: The loss the hybrid-km predictor is trained with: ``"mse"`` (the default:
            the mean, which pre-scheduling acts on) or ``"mae"`` (the paper's; it fits the
            median, which for sparse counts is below the mean: 0 at 0.2 tasks per sector-frame).
            Table II keeps the paper's MAE.
        flow: The task flow of every scenario and synthetic data set: ``"wave"`` (the default)
            or ``"poisson"`` (the legacy flow; its cells keep the keys they had before the wave
            flow, so older results stores stay valid for it).
        predict_patience: Table II's early-stopping patience in epochs (``None``: the
            trainer's default, 5; a converged run sets ``predict_epochs`` high and this to 8).
        predict_train_seeds: Table II's training seeds of each learned model, on the same data
            set (empty: one run, seeded like the data set, as before); the table gives the
            mean ± 95 % interval over them.
        predict_time_budget_s: Wall seconds after which a Table II model starts no new epoch
            (``None``: no bound); the table says which runs it ended.
        profiles: Table II's data sets.
    """

    name: str
    dataset_days: float
    predict_epochs: int
    predict_windows: int | None
    eval_windows: int | None
    scenarios: int
    runs: int
    train_epochs: int
    train_windows: int | None
    history_days: float
    lifelong_days: float
    maps: tuple[str, ...] = ("small", "middle", "large")
    lifelong_map: str = "small"
    load: str = DEFAULT_LOAD
    loads: tuple[str, ...] = HEADROOM_LOADS
    first_seed: int = 0
    train_loss: str = "mse"
    flow: str = "wave"
    predict_patience: int | None = None
    predict_train_seeds: tuple[int, ...] = ()
    predict_time_budget_s: float | None = None
    profiles: tuple[str, ...] = PROFILES

    @property
    def seeds(self) -> range:
        return range(self.first_seed, self.first_seed + self.scenarios)

    def __post_init__(self) -> None:
        for name in ("predict_epochs", "scenarios", "runs", "train_epochs"):
            if getattr(self, name) < 1:
                raise ValueError(f"Scale.{name} must be >= 1, got {getattr(self, name)}")
        for load in (self.load, *self.loads):
            check_load(load)
        if self.train_loss not in TRAIN_LOSSES:
            raise ValueError(
                f"Scale.train_loss must be one of {', '.join(TRAIN_LOSSES)}, got "
                f"{self.train_loss!r}"
            )
        check_flow(self.flow)
        if self.first_seed < 0:
            raise ValueError(f"Scale.first_seed must be >= 0, got {self.first_seed}")
        for name in ("dataset_days", "history_days", "lifelong_days"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Scale.{name} must be > 0, got {getattr(self, name)}")
        if self.predict_patience is not None and self.predict_patience < 1:
            raise ValueError(f"Scale.predict_patience must be >= 1, got {self.predict_patience}")
        if any(s < 0 for s in self.predict_train_seeds) or len(
            set(self.predict_train_seeds)
        ) != len(self.predict_train_seeds):
            raise ValueError(
                "Scale.predict_train_seeds must be distinct seeds >= 0, got "
                f"{self.predict_train_seeds}"
            )
        budget = self.predict_time_budget_s
        if budget is not None and not 0 < budget < float("inf"):
            raise ValueError(f"Scale.predict_time_budget_s must be > 0, got {budget}")
        unknown = [p for p in self.profiles if p not in PROFILES]
        if unknown or not self.profiles or len(set(self.profiles)) != len(self.profiles):
            raise ValueError(
                f"Scale.profiles must be distinct names among {', '.join(PROFILES)}; got "
                f"{self.profiles}"
            )


SCALES = {
    "smoke": Scale(
        name="smoke",
        dataset_days=10.0,
        predict_epochs=1,
        predict_windows=256,
        eval_windows=512,
        scenarios=2,
        runs=1,
        train_epochs=2,
        train_windows=1000,
        history_days=7.0,
        lifelong_days=2.0,
    ),
    "paper": Scale(
        name="paper",
        dataset_days=60.0,
        predict_epochs=20,
        predict_windows=4000,
        eval_windows=None,
        scenarios=5,
        runs=5,
        train_epochs=10,
        train_windows=4000,
        history_days=14.0,
        lifelong_days=7.0,
    ),
}


def _is_learned(name: str) -> bool:
    import predictors
    from benchmarks.plugins import ensure_predictor
    from predictors.neural import NeuralPredictor

    ensure_predictor(name)
    return isinstance(predictors.make(name), NeuralPredictor)


def default_predictors(flow: str = "wave") -> list[str]:
    """Table II's rows: the reference baselines (with ``flow-oracle`` on the wave flow, the only
    one whose generator it can read), each backbone plain and embedded, TDTGCN."""
    from predictors.registry import EMBEDDED, available

    names = [n for n in REFERENCE_PREDICTORS if n != "flow-oracle" or flow == "wave"]
    for backbone in BACKBONES:
        if backbone in available():
            names.append(backbone)
            if EMBEDDED.get(backbone) in available():
                names.append(EMBEDDED[backbone])
    return [*names, "tdtgcn"]


# ---------------------------------------------------------------------------------- planning
def plan_table2(scale: Scale, predictors: Sequence[str], seed: int = 0) -> list[dict[str, Any]]:
    """One ``predict`` cell per data set and predictor, and per training seed of a learned
    predictor when ``scale.predict_train_seeds`` is set (the data set's ``seed`` stays).

    The protocol's fields (``patience``, ``train_seed``, ``time_budget_s``) enter a cell only
    when set, so the cells of earlier stores keep their keys. They go to the predictors that
    train (:class:`~predictors.neural.NeuralPredictor`, plug-ins built on it included); a
    plug-in that fits some other way gets one cell without them.
    """
    protocol: dict[str, Any] = {}
    if scale.predict_patience is not None:
        protocol["patience"] = scale.predict_patience
    if scale.predict_time_budget_s is not None:
        protocol["time_budget_s"] = scale.predict_time_budget_s
    with_protocol = bool(protocol or scale.predict_train_seeds)
    # Only a run with the protocol builds the predictors to tell which train (a bad name then
    # stops the plan; without it, it fails its own cell as before).
    predictors = list(dict.fromkeys(predictors))  # a name given twice is one row
    learned_of = {name: with_protocol and _is_learned(name) for name in predictors}
    cells = []
    for profile in scale.profiles:
        for name in predictors:
            learned = learned_of[name]
            train_seeds: Sequence[int | None] = (
                scale.predict_train_seeds if scale.predict_train_seeds and learned else (None,)
            )
            for train_seed in train_seeds:
                cells.append(
                    {
                        "table": "2",
                        "kind": "predict",
                        "dataset": profile,
                        "days": scale.dataset_days,
                        "seed": seed,
                        "predictor": name,
                        "epochs": scale.predict_epochs,
                        "max_windows": scale.predict_windows,
                        "max_eval_windows": scale.eval_windows,
                        "horizons": list(TABLE2_HORIZONS),
                        **(protocol if learned else {}),
                        **({} if train_seed is None else {"train_seed": train_seed}),
                    }
                )
    return cells


def _train_cell(
    scale: Scale, map_name: str, scenario: str, seed: int, predictor: str, load: str
) -> dict[str, Any]:
    return {
        "table": "train",
        "kind": "train",
        "map": map_name,
        "scenario": scenario,
        "load": load,
        "seed": seed,
        "predictor": predictor,
        "epochs": scale.train_epochs,
        "max_windows": scale.train_windows,
        "history_days": scale.history_days,
        # Only a non-default loss enters the key, so the stores of MAE runs stay valid.
        **({"loss": scale.train_loss} if scale.train_loss != "mae" else {}),
        **flow_fields(scale.flow),
    }


def _policy_fields(policy: str) -> dict[str, Any]:
    """A cell's policy, and for a trained RL agent the name given at training (its label)."""
    name = agent_name(policy)
    return {"policy": policy, **({"agent": name} if name else {})}


def _policy_cells(
    base: dict[str, Any],
    scale: Scale,
    predictor: str,
    learned: bool,
    horizons: Sequence[int],
    extra_policies: Sequence[str],
    train: dict[str, Any],
) -> list[dict[str, Any]]:
    """Table III's cells of one scenario and run: the built-in policies, hybrid-km and the
    bounds at each horizon, and the extra policies (each with its own row: two agents whose
    names would give one row are refused)."""
    cells = [{**base, "policy": p} for p in ("greedy", "classic-km", "null-km", "dwell-km")]
    for h in horizons:
        hybrid = {**base, "policy": "hybrid-km", "predictor": predictor, "horizon": h}
        hybrid["history_days"] = scale.history_days  # the past the forecasts start from
        if learned:
            hybrid["checkpoint"] = str(checkpoint_path(Path("."), train))
            if train.get("loss"):
                hybrid["train_loss"] = train["loss"]
        cells.append(hybrid)
        cells += [{**base, "policy": p, "horizon": h} for p in ("oracle-km", "clairvoyant-km")]
    extra = [{**base, **_policy_fields(p)} for p in extra_policies]
    labels: dict[str, str] = {}
    for cell in cells + extra:
        label = policy_label(cell, qualified=True)
        if labels.setdefault(label, cell["policy"]) != cell["policy"]:
            raise ValueError(
                f"--policies: {labels[label]} and {cell['policy']} would share the row "
                f"{label!r}; train the agents with distinct --name"
            )
    return cells + extra


def plan_table3(
    scale: Scale,
    predictor: str,
    extra_policies: Sequence[str] = (),
    horizons: Sequence[int] = TABLE3_HORIZONS,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(train cells, simulate cells)`` of Table III (at ``scale.load``)."""
    from benchmarks.tables.cells import simulate_cell

    learned = _is_learned(predictor)
    trains, sims = [], []
    for map_name in scale.maps:
        for seed in scale.seeds:
            train = _train_cell(scale, map_name, "preset", seed, predictor, scale.load)
            if learned:
                trains.append(train)
            for run in range(scale.runs):
                base = simulate_cell("3", map_name, seed, scale.load, run=run)
                sims += _policy_cells(
                    base, scale, predictor, learned, horizons, extra_policies, train
                )
    return trains, sims


def plan_table4(
    scale: Scale, predictor: str, extra_policies: Sequence[str] = (), horizon: int = 10
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(train cells, lifelong cells)`` of Table IV (one map, one long scenario: its seed is
    ``scale.first_seed``, so a held-out sweep holds this table out too)."""
    learned = _is_learned(predictor)
    scenario = f"lifelong-{scale.lifelong_days:g}d"
    seed = scale.first_seed
    train = _train_cell(scale, scale.lifelong_map, scenario, seed, predictor, "saturated")
    base = {"table": "4", "kind": "lifelong", "map": scale.lifelong_map, "seed": seed, "run": 0}
    base.update(scenario=scenario, load="saturated")
    cells = _policy_cells(base, scale, predictor, learned, (horizon,), extra_policies, train)
    return ([train] if learned else []), cells


def plan_table5(scale: Scale, predictor: str) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(train cells, simulate cells)`` of Table V (:mod:`benchmarks.tables.headroom`)."""
    from benchmarks.tables import headroom

    names = list(dict.fromkeys([*TABLE5_PREDICTORS, predictor]))
    learned = {name: _is_learned(name) for name in names}

    def train(map_name: str, seed: int, name: str, load: str) -> dict[str, Any]:
        return _train_cell(scale, map_name, "preset", seed, name, load)

    return headroom.plan_table5(
        scale.maps, scale.loads, scale.seeds, names, learned, train, scale.history_days
    )


# --------------------------------------------------------------------------------------- CLI


Sweeps = dict[str, list[tuple[str, list[dict[str, Any]]]]]


def plan_sweeps(
    scale: Scale,
    tables: Sequence[str],
    *,
    predictors: Sequence[str] | None,
    predictor: str,
    policies: Sequence[str],
    horizons: Sequence[int],
    ablation_predictor: str,
    traffic: str,
    map_robots: int | None,
) -> Sweeps:
    """Each table's sweeps, ``(name, cells)`` in the order they run, as ``tables`` runs them.

    The cells are complete: every scenario and data set follows ``scale.flow``, every episode
    ``traffic``, and a map file has its fleet (``map_robots``: another, same load).

    Args:
        scale: The scale, with the command's overrides.
        tables: Which of :data:`TABLES` to plan.
        predictors: Table II's rows (None: :func:`default_predictors`).
        predictor: The learned predictor of hybrid-km in Tables III-V.
        policies: Extra policies of Tables III and IV.
        horizons: Table III's horizons.
        ablation_predictor: Table VI's predictor.
        traffic: The episodes' traffic model.
        map_robots: The fleet of map files (None: their calibrated default).
    """
    planned: Sweeps = {}
    if "2" in tables:
        names = predictors or default_predictors(scale.flow)
        planned["2"] = [("table II", plan_table2(scale, names))]
    if "3" in tables:
        trains, cells3 = plan_table3(scale, predictor, policies, tuple(horizons))
        planned["3"] = [("table III predictors", trains), ("table III", cells3)]
    if "4" in tables:
        trains4, cells4 = plan_table4(scale, predictor, policies)
        planned["4"] = [("table IV predictor", trains4), ("table IV", cells4)]
    if "5" in tables:
        trains5, cells5 = plan_table5(scale, predictor)
        planned["5"] = [("table V predictors", trains5), ("table V", cells5)]
    if "6" in tables:
        cells6 = plan_table6(
            scale.maps, scale.seeds, scale.load, ablation_predictor, scale.history_days
        )
        planned["6"] = [("table VI", cells6)]
    for sweeps in planned.values():
        for _, cells in sweeps:
            for cell in cells:
                cell.update(flow_fields(scale.flow))
                if cell["kind"] in ("simulate", "lifelong"):
                    cell.update(traffic_fields(traffic))
                if "map" in cell:
                    cell.update(map_fields(cell["map"], map_robots))
    return planned
