"""The results store: one JSON line per finished cell, appended the moment the cell finishes.

A *cell* is one unit of a sweep (one predictor on one data set, one policy on one scenario and
run, ...). Its **key** is the canonical JSON of its configuration, so a rerun of the same sweep
finds every finished cell and skips it: an interrupted sweep resumes and loses nothing.

Each line holds::

    {"key": ..., "table": ..., "kind": ..., "config": {...}, "metrics": {...},
     "seed": ..., "version": ..., "git_commit": ..., "finished_at": ..., "wall_s": ...}

Only the process that owns the store writes to it (worker processes return their rows), each row
with a single ``write`` of one line followed by ``flush`` and ``fsync``. A line cut short by a
kill (no trailing newline, or not valid JSON) is reported and ignored; the next append starts on
a fresh line, so the cut line never corrupts a good one.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import subprocess
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "ResultsStore",
    "cell_key",
    "find_stores",
    "git_commit",
    "json_safe",
    "package_version",
    "provenance",
]


def find_stores(path: Path) -> list[Path]:
    """The results stores at ``path``: the file itself, or every ``*.jsonl`` below a folder,
    sorted.

    Raises:
        FileNotFoundError: Nothing at ``path``.
    """
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise FileNotFoundError(
            f"no results at {path}: give a results .jsonl file or a folder holding some "
            "(`warehouse-bench tables --out DIR` writes DIR/results.jsonl)"
        )
    return sorted(path.rglob("*.jsonl"))


def cell_key(config: Mapping[str, Any]) -> str:
    """The canonical key of a cell: its configuration as sorted, compact JSON."""
    return json.dumps(dict(config), sort_keys=True, separators=(",", ":"))


def package_version() -> str:
    """The installed version of this package (``"unknown"`` when not installed)."""
    try:
        from importlib.metadata import version

        return version("warehouse-prescheduling")
    except Exception:  # an uninstalled checkout
        return "unknown"


def git_commit() -> str:
    """The commit of the checkout this package runs from (``"unknown"`` outside git)."""
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{out}+dirty" if dirty else out


def provenance() -> dict[str, str]:
    """Version, commit and interpreter: what every stored row records."""
    return {
        "version": package_version(),
        "git_commit": git_commit(),
        "python": sys.version.split()[0],
    }


def json_safe(value: Any) -> Any:
    """JSON-safe copy: numpy scalars become Python ones, NaN / inf ``None`` (strict JSON has
    neither)."""
    if hasattr(value, "item") and getattr(value, "shape", None) == ():
        value = value.item()  # a numpy scalar (or 0-d array) from a plug-in's metrics
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


@dataclass
class ResultsStore:
    """A JSON-lines file of finished cells (see the module docstring).

    Args:
        path: The ``.jsonl`` file; created (with its folder) on the first append.

    Attributes:
        skipped_lines: 1-based numbers of the lines found unreadable on the last :meth:`load`.
    """

    path: Path
    skipped_lines: list[int] = field(default_factory=list)
    _rows: dict[str, dict[str, Any]] | None = None
    _provenance: dict[str, str] | None = None

    def __post_init__(self) -> None:
        self.path = Path(self.path)

    def _read(self) -> dict[str, dict[str, Any]]:
        rows: dict[str, dict[str, Any]] = {}
        self.skipped_lines = []
        if not self.path.exists():
            return rows
        raw = self.path.read_bytes()
        lines = raw.split(b"\n")
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            # The last piece has no newline after it: written only in part by a killed run.
            complete = number < len(lines)
            try:
                row = json.loads(line) if complete else None
            except (json.JSONDecodeError, UnicodeDecodeError):
                row = None
            if not isinstance(row, dict) or "key" not in row or "metrics" not in row:
                self.skipped_lines.append(number)
                continue
            rows[row["key"]] = row
        return rows

    def load(self) -> dict[str, dict[str, Any]]:
        """Every readable row by key (a later row of the same key wins)."""
        self._rows = self._read()
        return dict(self._rows)

    def rows(self) -> list[dict[str, Any]]:
        """The readable rows in file order."""
        if self._rows is None:
            self.load()
        assert self._rows is not None
        return list(self._rows.values())

    def __contains__(self, key: object) -> bool:
        if self._rows is None:
            self.load()
        assert self._rows is not None
        return key in self._rows

    def __len__(self) -> int:
        return len(self.rows())

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return iter(self.rows())

    def get(self, key: str) -> dict[str, Any] | None:
        """The row of ``key``, or ``None``."""
        if self._rows is None:
            self.load()
        assert self._rows is not None
        return self._rows.get(key)

    def pin_provenance(self) -> dict[str, str]:
        """Records the provenance now, for every row this store object appends later.

        A sweep calls it when it starts: a cell that trains for an hour then records the commit
        its process started from, not a HEAD that moved under it. Without it the provenance is
        read at the first append.
        """
        self._provenance = provenance()
        return dict(self._provenance)

    def append(
        self,
        table: str,
        kind: str,
        config: Mapping[str, Any],
        metrics: Mapping[str, Any],
        *,
        wall_s: float = 0.0,
    ) -> dict[str, Any]:
        """Writes one finished cell at once (flushed and synced) and returns its row, with the
        provenance pinned by :meth:`pin_provenance` (or read now, on the first append)."""
        if self._rows is None:
            self.load()
        assert self._rows is not None
        if self._provenance is None:
            self._provenance = provenance()
        row = {
            "key": cell_key(config),
            "table": table,
            "kind": kind,
            "config": json_safe(dict(config)),
            "metrics": json_safe(dict(metrics)),
            "seed": config.get("seed"),
            **self._provenance,
            "finished_at": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            "wall_s": round(float(wall_s), 3),
        }
        line = json.dumps(row, sort_keys=True, allow_nan=False)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("ab") as handle:
            if handle.tell() > 0 and not self._ends_with_newline():
                handle.write(b"\n")  # close a line cut short by an interrupted run
            handle.write(line.encode() + b"\n")
            handle.flush()
            os.fsync(handle.fileno())
        self._rows[row["key"]] = row
        return row

    def _ends_with_newline(self) -> bool:
        with self.path.open("rb") as handle:
            handle.seek(-1, os.SEEK_END)
            return handle.read(1) == b"\n"
