"""Cells of one entry and episode stored twice with different metrics: which one a table keeps.

Two stores (or one store rerun at another commit) can hold the same episode of the same entry
with different metrics. The leaderboard and the results page keep the cell finished last and
list every such pair, so nothing is silently averaged or dropped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["EPISODE_METRICS", "Disagreement", "disagreements_section", "kept_cell"]

EPISODE_METRICS = ("mpt_min", "err", "err_pickup", "mtr")
"""The metrics a leaderboard row shows: two cells of one label and (seed, run) must agree on
them to be the same episode."""


@dataclass(frozen=True)
class Disagreement:
    """Two stored cells of one entry and episode whose metrics differ (run at different commits,
    say): the leaderboard keeps the one finished last and lists the pair.

    Attributes:
        label: The entry (policy label, qualified).
        seed, run: The episode.
        kept, dropped: ``(finished_at, git commit, MPT in minutes)`` of each cell.
    """

    label: str
    seed: int
    run: int
    kept: tuple[str, str, float]
    dropped: tuple[str, str, float]

    def describe(self) -> str:
        def cell(c: tuple[str, str, float]) -> str:
            return f"MPT {c[2]:.4f} min (commit {c[1] or '?'}, finished {c[0] or '?'})"

        return (
            f"{self.label}, seed {self.seed} run {self.run}: kept {cell(self.kept)}, "
            f"dropped {cell(self.dropped)}"
        )


def kept_cell(
    old: dict[str, Any] | None, new: dict[str, Any], label: str, pair: tuple[int, int]
) -> dict[str, Any]:
    """The cell an entry keeps for one episode: the first, unless a later-finished one disagrees
    on the metrics shown (:data:`EPISODE_METRICS`).

    Args:
        old: The row kept so far for this episode, or None for the first one seen.
        new: Another stored row of the same entry and episode.
        label: The entry (policy label, qualified), for the disagreement's record.
        pair: The episode's ``(seed, run)``.

    Returns:
        The row to keep. When the two disagree it is the one finished last, with the pair
        recorded in its ``_disagreements`` list (those of both rows kept), so that the
        leaderboard says which cells it dropped.
    """
    if old is None:
        return new
    shown = [(old["metrics"].get(m), new["metrics"].get(m)) for m in EPISODE_METRICS]
    if all(a == b for a, b in shown):
        return old
    kept, dropped = sorted((old, new), key=lambda r: str(r.get("finished_at", "")))[::-1]

    def stamp(row: dict[str, Any]) -> tuple[str, str, float]:
        mpt = row["metrics"].get("mpt_min")
        return (
            str(row.get("finished_at", "")),
            str(row.get("git_commit", ""))[:7],
            float(mpt) if isinstance(mpt, int | float) else math.nan,
        )

    note = Disagreement(label, pair[0], pair[1], stamp(kept), stamp(dropped))
    earlier = [*old.get("_disagreements", []), *new.get("_disagreements", [])]
    return {**kept, "_disagreements": [*earlier, note]}


def disagreements_section(conflicts: Sequence[Disagreement]) -> str:
    """The "Disagreeing cells" section of the leaderboard and the results page."""
    return (
        "## Disagreeing cells\n\n"
        "These episodes are stored more than once under one entry with different metrics "
        "(run at different commits, say); the tables above use the cell finished last. "
        "Rerun the older store to make them agree.\n\n"
        + "".join(f"- {c.describe()}\n" for c in conflicts)
    )
