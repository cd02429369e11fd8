"""``warehouse-bench cache``: what the distance-table cache holds, and removing stale entries.

A competition map's table is large (``warehouse_large``: 1.9 GB) and is kept on disk so that the
next run loads it in about 2 s instead of building it in about a minute. Nothing removes entries
by itself: this command lists them with their size and last use, and removes those unused for a
number of days (``--unused-days``) or all of them (``--clear``). Load calibrations
(``scenarios/`` beside ``distances/``) are a few hundred bytes each and are left alone.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from warehouse_env.world.distance_cache import CacheEntry, cache_entries, remove_entries
from warehouse_env.world.distances import default_cache_dir


def add_cache_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Adds the ``cache`` subcommand to ``warehouse-bench``'s subparsers."""
    parser = subparsers.add_parser(
        "cache",
        help="list the distance-table cache, remove stale entries",
        description=(
            "Lists the cached distance tables (size, shape, last use; a table is marked used "
            "each time it is loaded) and, with --unused-days or --clear, removes entries. The "
            "folder is $WAREHOUSE_ENV_CACHE/distances, or ~/.cache/warehouse_env/distances."
        ),
    )
    parser.add_argument("--dir", type=Path, help="cache folder (default: the one runs use)")
    which = parser.add_mutually_exclusive_group()
    which.add_argument(
        "--unused-days",
        type=float,
        metavar="N",
        help="remove entries not loaded or written for N days (and partial writes over an "
        "hour old: younger ones may be a build in progress)",
    )
    which.add_argument("--clear", action="store_true", help="remove every entry")
    parser.add_argument(
        "--dry-run", action="store_true", help="say what would be removed, remove nothing"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=cmd_cache)
    return parser


PARTIAL_GRACE_DAYS = 1 / 24
"""A partial write younger than this (an hour) may be a build in progress: never removed."""


def stale_entries(
    entries: list[CacheEntry], unused_days: float | None, clear: bool, now_s: float
) -> list[CacheEntry]:
    """The entries to remove: all with ``clear``, else those unused for ``unused_days``; a
    partial write only once it is an hour old (another process may be writing it)."""
    if unused_days is not None and not unused_days >= 0:
        raise ValueError(f"--unused-days must be >= 0; got {unused_days}")
    if clear:
        least = 0.0
    elif unused_days is None:
        return []
    else:
        least = unused_days
    return [e for e in entries if e.age_days(now_s) >= max(least, PARTIAL_GRACE_DAYS * e.partial)]


def cmd_cache(args: argparse.Namespace) -> int:
    directory = args.dir if args.dir is not None else default_cache_dir()
    now_s = time.time()
    entries = cache_entries(directory)
    remove = stale_entries(entries, args.unused_days, args.clear, now_s)
    if args.dry_run:
        freed, failed = sum(e.size_bytes for e in remove), list[str]()
    else:
        freed, failed = remove_entries(remove)
    removed = {id(e) for e in remove}
    if args.json:
        rows = [
            {
                "files": [p.name for p in e.paths],
                "size_bytes": e.size_bytes,
                "days_unused": round(e.age_days(now_s), 2),
                "table": e.description,
                "removed": id(e) in removed and not args.dry_run,
                "would_remove": id(e) in removed and args.dry_run,
            }
            for e in entries
        ]
        summary = {"dir": str(directory), "entries": rows, "freed_bytes": freed, "failed": failed}
        print(json.dumps(summary, indent=1))
        return 1 if failed else 0
    total = sum(e.size_bytes for e in entries)
    print(f"{directory}: {_count(len(entries))}, {_size(total)}")
    for e in entries:
        mark = ""
        if id(e) in removed:
            mark = " (would remove)" if args.dry_run else " (removed)"
        print(
            f"  {e.paths[0].name:<44} {_size(e.size_bytes):>9}  "
            f"{e.age_days(now_s):>7.1f} days unused  {e.description}{mark}"
        )
    if remove:
        verb = "would free" if args.dry_run else "freed"
        print(f"{verb} {_size(freed)} ({_count(len(remove))})")
    for failure in failed:
        print(f"warehouse-bench cache: could not remove {failure}", file=sys.stderr)
    return 1 if failed else 0


def _count(n: int) -> str:
    return f"{n} entry" if n == 1 else f"{n} entries"


def _size(n_bytes: int) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.1f} {unit}"
    return f"{n_bytes} B"
