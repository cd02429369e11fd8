"""The long CSV format of a task-flow data set: :func:`save_csv` and :func:`load_csv`.

A text file, one row per sector and frame, with the header ``timestamp,sector,count``:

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

Errors say what is wrong and where: the file and its line. The NPZ format is
:mod:`warehouse_env.flow.npz_format`; :mod:`warehouse_env.flow.formats` re-exports both with the
loader of any source.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Literal

import numpy as np

from warehouse_env.flow.dataset import TaskFlowDataset, _parse_timestamp_us, _stamp_text
from warehouse_env.flow.reader_args import PathLike, check_interval_arg

__all__ = ["load_csv", "save_csv"]

_CSV_HEADER = ("timestamp", "sector", "count")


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
    interval_s = check_interval_arg(interval_s)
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
