"""``warehouse-bench report``: the results page, generated from results stores, never pasted.

``warehouse-bench report --results DIR [DIR ...] --out docs/results.md`` reads the results
stores (``results.jsonl`` files, or folders searched for them; :mod:`benchmarks.tables.store`)
and writes one Markdown page:

* **Stores**: each store's path, its cells, the commits and package versions that made them and
  when they finished, so every figure on the page can be traced to a store and a commit;
* **Policies**, per map, load, flow and set of scenarios (the leaderboard's groups,
  :func:`benchmarks.tables.leaderboard.policy_groups`): each policy's MPT, ERR (pickup), ERR
  and MTR as the mean and 95 % interval over the scenarios, and the **paired comparison** with
  the control ``null-km`` on the same scenarios: the MPT reduction ``100 (1 - policy /
  null-km)`` per scenario, its mean and 95 % interval, and the share of ``oracle-km``'s
  reduction at the same horizon and settings (for a policy that gains at all); with a bar plot
  of the reductions per group (``--no-plots``: none);
* **Predictors**, per data set and training budget: WMAPE at each horizon and its mean.

The page holds nothing but what the stores hold (no date of its own), so rendering the same
stores again gives the same page byte for byte; the tests re-render ``docs/results.md`` from
the committed stores and compare.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.tables.formatting import fixed, markdown_table, mean_ci, natural_key, plus_minus
from benchmarks.tables.leaderboard import (
    DEFAULT_HORIZON,
    PolicyGroup,
    disagreements,
    disagreements_section,
    policy_groups,
    rank_entries,
    rank_predictors,
)
from benchmarks.tables.predictor_ranks import budget_groups
from benchmarks.tables.render import paired_reduction, scenario_means
from benchmarks.tables.store import ResultsStore, find_stores
from benchmarks.tables.table2 import PROFILES
from benchmarks.tables.table2_ablation import ABLATION_NOTE, FULL_MODEL, render_table2_ablation

__all__ = [
    "add_report_parser",
    "load_stores",
    "oracle_shares",
    "paired_reductions",
    "render_report",
    "run_report",
]

CONTROL = "null-km"
DWELL = "dwell-km"  # the best policy without foresight: what a forecast must beat
FLOOR_PCT = 60.0  # the plots' axis stops here below zero
ORACLE_PREFIX = "oracle-km"


def _store_files(path: Path) -> list[Path]:
    files = find_stores(path)
    if not files:
        raise FileNotFoundError(f"{path} holds no results store (*.jsonl)")
    return files


Store = tuple[Path, list[dict[str, Any]], list[int]]
"""A store's path, its readable rows and the numbers of its unreadable lines."""


def load_stores(paths: Sequence[str | Path]) -> list[Store]:
    """Each store under ``paths`` with its readable rows and the numbers of the lines it could
    not read, in the order given (a folder's stores sorted by path).

    A line cut short by a killed sweep stays in the store after the sweep resumed (the store
    appends after it), so unreadable lines are skipped, as the leaderboard skips them, and named
    on the page; the cells they held were run again by the resumed sweep.

    Raises:
        FileNotFoundError: A path that does not exist, or a folder without a store.
    """
    stores: list[Store] = []
    for path in paths:
        for file in _store_files(Path(path)):
            store = ResultsStore(file)
            store.load()
            rows = [
                r
                for r in store.rows()
                if isinstance(r.get("config"), dict) and isinstance(r.get("metrics"), dict)
            ]
            stores.append((file, rows, list(store.skipped_lines)))
    return stores


def _short(commit: str) -> str:
    """``0c7800a`` for a full hash, ``0c7800a+dirty`` for one made with uncommitted changes."""
    found = re.fullmatch(r"([0-9a-f]{40})(\+dirty)?", commit)
    return found.group(1)[:7] + (found.group(2) or "") if found else commit


def _stores_table(stores: Sequence[Store]) -> str:
    body = []
    for file, rows, skipped in stores:
        commits = sorted({_short(str(r.get("git_commit", "unknown"))) for r in rows})
        versions = sorted({str(r.get("version", "unknown")) for r in rows})
        finished = sorted(str(r["finished_at"])[:10] for r in rows if r.get("finished_at"))
        span = "-" if not finished else " to ".join(sorted({finished[0], finished[-1]}))
        cell_s = sum(float(r.get("wall_s") or 0.0) for r in rows)
        body.append(
            [
                f"`{file.as_posix()}`",
                str(len(rows)),
                ", ".join(commits),
                ", ".join(versions),
                span,
                f"{cell_s / 60:.0f}",
                ", ".join(map(str, skipped[:5])) + (" ..." if len(skipped) > 5 else "") or "-",
            ]
        )
    header = [
        "Store",
        "Cells",
        "Commits",
        "Versions",
        "Finished",
        "Cell time (min)",
        "Unreadable lines",
    ]
    return markdown_table(header, body, left=1)


def paired_reductions(
    group: PolicyGroup, metric: str = "mpt_min", control_label: str = CONTROL
) -> dict[str, tuple[float, float, int]]:
    """Per entry of the group, the reduction against ``control_label`` (``null-km``) on the
    same scenarios (:func:`~benchmarks.tables.render.paired_reduction`: per scenario seed, runs
    averaged first). Empty when the group has no such entry."""
    control = group.runs.get(control_label)
    if control is None:
        return {}
    base = list(control.values())
    out = {}
    for label, runs in group.runs.items():
        stat = paired_reduction(list(runs.values()), base, metric)
        if stat is not None:
            out[label] = stat
    return out


def _scenario_stat(runs: dict[tuple[int, int], dict[str, Any]], metric: str, factor: float) -> str:
    """The tables' statistic (:func:`~benchmarks.tables.render.scenario_means`)."""
    values = scenario_means(list(runs.values()), metric, factor)
    return plus_minus((*mean_ci(values), len(values)) if values else None, 2)


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def _setting(group: PolicyGroup, label: str) -> tuple[Any, str, Any]:
    """An entry's horizon (the default for a policy without one), options and variant."""
    config = next(iter(group.runs[label].values()))["config"]
    horizon = config.get("horizon")
    options = json.dumps(config.get("options") or {}, sort_keys=True)
    return (DEFAULT_HORIZON if horizon is None else horizon, options, config.get("variant"))


def oracle_shares(
    group: PolicyGroup, paired: dict[str, tuple[float, float, int]]
) -> dict[str, float]:
    """Per entry that gains on null-km, the share of the reduction of the ``oracle-km`` entry
    run at the same setting (horizon, options, variant; a policy without a horizon against the
    default one), in percent; entries without such an oracle-km entry are left out."""
    oracles = {
        _setting(group, label): paired[label][0]
        for label in paired
        if label.startswith(ORACLE_PREFIX)
    }
    shares = {}
    for label, (mean, _, _) in paired.items():
        bound = oracles.get(_setting(group, label))
        if bound is not None and bound > 0 and mean >= 0:
            shares[label] = 100.0 * mean / bound
    return shares


def _group_section(group: PolicyGroup, img_dir: Path | None, out_dir: Path) -> str:
    entries = rank_entries(group, list(group.runs))
    paired = paired_reductions(group)
    # Beside null-km, against the best policy without foresight where the group has it.
    dwell = paired_reductions(group, control_label=DWELL) if DWELL in group.runs else None
    shares = oracle_shares(group, paired)
    header = [
        "Policy",
        "MPT (min)",
        "MPT vs null-km (%)",
        *(["MPT vs dwell-km (%)"] if dwell is not None else []),
        "share of oracle-km's gain",
        "ERR (pickup) (%)",
        "ERR (%)",
        "MTR (%)",
        "Runs",
    ]
    body = []
    for e in entries:
        runs = group.runs[e["policy"]]
        red = paired.get(e["policy"])
        share = f"{shares[e['policy']]:.0f} %" if e["policy"] in shares else "-"
        name = f"{e['policy']} (reference)" if e["reference"] else e["policy"]
        body.append(
            [
                name,
                _scenario_stat(runs, "mpt_min", 1.0),
                plus_minus(red, 1),
                *([plus_minus(dwell.get(e["policy"]), 1)] if dwell is not None else []),
                share,
                _scenario_stat(runs, "err_pickup", 100.0),
                _scenario_stat(runs, "err", 100.0),
                _scenario_stat(runs, "mtr", 100.0),
                str(e["runs"]),
            ]
        )
    commits = sorted(
        {
            _short(str(r.get("git_commit", "unknown")))
            for v in group.runs.values()
            for r in v.values()
        }
    )
    text = f"### {group.title}\n\n" + markdown_table(header, body, left=1)
    text += f"\nCommit {', '.join(commits)}.\n"
    if img_dir is not None and paired:
        path = img_dir / f"results-{_slug(group.title)}.png"
        _plot_reductions(group.title, paired, entries, path)
        text += f"\n![{group.title}: MPT against null-km]({path.relative_to(out_dir).as_posix()})\n"
    return text


def _plot_reductions(
    title: str,
    paired: dict[str, tuple[float, float, int]],
    entries: Sequence[dict[str, Any]],
    path: Path,
) -> None:
    """A horizontal bar per policy: its paired MPT reduction against null-km, with the 95 %
    interval, references hatched."""
    from benchmarks.plots import pyplot, save_figure

    shown = [e for e in entries if e["policy"] in paired and e["policy"] != CONTROL]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 0.45 * len(shown) + 1.2))
    for i, e in enumerate(shown):
        mean, ci, _ = paired[e["policy"]]
        ax.barh(i, mean, xerr=ci, capsize=3, color="#bbbbbb" if e["reference"] else "#4c72b0",
                hatch="//" if e["reference"] else None)  # fmt: skip
    # A policy far below the control (greedy: -200 %) would flatten every other bar: the axis
    # stops at -FLOOR_PCT and such a bar is labelled with its value at the edge.
    highs = [paired[e["policy"]][0] + paired[e["policy"]][1] for e in shown]
    left = max(-FLOOR_PCT, min([-5.0, *(paired[e["policy"]][0] for e in shown)]))
    ax.set_xlim(left * 1.05, max([5.0, *highs]) * 1.05)
    for i, e in enumerate(shown):
        mean = paired[e["policy"]][0]
        if mean < left:
            ax.text(left, i, f" {mean:.0f} %", va="center", ha="left", fontsize=7, color="white")
    ax.set_yticks(range(len(shown)), [e["policy"] for e in shown], fontsize=7)
    ax.invert_yaxis()
    ax.axvline(0.0, color="black", lw=0.8)
    ax.set_xlabel("MPT reduction against null-km (%), mean ± 95 % interval over scenarios")
    ax.set_title(title, fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    save_figure(fig, path)


def _predictor_section(group: str, entries: Sequence[dict[str, Any]]) -> str:
    horizons = sorted({h for e in entries for h in e["per_horizon"]}, key=lambda k: int(k[1:]))
    header = ["Predictor", *[f"{h.upper()} WMAPE" for h in horizons], "mean WMAPE"]
    body = []
    for e in entries:
        cells = [fixed(e["per_horizon"].get(h, {}).get("wmape")) for h in horizons]
        name = f"{e['predictor']} (reference)" if e["reference"] else e["predictor"]
        body.append([name, *cells, fixed(e["wmape"])])
    return f"### {group}\n\n" + markdown_table(header, body, left=1)


def _ablation_sections(rows: Sequence[dict[str, Any]]) -> list[str]:
    """TDTGCN's ablation per training budget, each variant paired with the full model seed by
    seed (:mod:`benchmarks.tables.table2_ablation`); none where no budget has variants."""
    budgets = budget_groups(rows)
    sections = []
    order = {name: i for i, name in enumerate(PROFILES)}  # Table II's order, then by title

    def place(title: str) -> tuple[int, tuple[tuple[str | float, ...], str]]:
        return order.get(budgets[title][0]["config"]["dataset"], len(order)), natural_key(title)

    for title in sorted(budgets, key=place):
        header, body, entries = render_table2_ablation(budgets[title], with_dataset=False)
        if any(e["predictor"] != FULL_MODEL for e in entries):
            sections.append(f"### {title}\n\n" + markdown_table(header, body, left=1))
    if not sections:
        return []
    return [f"## TDTGCN ablation, paired with the full model\n\n{ABLATION_NOTE}", *sections]


def render_report(
    stores: Sequence[Store],
    command: str,
    out: Path,
    plots: bool = True,
) -> str:
    """The Markdown of the results page (and its plots under ``out``'s folder, in ``img/``).

    Args:
        stores: :func:`load_stores`'s result.
        command: The command line that made the page, printed at its top.
        out: Where the page goes; plot paths are relative to its folder.
        plots: Draw the plots (``False``: the page names none).
    """
    # A cell stored twice (the same key in two stores) counts once: the later store's row.
    rows = list({r["key"]: r for _, rows, _ in stores for r in rows}.values())
    out_dir = out.parent
    img_dir = out_dir / "img" if plots else None
    parts = [
        "# Results\n",
        f"```bash\n{command}\n```\n",
        "Generated by the command above from the results stores listed below; do not edit it by "
        "hand: rerun the command. Every figure is the mean over scenarios (each scenario's runs "
        "averaged first) with its 95 % interval (Student t); the paired comparison is against "
        "`null-km` (Hybrid-KM's matcher with no forecast, the control) on the same scenarios, "
        "`100 (1 - policy / null-km)` per scenario, so a positive figure is a gain. "
        "`oracle-km` and `clairvoyant-km` read the true future: they are bounds, not "
        "competitors. Lower is better for every other column.\n",
        "## Stores\n",
        _stores_table(stores),
    ]
    groups = policy_groups(rows)
    groups.sort(key=lambda g: (not g.is_default_setting, g.flow != "wave", g.title))
    parts.append("## Policies\n")
    parts += [_group_section(g, img_dir, out_dir) for g in groups] or ["No policy runs.\n"]
    predictors = rank_predictors(rows)
    parts.append(
        "## Predictors\n\nWMAPE on each data set's test part at each horizon (frames ahead), "
        "lowest first by the mean. A group's title gives the training budget (days of data, "
        "epochs, training windows per epoch): at a short budget the ranking measures how fast a "
        "model learns as much as what it can learn. `flow-oracle` reads the generator: a "
        "bound.\n"
    )
    parts += [_predictor_section(k, v) for k, v in predictors.items()] or ["No predictor runs.\n"]
    parts += _ablation_sections(rows)
    conflicts = disagreements(groups)
    if conflicts:
        parts.append(disagreements_section(conflicts))
    return "\n".join(parts)


def add_report_parser(sub: Any) -> None:
    """Adds the ``report`` subcommand."""
    parser = sub.add_parser(
        "report",
        help="write the results page from results stores",
        description=(
            "Writes a Markdown results page (the stores and their commits, every policy group "
            "with its paired comparison against null-km and a plot, every predictor group) "
            "from the results stores given, so every figure can be traced to a store."
        ),
    )
    parser.add_argument(
        "--results",
        nargs="+",
        required=True,
        metavar="DIR",
        help="results .jsonl files, or folders searched for them",
    )
    parser.add_argument("--out", default="docs/results.md", help="the page (default %(default)s)")
    parser.add_argument("--no-plots", action="store_true", help="draw no plots")
    parser.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    """The ``report`` subcommand."""
    stores = load_stores(args.results)
    out = Path(args.out)
    words = ["warehouse-bench", "report", "--results", *args.results, "--out", args.out]
    command = shlex.join([*words, *(["--no-plots"] if args.no_plots else [])])
    text = render_report(stores, command, out, plots=not args.no_plots)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    cells = sum(len(rows) for _, rows, _ in stores)
    print(f"wrote {out} from {len(stores)} store(s), {cells} cells")
    return 0
