"""Table formatting shared by ``tables`` and ``leaderboard``: intervals, best/second marks,
Markdown and CSV.

The Markdown follows the paper's convention: in each compared group the best value is **bold**
and the second best underlined (``<u>...</u>``, which GitHub renders); reference rows (the
statistical predictors, greedy and oracle-km) are shown in italics and take no part in the
ranking.
"""

from __future__ import annotations

import csv
import io
import math
import re
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from scipy import stats

__all__ = [
    "Cell",
    "csv_table",
    "finite_mean",
    "fixed",
    "interval95",
    "mark_best",
    "markdown_table",
    "mean_ci",
    "plus_minus",
    "plus_minus_of",
]


@dataclass(frozen=True)
class Cell:
    """One table entry: its text, the value that ranks it and how it is marked.

    Attributes:
        text: What is shown.
        value: What ranks it (lower is better); ``None`` for no value.
        mark: ``"best"``, ``"second"``, ``"reference"`` or ``""``.
    """

    text: str
    value: float | None = None
    mark: str = ""

    def render(self) -> str:
        """The Markdown of the entry."""
        if not self.text:
            return ""
        if self.mark == "best":
            return f"**{self.text}**"
        if self.mark == "second":
            return f"<u>{self.text}</u>"
        if self.mark == "reference":
            return f"*{self.text}*"
        return self.text


def interval95(values: Sequence[float]) -> float:
    """Half-width of the 95 % confidence interval of the mean (Student's t; 0 for one value)."""
    n = len(values)
    if n < 2:
        return 0.0
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    return float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n))


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """``(mean, 95 % half-width)`` of ``values``.

    Raises:
        ValueError: ``values`` is empty.
    """
    if not values:
        raise ValueError("mean_ci of no values")
    return sum(values) / len(values), interval95(values)


def plus_minus(stat: tuple[float, float, int] | None, digits: int = 2) -> str:
    """``mean ± half-width`` of a ``(mean, half-width, n)`` statistic; the mean alone for one
    sample; ``-`` for none."""
    if stat is None:
        return "-"
    mean, ci, n = stat
    return f"{mean:.{digits}f} ± {ci:.{digits}f}" if n > 1 else f"{mean:.{digits}f}"


def plus_minus_of(
    stat: tuple[float, float, int] | None, runs: int, digits: int = 4, missing: str = "-"
) -> str:
    """:func:`plus_minus` of a figure over ``runs`` runs, marked with how many of them it
    averages where some lack it (``0.3400 ± 0.0100 (2 of 3)``); ``missing`` for none."""
    if stat is None:
        return missing
    text = plus_minus(stat, digits=digits)
    return text if stat[2] == runs else f"{text} ({stat[2]} of {runs})"


def fixed(value: float | None, digits: int = 3) -> str:
    """A figure with ``digits`` decimals, or ``-`` where there is none (a NaN is stored as
    null)."""
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f}"


def mark_best(values: Sequence[float | None]) -> list[str]:
    """``"best"`` / ``"second"`` / ``""`` for each value, lower being better.

    Ties share a mark (two equal best values are both bold, the next one is second); ``None``
    and NaN take no mark.
    """
    finite = sorted({v for v in values if v is not None and math.isfinite(v)})
    best = finite[0] if finite else None
    second = finite[1] if len(finite) > 1 else None
    marks = []
    for v in values:
        if v is not None and v == best:
            marks.append("best")
        elif v is not None and v == second:
            marks.append("second")
        else:
            marks.append("")
    return marks


def markdown_table(
    header: Sequence[str], rows: Sequence[Sequence[Cell | str]], *, left: int = 1
) -> str:
    """A GitHub Markdown table; the first ``left`` columns left-aligned, the others right."""
    lines = ["| " + " | ".join(header) + " |"]
    lines.append("|" + "|".join([":---"] * left + ["---:"] * (len(header) - left)) + "|")
    for row in rows:
        if len(row) != len(header):
            raise ValueError(f"row has {len(row)} entries, the header {len(header)}: {row}")
        texts = [c.render() if isinstance(c, Cell) else c for c in row]
        lines.append("| " + " | ".join(texts) + " |")
    return "\n".join(lines) + "\n"


def csv_table(header: Sequence[str], rows: Sequence[Sequence[Cell | str]]) -> str:
    """The same table as CSV (plain text, no marks)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([c.text if isinstance(c, Cell) else c for c in row])
    return buffer.getvalue()


def finite_mean(values: Sequence[float | None]) -> float:
    """The mean of the finite values; ``inf`` when there is none (ranks such an entry last)."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.fmean(finite) if finite else math.inf


def natural_key(text: str) -> tuple[tuple[str | float, ...], str]:
    """A sort key that orders the numbers inside titles by value: ``5 epochs`` before
    ``200 epochs``, ``data seed 2`` before ``data seed 10``, ``0.25 days`` before ``0.5 days``
    and ``5e+05 s`` before ``1e+06 s`` (as ``:g`` writes large numbers); text order puts each
    pair the other way round. A number is digits with an optional
    decimal part and an optional exponent (``e`` or ``E``, a sign, digits). Text and numbers
    alternate from a text piece on, so keys always compare; titles whose numbers are equal in
    value (``2``, ``02``, ``2.0``, ``2e0``) fall back to text order."""
    pieces = re.split(r"(\d+(?:\.\d+)?(?:[eE][+-]?\d+)?)", text)
    return tuple(float(p) if i % 2 else p for i, p in enumerate(pieces)), text
