"""The predictor part of the leaderboard and the results page: Table II's rows ranked per run.

Per data set, flow and training budget, every predictor by its mean WMAPE over the horizons
scored (the mean over its training seeds first); a run's baselines rank with its learned models;
TDTGCN's ablation variants rank in a group of their own beside the full model.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

from benchmarks.tables.cells import cell_flow
from benchmarks.tables.formatting import (
    Cell,
    finite_mean,
    fixed,
    mark_best,
    markdown_table,
    natural_key,
)
from benchmarks.tables.render import PRIVILEGED_PREDICTORS

__all__ = [
    "ABLATION_GROUP",
    "ABLATION_PREFIX",
    "FULL_MODEL",
    "budget_groups",
    "budget_title",
    "predictor_table",
    "rank_predictors",
    "train_seed",
]

ABLATION_PREFIX = "tdtgcn-no-"
"""The names of TDTGCN's ablation variants (``predictors.registry.TDTGCN_ABLATIONS``; a test
keeps them equal, read here by name so that the leaderboard needs no torch)."""
FULL_MODEL = "tdtgcn"
"""The model the ablation variants take one component from."""
ABLATION_GROUP = ": TDTGCN ablation"
"""The suffix of the group that ranks a budget's ablation variants beside the full model."""


def train_seed(config: dict[str, Any]) -> int:
    """A Table II cell's training seed (a cell without one trained with its data set's)."""
    return int(config.get("train_seed", config.get("seed", 0)))


def budget_title(config: dict[str, Any]) -> str:
    """The training budget of a Table II cell, as its group's title: ``synthetic-bb (wave flow,
    60 days, 200 epochs, 4000 windows, patience 8)``."""
    return (
        f"{config['dataset']} ({cell_flow(config)} flow, {config['days']:g} "
        f"days, {config['epochs']} epoch{'' if config['epochs'] == 1 else 's'}, "
        f"{config.get('max_windows') or 'all'} windows"
        + (f", patience {config['patience']}" if "patience" in config else "")
        + (f", time budget {config['time_budget_s']:g} s" if "time_budget_s" in config else "")
        + ")"
    )


class _Run(NamedTuple):
    """What every cell scored in one run shares, trained or not."""

    dataset: str
    flow: str
    days: float
    epochs: int
    max_windows: int | None  # training windows (None or 0: all)
    max_eval_windows: int | None  # scored test windows (None or 0: all)
    seed: int | None  # the data set's
    horizons: tuple[int, ...]


def _run_fields(config: dict[str, Any]) -> _Run:
    return _Run(
        config["dataset"],
        cell_flow(config),
        config["days"],
        config["epochs"],
        config.get("max_windows"),
        config.get("max_eval_windows"),
        config.get("seed"),
        tuple(config.get("horizons") or ()),
    )


def _what_sets_apart(run: _Run, others: Sequence[_Run]) -> str:
    """The fields in which ``run`` differs from another run of the same title, worded for the
    title: ``data seed 7, 512 test windows``."""
    words = []
    for name in _Run._fields:
        value = getattr(run, name)
        if all(getattr(other, name) == value for other in others):
            continue
        if name == "max_eval_windows":
            words.append(f"{value or 'all'} test windows")
        elif name == "max_windows":
            words.append(f"{value or 'all'} training windows")
        elif name == "seed":
            words.append("no data seed" if value is None else f"data seed {value}")
        elif name == "horizons":
            words.append("horizons " + ("/".join(map(str, value)) or "default"))
        else:
            words.append(f"{name} {value}")
    return ", ".join(words)


def budget_groups(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """The ``predict`` cells grouped by run, each group titled by :func:`budget_title`.

    Cells under one title that were scored in different runs (another data seed, other test
    windows or horizons: two stores read together) would otherwise replace each other per
    training seed; each such group's title names what sets it apart instead, for example
    ``synthetic-bb (wave flow, ..., patience 8, data seed 7)``.
    """
    groups: dict[tuple[str, _Run], list[dict[str, Any]]] = {}
    for row in rows:
        config = row["config"]
        if config.get("kind") == "predict":
            groups.setdefault((budget_title(config), _run_fields(config)), []).append(row)
    runs_of: dict[str, list[_Run]] = {}
    for title, fields in groups:
        runs_of.setdefault(title, []).append(fields)
    titled: dict[str, list[dict[str, Any]]] = {}
    for (title, fields), members in groups.items():
        if len(runs_of[title]) > 1:
            title = f"{title[:-1]}, {_what_sets_apart(fields, runs_of[title])})"
        # Values worded alike (no test-window limit stored as None in one run and 0 in
        # another): numbered, never merged.
        unique, n = title, 1
        while unique in titled:
            n += 1
            unique = f"{title[:-1]}, run {n})"
        titled[unique] = members
    return titled


def rank_predictors(
    rows: Sequence[dict[str, Any]], flow: str | None = None
) -> dict[str, list[dict[str, Any]]]:
    """Per data set, flow and budget, the predictors by mean WMAPE then mean MAE over horizons;
    ``flow-oracle`` (it reads the generator) is a reference, listed last and not ranked.

    Groups are runs (:func:`budget_groups`): cells of one title scored on another data set
    seed, other test windows or horizons are another group, never pooled as training seeds
    (a cell without a ``train_seed`` trained with its data set's seed, so such cells of two
    data seeds are two runs, not two seeds of one).

    A run's untrained rows (the baselines and the flow oracle, stored without the learned
    cells' patience or time budget) rank in its learned groups. TDTGCN's ablation variants
    (``tdtgcn-no-*``) are not models of their own: they rank in a group of their budget's (its
    title plus :data:`ABLATION_GROUP`) beside the full ``tdtgcn``, which also keeps its place
    among the models.

    Args:
        rows: The stored rows (others than ``predict`` cells are skipped).
        flow: Only the data sets of this task flow (all when None).
    """
    ranked: dict[str, list[dict[str, Any]]] = {}
    # What a budget shares with the statistical rows of its run, which carry no training
    # settings (patience, time budget): data set, flow, days, epochs, windows, test windows.
    bases: dict[str, _Run] = {}
    # A model's runs per training seed (a cell without one trained with the data set's seed):
    # the same training stored twice counts once.
    runs: dict[tuple[str, str], dict[int, dict[str, Any]]] = {}
    for budget, members in budget_groups(rows).items():
        bases[budget] = _run_fields(members[0]["config"])
        for row in members:
            config = row["config"]
            runs.setdefault((budget, config["predictor"]), {})[train_seed(config)] = row
    for (budget, predictor), by_seed in runs.items():
        members = list(by_seed.values())
        horizons = sorted(
            {k for r in members for k in r["metrics"] if k.startswith("h") and k[1:].isdigit()},
            key=lambda k: int(k[1:]),
        )
        # The mean over the training seeds, metric by metric.
        per = {
            k: {
                m: finite_mean([r["metrics"].get(k, {}).get(m) for r in members])
                for m in ("mae", "rmse", "wmape")
            }
            for k in horizons
        }
        ranked.setdefault(budget, []).append(
            {
                "predictor": predictor,
                "wmape": finite_mean([p.get("wmape") for p in per.values()]),
                "mae": finite_mean([p.get("mae") for p in per.values()]),
                "per_horizon": per,
                "num_parameters": members[0]["metrics"].get("num_parameters", 0),
                "reference": predictor in PRIVILEGED_PREDICTORS,
                "seeds": len(members),
            }
        )
    _join_untrained(ranked, bases)
    for budget in list(ranked):
        variants = [e for e in ranked[budget] if e["predictor"].startswith(ABLATION_PREFIX)]
        if variants:
            models = [e for e in ranked[budget] if not e["predictor"].startswith(ABLATION_PREFIX)]
            full = [dict(e) for e in models if e["predictor"] == FULL_MODEL]
            if models:
                ranked[budget] = models
            else:  # only variants were run at this budget
                del ranked[budget]
            ranked[budget + ABLATION_GROUP] = [*full, *variants]
            bases[budget + ABLATION_GROUP] = bases[budget]
    for entries in ranked.values():
        entries.sort(key=lambda e: (e["reference"], e["wmape"], e["mae"], e["predictor"]))
    return {
        k: ranked[k]
        for k in sorted(ranked, key=natural_key)
        if flow is None or bases[k].flow == flow
    }


def _join_untrained(ranked: dict[str, list[dict[str, Any]]], bases: dict[str, _Run]) -> None:
    """Moves a group of untrained predictors only (the baselines and the flow oracle) into the
    learned groups of the same run (data set, flow, days, epochs, windows, test windows, data
    seed, horizons: the budget title less the learned cells' patience and time budget), so that
    every learned model is ranked against the references scored with it. A group with no such
    learned group stays as it is."""
    for budget in list(ranked):
        if any(e["num_parameters"] for e in ranked[budget]):
            continue
        hosts = [
            other
            for other in ranked
            if other != budget
            and bases[other] == bases[budget]
            and any(e["num_parameters"] for e in ranked[other])
        ]
        if not hosts:
            continue
        for host in hosts:
            present = {e["predictor"] for e in ranked[host]}
            ranked[host] += [dict(e) for e in ranked[budget] if e["predictor"] not in present]
        del ranked[budget]


def predictor_table(entries: Sequence[dict[str, Any]]) -> str:
    horizons = sorted({h for e in entries for h in e["per_horizon"]}, key=lambda k: int(k[1:]))
    seeds = any(e.get("seeds", 1) > 1 for e in entries)  # means over training seeds
    header = ["Rank", "Predictor", *(["Seeds"] if seeds else []), "mean WMAPE", "mean MAE"]
    header += [f"{h.upper()} MAE" for h in horizons] + ["Parameters"]
    marks = mark_best([None if e["reference"] else e["wmape"] for e in entries])
    body = []
    for i, e in enumerate(entries):
        line: list[Cell | str] = [
            "ref" if e["reference"] else str(i + 1),
            e["predictor"],
            *([str(e.get("seeds", 1))] if seeds else []),
            Cell(f"{e['wmape']:.4f}", e["wmape"], "reference" if e["reference"] else marks[i]),
            f"{e['mae']:.4f}",
        ]
        line += [fixed(e["per_horizon"].get(h, {}).get("mae"), 4) for h in horizons]
        line.append(f"{e['num_parameters']:,}")
        body.append(line)
    return markdown_table(header, body, left=2)
