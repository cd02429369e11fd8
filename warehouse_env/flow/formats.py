"""Sector-level task-flow data sets: their file formats and the loader of any source.

A task-flow data set is the paper's tensor ``X ∈ R^{λ×T×F}`` in its storage form: the number of
tasks published in each sector during each frame of a fixed length (30 s by default), plus
optional per-frame features and an optional sector adjacency matrix. :class:`TaskFlowDataset`
(defined in :mod:`warehouse_env.flow.dataset`, re-exported here) holds it, checked when built, and
derives the time features (time of day, day of week) from its start time.

Two documented external formats load into it. Both loaders take ``interval_s``, the frame length
in seconds (the CLI's ``--interval-s``), to state it rather than leave it to the file.

**NPZ** (``save_npz`` / ``load_npz``), a NumPy ``.npz`` archive (a zip) read with
``allow_pickle=False``:

* ``counts``: ``[T, N]`` tasks per frame and sector, or ``[T, N, F]`` where feature 0 is the
  counts and features ``1..F-1`` become ``extra_features``. Numeric, finite; counts ``>= 0``.
* ``adjacency`` (optional): ``[N, N]`` numeric, finite, ``>= 0``.
* ``interval_s``: frame length in seconds, a positive scalar. A file without it needs
  ``interval_s`` given to ``load_npz`` (there is no default); a file with it and a different
  ``interval_s`` given is an error naming both.
* ``start_time`` (optional, default ``2026-01-05T00:00:00``): time of frame 0, an ISO 8601 string
  or a number of seconds since the Unix epoch (UTC). Resolution is one second.
* ``name`` (optional): the data set's name; otherwise the file's stem.

A file that is not a zip archive (a text file named ``x.npz``, say) is refused as such, showing
how it begins.

**Long CSV** (``save_csv`` / ``load_csv``) with the header ``timestamp,sector,count``:

* ``timestamp``: ISO 8601 (``2026-01-05T00:00:30``; a ``Z`` or ``+hh:mm`` offset is converted to
  UTC, a naive time is taken as UTC) or seconds since the Unix epoch;
* ``sector``: integer index ``0..N-1``; ``count``: finite number ``>= 0``.

Missing ``(timestamp, sector)`` pairs mean 0. Every timestamp must lie on the grid
``start + k * interval_s`` where ``start`` is the earliest timestamp; a row off it is an error
naming the file, its line (1-based, the header is line 1) and its timestamp. ``interval_s`` is
the one given; else it is inferred as the smallest gap between distinct timestamps, which must
also be the most common gap (the smallest on a tie): hourly data with one ``10:30`` row is an
error naming that row and asking for ``--interval-s``, not 30-minute data. ``N`` is
``max(sector) + 1`` unless ``num_sectors`` is given. ``save_csv`` writes every sector of the
first and the last frame (so ``T`` and ``N`` survive), a row of sector 0 in each frame without a
task (so the interval survives) and only the non-zero rows otherwise. Counts are written in the
shortest form that reads back to the same float32, so a save/load round trip is bit-for-bit.

Errors say what is wrong and where: the file, the key or the line number, and the index of the
first bad value.
"""

from __future__ import annotations

import csv
import math
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any, Literal

import numpy as np

from warehouse_env.flow.dataset import (
    DEFAULT_START,
    TaskFlowDataset,
    _first_nonfinite,
    _is_numeric,
    _parse_timestamp_us,
    _stamp_text,
    _to_datetime64_s,
)

__all__ = [
    "DEFAULT_START",
    "TaskFlowDataset",
    "load",
    "load_csv",
    "load_npz",
    "save_csv",
    "save_npz",
]

_CSV_HEADER = ("timestamp", "sector", "count")

PathLike = str | os.PathLike[str]


# --------------------------------------------------------------------------------------- NPZ


def save_npz(dataset: TaskFlowDataset, path: PathLike) -> None:
    """Write ``dataset`` in the documented NPZ format (compressed) at exactly ``path``.

    ``counts`` is ``[T, N]``, or ``[T, N, 1 + F_extra]`` when the data set has extra features.
    """
    counts = dataset.counts
    if dataset.extra_features is not None:
        counts = np.concatenate([counts[:, :, None], dataset.extra_features], axis=2)
    arrays: dict[str, np.ndarray] = {
        "counts": counts,
        "interval_s": np.array(dataset.interval_s, dtype=np.float64),
        "start_time": np.array(str(dataset.start_time)),
        "name": np.array(dataset.name),
    }
    if dataset.adjacency is not None:
        arrays["adjacency"] = dataset.adjacency
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]


def _npz_scalar(path: PathLike, key: str, value: np.ndarray) -> Any:
    if value.ndim != 0 and value.size != 1:
        raise ValueError(f"{path}: '{key}' has shape {value.shape}; expected a scalar")
    return value.reshape(()).item()


def _check_interval_arg(interval_s: Any) -> float | None:
    """``interval_s`` as given to a loader: None or a positive finite number (as a float)."""
    if interval_s is None:
        return None
    if isinstance(interval_s, bool) or not isinstance(interval_s, (int, float, np.number)):
        raise ValueError(f"interval_s must be a positive finite number, got {interval_s!r}")
    if not (np.isfinite(interval_s) and interval_s > 0):
        raise ValueError(f"interval_s must be a positive finite number, got {interval_s!r}")
    return float(interval_s)


def _preview(head: bytes) -> str:
    """The first line of a file's first bytes, for a message (text if it decodes, else bytes)."""
    first = head.splitlines()[0] if head.strip() else head
    try:
        text = first.decode("utf-8")
    except UnicodeDecodeError:
        return repr(first[:24])
    return repr(text[:40] + ("..." if len(text) > 40 else ""))


def _check_npz_magic(path: PathLike) -> None:
    """Refuse, with a clear message, a file that is not a zip archive (what ``.npz`` files are)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(256)
    except OSError as err:
        raise ValueError(f"{path}: cannot read the file ({err})") from err
    if head.startswith(b"\x93NUMPY"):
        raise ValueError(f"{path}: is a .npy array, not an .npz archive")
    if not head.startswith(b"PK"):  # a zip: local header PK\x03\x04, or PK\x05\x06 when empty
        what = "is empty" if not head else f"begins with {_preview(head)}"
        raise ValueError(
            f"{path}: not an .npz archive (a NumPy zip); the file {what}. Write one with "
            "numpy.savez(path, counts=..., interval_s=...) or warehouse-bench taskflow; a long "
            "CSV (timestamp,sector,count) needs the .csv suffix"
        )


def load_npz(
    path: PathLike, name: str | None = None, interval_s: float | None = None
) -> TaskFlowDataset:
    """Read a data set in the documented NPZ format.

    Args:
        path: The ``.npz`` file.
        name: Name of the data set; defaults to the stored ``name`` key, else the file's stem.
        interval_s: Frame length in seconds (the CLI's ``--interval-s``). Required when the file
            has no ``interval_s`` key; when it has one, the two must agree.

    Returns:
        The validated data set.

    Raises:
        ValueError: The file is missing, not an ``.npz`` archive or corrupt, a key is missing
            or malformed, the frame length is unknown (no ``interval_s`` key and none given) or
            disagrees with the one given; the message names the file and the key (and the
            first bad index).
    """
    given = _check_interval_arg(interval_s)
    _check_npz_magic(path)
    try:
        loaded = np.load(path, allow_pickle=False)
    except ValueError as err:  # not an npz/npy: numpy refuses to unpickle it
        raise ValueError(f"{path}: cannot read as an .npz archive ({err})") from err
    except (zipfile.BadZipFile, OSError, EOFError) as err:
        raise ValueError(f"{path}: cannot read as an .npz archive ({err})") from err
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: is a .npy array, not an .npz archive")
    with loaded as archive:
        keys = set(archive.files)
        if "counts" not in keys:
            raise ValueError(f"{path}: key 'counts' is missing (keys present: {sorted(keys)})")
        data: dict[str, np.ndarray] = {}
        for key in sorted(keys):
            try:
                data[key] = archive[key]
            except (ValueError, zipfile.BadZipFile, OSError, EOFError, zlib.error) as err:
                raise ValueError(f"{path}: key '{key}' cannot be read ({err})") from err

    raw = data["counts"]
    if not _is_numeric(raw):
        raise ValueError(f"{path}: 'counts' has non-numeric dtype {raw.dtype}")
    if raw.ndim not in (2, 3):
        raise ValueError(
            f"{path}: 'counts' has {raw.ndim} dimension(s) (shape {raw.shape}); "
            "expected [T, N] or [T, N, F]"
        )
    msg = _first_nonfinite("counts", raw.astype(np.float64, copy=False))
    if msg is not None:
        raise ValueError(f"{path}: {msg}")
    counts = raw if raw.ndim == 2 else raw[:, :, 0]
    extra = raw[:, :, 1:] if raw.ndim == 3 and raw.shape[2] > 1 else None
    if (counts < 0).any():
        flat = int(np.flatnonzero(counts < 0)[0])
        idx = np.unravel_index(flat, counts.shape)
        where = f"counts[{idx[0]}, {idx[1]}" + (", 0]" if raw.ndim == 3 else "]")
        raise ValueError(f"{path}: {where} is negative ({counts[idx].item()!r})")

    kwargs: dict[str, Any] = {}
    if "interval_s" in data:
        interval = _npz_scalar(path, "interval_s", data["interval_s"])
        if isinstance(interval, bool) or not isinstance(interval, (int, float)):
            raise ValueError(f"{path}: 'interval_s' must be a number, got {interval!r}")
        if not (np.isfinite(interval) and interval > 0):
            raise ValueError(f"{path}: 'interval_s' must be positive and finite, got {interval!r}")
        kwargs["interval_s"] = float(interval)
    if "start_time" in data:
        start = _npz_scalar(path, "start_time", data["start_time"])
        try:
            kwargs["start_time"] = _to_datetime64_s(start, "'start_time'")
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
    if "adjacency" in data:
        kwargs["adjacency"] = data["adjacency"]
    if name is None:
        name = str(_npz_scalar(path, "name", data["name"])) if "name" in data else Path(path).stem
    stored = kwargs.get("interval_s")
    if stored is None and given is not None:
        kwargs["interval_s"] = given
    try:
        dataset = TaskFlowDataset(name=name, counts=counts, extra_features=extra, **kwargs)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    if stored is None and given is None:
        raise ValueError(
            f"{path}: no 'interval_s' key, so the frame length is unknown; pass it "
            "(--interval-s SECONDS, or interval_s=SECONDS) or store it in the file"
        )
    if stored is not None and given is not None and not math.isclose(stored, given):
        raise ValueError(
            f"{path}: the file's 'interval_s' is {stored:g} s but {given:g} s was given "
            "(--interval-s / interval_s); they must agree"
        )
    return dataset


# --------------------------------------------------------------------------------------- CSV


def _format_count(value: np.float32) -> str:
    return np.format_float_positional(value, unique=True, trim="-")


def save_csv(dataset: TaskFlowDataset, path: PathLike) -> None:
    """Write ``dataset`` as a long CSV ``timestamp,sector,count`` (see the module docstring).

    Only counts round-trip: adjacency and extra features are not part of the CSV format.
    Timestamps are ISO 8601 with whole seconds, or milliseconds when the interval needs them.
    """
    T = dataset.num_frames
    if T == 0:
        raise ValueError("cannot save an empty data set (0 frames) as CSV")
    whole = float(dataset.interval_s).is_integer()
    unit: Literal["s", "ms"] = "s" if whole else "ms"
    scale = 1 if whole else 1000
    offsets = np.round(np.arange(T, dtype=np.float64) * dataset.interval_s * scale)
    times = dataset.start_time.astype(f"datetime64[{unit}]") + offsets.astype(np.int64).astype(
        f"timedelta64[{unit}]"
    )
    stamps = np.datetime_as_string(times, unit=unit)

    keep = dataset.counts != 0
    keep[0, :] = True
    keep[-1, :] = True
    keep[~keep.any(axis=1), 0] = True  # a row in every frame: load_csv infers the interval
    frames, sectors = np.nonzero(keep)
    values = dataset.counts[frames, sectors]
    if np.all(values == np.round(values)) and np.all(values < 2**24):
        texts = values.astype(np.int64).astype(str)
    else:
        texts = np.array([_format_count(v) for v in values])
    with open(path, "w", newline="", encoding="utf-8") as fh:
        fh.write(",".join(_CSV_HEADER) + "\n")
        fh.writelines(
            f"{stamps[f]},{s},{c}\n"
            for f, s, c in zip(frames.tolist(), sectors.tolist(), texts.tolist(), strict=True)
        )


def load_csv(
    path: PathLike,
    interval_s: float | None = None,
    num_sectors: int | None = None,
    name: str | None = None,
) -> TaskFlowDataset:
    """Read a long CSV ``timestamp,sector,count`` (see the module docstring for the format).

    Args:
        path: The CSV file.
        interval_s: Frame length in seconds; inferred as the smallest positive gap between
            distinct timestamps when None (needs at least two distinct timestamps).
        num_sectors: Number of sectors ``N``; ``max(sector) + 1`` when None.
        name: Name of the data set; defaults to the file's stem.

    Returns:
        The data set, frame 0 at the earliest timestamp, missing pairs filled with 0.

    Raises:
        ValueError: Naming the file and line: missing/wrong header, wrong column count,
            unparsable timestamp/sector/count, negative or non-finite count, off-grid timestamp,
            duplicate ``(timestamp, sector)`` rows, sector out of range, or an empty file.
    """
    interval_s = _check_interval_arg(interval_s)
    if num_sectors is not None and (isinstance(num_sectors, bool) or num_sectors < 1):
        raise ValueError(f"num_sectors must be a positive integer, got {num_sectors!r}")
    stamp_cache: dict[str, int] = {}
    stamps: list[int] = []
    sectors: list[int] = []
    values: list[float] = []
    lines: list[int] = []
    try:
        fh = open(path, newline="", encoding="utf-8-sig")  # noqa: SIM115 - closed by `with fh`
    except OSError as err:
        raise ValueError(f"{path}: cannot open ({err})") from err
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader, None)
            while header is not None and not header:
                header = next(reader, None)
            if header is None:
                raise ValueError(f"{path} is empty; expected the header '{','.join(_CSV_HEADER)}'")
            if tuple(h.strip().lower() for h in header) != _CSV_HEADER:
                raise ValueError(
                    f"{path} line {reader.line_num}: header is {','.join(header)!r}; "
                    f"expected '{','.join(_CSV_HEADER)}'"
                )
            for row in reader:
                if not row:
                    continue
                line = reader.line_num
                where = f"{path} line {line}"
                if len(row) != 3:
                    raise ValueError(
                        f"{where}: expected 3 columns (timestamp,sector,count), got {len(row)}"
                    )
                t_text, s_text, c_text = row
                stamp = stamp_cache.get(t_text)
                if stamp is None:
                    try:
                        stamp = _parse_timestamp_us(t_text)
                    except (ValueError, OverflowError):
                        raise ValueError(
                            f"{where}: timestamp {t_text!r} is neither ISO 8601 nor seconds "
                            "since the Unix epoch"
                        ) from None
                    stamp_cache[t_text] = stamp
                try:
                    sector = int(s_text)
                except ValueError:
                    raise ValueError(f"{where}: sector {s_text!r} is not an integer") from None
                if sector < 0:
                    raise ValueError(f"{where}: sector {sector} is negative")
                if num_sectors is not None and sector >= num_sectors:
                    raise ValueError(
                        f"{where}: sector {sector} is out of range for num_sectors={num_sectors}"
                    )
                try:
                    count = float(c_text)
                except ValueError:
                    raise ValueError(f"{where}: count {c_text!r} is not a number") from None
                if not np.isfinite(count):
                    raise ValueError(f"{where}: count {c_text!r} is not finite")
                if count < 0:
                    raise ValueError(f"{where}: count {c_text!r} is negative")
                stamps.append(stamp)
                sectors.append(sector)
                values.append(count)
                lines.append(line)
        except csv.Error as err:
            raise ValueError(f"{path} line {reader.line_num}: malformed CSV ({err})") from err
        except UnicodeDecodeError as err:
            raise ValueError(f"{path}: not UTF-8 text ({err})") from err
    if not stamps:
        raise ValueError(f"{path} has a header but no data rows")

    ts = np.array(stamps, dtype=np.int64)  # microseconds since the epoch
    sec = np.array(sectors, dtype=np.int64)
    line_no = np.array(lines, dtype=np.int64)
    t0 = int(ts.min())
    if interval_s is None:
        step_us = _infer_step_us(path, ts, line_no)
        interval_s = step_us / 1_000_000
        how = "inferred from the smallest gap between timestamps; pass --interval-s SECONDS"
        how += " (interval_s=) to state the frame length"
    else:
        step_us = round(interval_s * 1_000_000)
        if step_us <= 0:
            raise ValueError(f"interval_s {interval_s!r} is below the 1 µs resolution")
        how = "given as the frame length (--interval-s / interval_s)"
    off = (ts - t0) % step_us != 0
    if off.any():
        i = int(np.flatnonzero(off)[0])
        raise ValueError(
            f"{path} line {line_no[i]}: timestamp {_stamp_text(ts[i])} is not on the grid "
            f"{_stamp_text(t0)} + k * {interval_s} s ({how})"
        )
    frame = (ts - t0) // step_us
    N = int(sec.max()) + 1 if num_sectors is None else int(num_sectors)
    key = frame * N + sec
    order = np.argsort(key, kind="stable")
    dup = np.flatnonzero(key[order][1:] == key[order][:-1])
    if dup.size:
        second = order[dup + 1]
        i = int(second[np.argmin(line_no[second])])
        first = int(order[dup[np.argmin(line_no[second])]])
        raise ValueError(
            f"{path} line {line_no[i]}: duplicate row for (timestamp {_stamp_text(ts[i])}, "
            f"sector {sec[i]}), first given on line {line_no[first]}"
        )
    if t0 % 1_000_000:
        raise ValueError(
            f"{path}: the earliest timestamp {_stamp_text(t0)} has a sub-second part; "
            "start_time has 1 s resolution"
        )
    T = int(frame.max()) + 1
    counts = np.zeros((T, N), dtype=np.float32)
    counts[frame, sec] = np.array(values, dtype=np.float64)
    return TaskFlowDataset(
        name=Path(path).stem if name is None else name,
        counts=counts,
        interval_s=float(interval_s),
        start_time=np.datetime64(t0 // 1_000_000, "s"),
    )


def _infer_step_us(path: PathLike, ts: np.ndarray, line_no: np.ndarray) -> int:
    """The frame length in µs of a CSV without ``interval_s``: the smallest gap between distinct
    timestamps, provided it is also the most common gap (the smallest one on a tie).

    Raises:
        ValueError: A single distinct timestamp, or the most common gap is longer than the
            smallest (a few timestamps off the grid the others follow, e.g. one ``10:30`` row in
            hourly data, which would silently make 30-minute frames); the message names the
            first row off the common grid and asks for ``--interval-s``.
    """
    distinct = np.unique(ts)
    if distinct.size < 2:
        raise ValueError(
            f"{path}: a single distinct timestamp; cannot infer interval_s, pass it "
            "(--interval-s SECONDS)"
        )
    gaps, hits = np.unique(np.diff(distinct), return_counts=True)
    smallest, common = int(gaps[0]), int(gaps[np.argmax(hits)])
    if common != smallest:
        t0 = int(distinct[0])
        i = int(np.flatnonzero((ts - t0) % common != 0)[0])  # exists: a gap is below `common`
        raise ValueError(
            f"{path} line {line_no[i]}: timestamp {_stamp_text(ts[i])} is off the grid "
            f"{_stamp_text(t0)} + k * {common / 1e6:g} s that the most common gap between "
            f"timestamps gives (the smallest gap, {smallest / 1e6:g} s, would make frames that "
            "short); pass --interval-s SECONDS (interval_s=) to state the frame length"
        )
    return smallest


# ------------------------------------------------------------------------------------ dispatch


def load(path_or_name: PathLike, **kw: Any) -> TaskFlowDataset:
    """Load a data set from a profile name or a file.

    Args:
        path_or_name: A synthetic profile name (``"synthetic-tg"``, ``"synthetic-ja"``,
            ``"synthetic-bb"``: generated by :func:`warehouse_env.flow.profiles.generate_dataset`),
            or a path ending in ``.npz`` or ``.csv``.
        **kw: Passed on to ``generate_dataset``, ``load_npz`` or ``load_csv``; ``interval_s``
            (the frame length) is also accepted for a profile, where it must equal the
            profile's own.

    Raises:
        ValueError: Anything else; the message lists the accepted forms.
    """
    from warehouse_env.flow import profiles as taskflow

    text = os.fspath(path_or_name)
    if text in taskflow.PROFILES:
        interval_s = _check_interval_arg(kw.pop("interval_s", None))
        frame_s = float(taskflow.profile(text).frame_s)
        if interval_s is not None and not math.isclose(interval_s, frame_s):
            raise ValueError(
                f"{text} has frames of {frame_s:g} s; --interval-s / interval_s={interval_s:g} "
                "disagrees (it states the frame length of a data set file)"
            )
        return taskflow.generate_dataset(text, **kw)
    suffix = Path(text).suffix.lower()
    if suffix == ".npz":
        return load_npz(text, **kw)
    if suffix == ".csv":
        return load_csv(text, **kw)
    raise ValueError(
        f"cannot load {text!r}: expected a profile name ({', '.join(sorted(taskflow.PROFILES))}), "
        "a path ending in .npz, or a path ending in .csv"
    )
