"""``warehouse-bench replay A.rec [B.rec ...] --out replay.html``: recordings played in a page.

The page is one self-contained HTML file (its script, style and data inline; it loads nothing
from the network and opens from disk): one panel per recording on a shared clock, with play,
pause, speed, a time scrubber, keyboard steps (space plays or pauses, the arrows step one
decision, with shift sixty) and charts of open tasks, rolling mean pickup time and robot-time
shares under the panels. Clicking a robot shows its state, target and recent legs. See
:mod:`benchmarks.replay.page` for what is drawn and the ``window.replay`` API.

Recordings played side by side must be of the same map (they share its drawing and the time
axis); of different scenarios (seed, tasks) they still play, with a warning.
"""

from __future__ import annotations

import argparse
import base64
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.replay.page import TEMPLATE
from warehouse_env.recording.episode import Recording, load_recording

MAP_ARRAYS = ("node_xy", "node_role", "node_sector")
PANEL_ARRAYS = (
    "robot_start",
    "step_s",
    "robot_state",
    "robot_target",
    "robot_task",
    "open_tasks",
    "sector_open",
    "rolling_mpt_min",
    "state_share",
    "task_publish_s",
    "task_pickup_node",
    "task_pickup_s",
    "leg_robot",
    "leg_kind",
    "leg_start_s",
    "leg_end_s",
    "leg_move_s",
    "leg_distance_m",
    "leg_misled",
    "leg_goal",
    "leg_path_ptr",
    "leg_path_node",
    "leg_path_m",
)
OPTIONAL_ARRAYS = ("forecast_step", "forecast_sum", "tick_nodes", "tick_blocked")
TAGS = {"float64": "f8", "float32": "f4", "int32": "i4", "int16": "i2", "int8": "i1", "uint8": "u1"}


def _encode(array: np.ndarray) -> dict[str, str]:
    """An array as base64 little-endian bytes with a type tag the page decodes (ints narrowed to
    the smallest of int8/16/32 that holds them, booleans as uint8)."""
    a = np.asarray(array)
    if a.dtype == bool:
        a = a.astype(np.uint8)
    elif a.dtype.kind in "iu":
        lo, hi = (int(a.min()), int(a.max())) if a.size else (0, 0)
        for dtype in (np.int8, np.int16, np.int32):
            info = np.iinfo(dtype)
            if info.min <= lo and hi <= info.max:
                a = a.astype(dtype)
                break
        else:
            raise ValueError(f"an integer array of the recording exceeds 32 bits ({lo}..{hi})")
    elif a.dtype.kind == "f" and a.dtype.itemsize not in (4, 8):
        a = a.astype(np.float32)
    tag = TAGS[a.dtype.name]
    data = np.ascontiguousarray(a.astype(a.dtype.newbyteorder("<"), copy=False)).tobytes()
    return {"dtype": tag, "b64": base64.b64encode(data).decode("ascii")}


def _plain(value: Any) -> Any:
    """``value`` with NaN and infinities as None (JSON.parse rejects them) and numpy scalars
    as Python ones."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _check_same_map(recordings: Sequence[Recording], names: Sequence[str]) -> None:
    first = recordings[0]
    for rec, name in zip(recordings[1:], names[1:], strict=True):
        same = rec["node_xy"].shape == first["node_xy"].shape and np.array_equal(
            rec["node_xy"], first["node_xy"]
        )
        if not same:
            raise ValueError(
                f"{name} is of map {rec.meta.get('map')!r} ({rec['node_xy'].shape[0]} nodes), "
                f"{names[0]} of map {first.meta.get('map')!r} ({first['node_xy'].shape[0]} "
                "nodes): recordings played side by side must share their map"
            )
        keys = ("seed", "num_tasks", "num_robots")
        if any(rec.meta.get(k) != first.meta.get(k) for k in keys):
            print(
                f"warehouse-bench replay: warning: {name} and {names[0]} differ in "
                + ", ".join(f"{k} ({rec.meta.get(k)} vs {first.meta.get(k)})" for k in keys)
                + "; they are not the same scenario",
                file=sys.stderr,
            )


def build_replay_page(
    recordings: Sequence[Recording | str | Path],
    out: str | Path,
    labels: Sequence[str] | None = None,
) -> Path:
    """Writes the replay page of ``recordings`` (objects or files) to ``out``.

    Args:
        recordings: One or more recordings of the same map.
        out: The HTML file to write (its folder is created).
        labels: A panel title per recording (default: the recorded policy label, or the file).

    Raises:
        ValueError: No recording, a label count that does not match, recordings of different
            maps, or an unreadable recording file (named).
    """
    if not recordings:
        raise ValueError("replay needs at least one recording")
    if labels is not None and len(labels) != len(recordings):
        raise ValueError(f"{len(labels)} labels for {len(recordings)} recordings")
    loaded, names = [], []
    for item in recordings:
        loaded.append(item if isinstance(item, Recording) else load_recording(item))
        names.append(str(item) if not isinstance(item, Recording) else "a recording")
    _check_same_map(loaded, names)
    panels = []
    for i, rec in enumerate(loaded):
        meta = dict(rec.meta)
        if labels is not None:
            meta["label"] = labels[i]
        else:
            meta.setdefault("label", meta.get("policy_label") or meta.get("policy") or names[i])
        arrays = {k: _encode(rec[k]) for k in PANEL_ARRAYS}
        arrays.update({k: _encode(rec[k]) for k in OPTIONAL_ARRAYS if k in rec.arrays})
        panels.append({"meta": _plain(meta), "arrays": arrays})
    payload = {
        "num_sectors": int(loaded[0].meta["num_sectors"]),
        "map": {k: _encode(loaded[0][k]) for k in MAP_ARRAYS},
        "recordings": panels,
    }
    text = json.dumps(payload, allow_nan=False, separators=(",", ":")).replace("</", "<\\/")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(TEMPLATE.replace("__REPLAY_DATA__", text), encoding="utf-8")
    return out


def cmd_replay(args: argparse.Namespace) -> int:
    path = build_replay_page(args.recordings, args.out, labels=args.label)
    size = path.stat().st_size / 1e6
    print(
        f"wrote {path} ({size:.1f} MB, {len(args.recordings)} recording(s)); open it in a browser"
    )
    return 0


def add_replay_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Adds the ``replay`` subcommand to ``warehouse-bench``'s subparsers."""
    parser = subparsers.add_parser(
        "replay",
        help="write an HTML page that plays recorded episodes side by side",
        description=(
            "Reads episode recordings (written by 'simulate --record FILE') and writes one "
            "self-contained HTML page (no network needed; open it from disk) that plays them "
            "side by side on a shared clock: robots by state with their targets, open tasks, "
            "sectors shaded by open tasks or forecast, pre-positioning outcomes, and charts of "
            "open tasks, rolling MPT and robot-time shares. Keys: space play/pause, arrows step "
            "(shift: 60 steps); click a robot for its history."
        ),
    )
    parser.add_argument("recordings", nargs="+", metavar="FILE.rec", help="recordings to play")
    parser.add_argument("--out", default="replay.html", metavar="FILE.html", help="page to write")
    parser.add_argument(
        "--label",
        action="append",
        metavar="NAME",
        help="panel title, once per recording in order (default: the recorded policy)",
    )
    parser.set_defaults(func=cmd_replay)
    return parser
