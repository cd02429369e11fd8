"""The task-flow data set type, :class:`TaskFlowDataset`, and the checks it makes when built.

A task-flow data set is the paper's tensor ``X ∈ R^{λ×T×F}`` in its storage form: the number of
tasks published in each sector during each frame of a fixed length (30 s by default), plus
optional per-frame features and an optional sector adjacency matrix. It is validated when built
(float32 copies; shapes, NaN/inf, negative counts and adjacency weights are checked) and derives
the time features (time of day, day of week) from its start time.

Its file formats (NPZ, long CSV) live in :mod:`warehouse_env.flow.formats`, which also re-exports
this type.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["DEFAULT_START", "TaskFlowDataset"]

DEFAULT_START = np.datetime64("2026-01-05T00:00:00", "s")  # a Monday
_SECONDS_PER_DAY = 86_400
_EPOCH = _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc)


def _is_numeric(arr: np.ndarray) -> bool:
    return arr.dtype.kind in "biuf"


def _index_str(index: tuple[int, ...]) -> str:
    return "[" + ", ".join(str(int(i)) for i in index) + "]"


def _first_nonfinite(name: str, arr: np.ndarray, original: np.ndarray | None = None) -> str | None:
    """Message for the first NaN/inf entry of ``arr`` (C order), or None if all are finite."""
    bad = ~np.isfinite(arr)
    if not bad.any():
        return None
    flat = int(np.flatnonzero(bad)[0])
    index = np.unravel_index(flat, arr.shape)
    value = arr[index]
    if np.isnan(value):
        what = "is NaN"
    elif original is not None and np.isfinite(original[index]):
        what = f"= {original[index].item()!r} overflows float32"
    else:
        what = "is inf" if value > 0 else "is -inf"
    return f"{name}{_index_str(tuple(int(i) for i in index))} {what}"


def _as_float32(name: str, value: Any) -> np.ndarray:
    """Convert a numeric array-like to a fresh float32 array, rejecting non-numeric dtypes."""
    arr = np.asarray(value)
    if not _is_numeric(arr):
        raise ValueError(f"{name} has non-numeric dtype {arr.dtype}; expected a numeric array")
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.array(arr, dtype=np.float32, copy=True)
    msg = _first_nonfinite(name, out, arr)
    if msg is not None:
        raise ValueError(msg)
    return out


def _to_datetime64_s(value: Any, what: str = "start_time") -> np.datetime64:
    """ISO string, datetime, datetime64 or epoch seconds -> datetime64[s] (whole seconds only)."""
    if isinstance(value, np.datetime64):
        if np.isnat(value):
            raise ValueError(f"{what} is NaT")
        as_s = value.astype("datetime64[s]")
        if as_s.astype(value.dtype) != value:
            raise ValueError(f"{what} {value} has a sub-second part; resolution is 1 s")
        return as_s
    if isinstance(value, _dt.datetime):
        if value.tzinfo is not None:
            value = value.astimezone(_dt.timezone.utc).replace(tzinfo=None)
        return _to_datetime64_s(np.datetime64(value), what)
    if isinstance(value, str):
        try:
            micros = _parse_iso_us(value)
        except ValueError:
            raise ValueError(f"{what} {value!r} is not an ISO 8601 date-time") from None
        return _to_datetime64_s(np.datetime64(micros, "us"), what)
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        if not np.isfinite(value):
            raise ValueError(f"{what} {value!r} is not finite")
        micros = round(float(value) * 1_000_000)
        return _to_datetime64_s(np.datetime64(micros, "us"), what)
    raise ValueError(
        f"{what} must be an ISO 8601 string, a datetime, a numpy datetime64 or seconds since "
        f"the Unix epoch; got {type(value).__name__}"
    )


def _parse_iso_us(text: str) -> int:
    """Parse an ISO 8601 date-time to integer microseconds since the Unix epoch (UTC)."""
    text = text.strip()
    if not text or not text[0].isdigit():
        raise ValueError(text)
    if text.endswith(("Z", "z")):
        text = text[:-1] + "+00:00"
    parsed = _dt.datetime.fromisoformat(text)
    if parsed.tzinfo is None:
        parsed = parsed.replace(tzinfo=_dt.timezone.utc)
    return (parsed - _EPOCH) // _dt.timedelta(microseconds=1)


def _parse_timestamp_us(text: str) -> int:
    """ISO 8601 or epoch seconds -> integer microseconds since the epoch; ValueError if neither."""
    stripped = text.strip()
    try:
        seconds = float(stripped)
    except ValueError:
        return _parse_iso_us(stripped)
    if not np.isfinite(seconds):
        raise ValueError(text)
    return round(seconds * 1_000_000)


def _stamp_text(micros: int | np.integer) -> str:
    """ISO 8601 text of a time given in microseconds since the epoch (for messages)."""
    micros = int(micros)
    if micros % 1_000_000 == 0:
        return str(np.datetime64(micros // 1_000_000, "s"))
    return str(np.datetime64(micros, "us"))


@dataclass(frozen=True, eq=False)
class TaskFlowDataset:
    """Tasks published per frame and sector, with optional features and sector adjacency.

    The storage form of the paper's ``X ∈ R^{λ×T×F}``: frames of ``interval_s`` seconds starting
    at ``start_time``. Validated when built: arrays are copied and converted to float32, and
    shapes, NaN/inf, negative counts and negative adjacency weights are checked, so code
    downstream can trust it.

    Attributes:
        name: Human-readable name (a profile name such as ``"synthetic-tg"`` or a file stem).
        counts: Tasks published per frame, ``>= 0`` and finite. # (num_frames, num_sectors)
        interval_s: Frame length in seconds, ``> 0``.
        start_time: Time of frame 0 (UTC, 1 s resolution); strings and datetimes are converted.
        adjacency: Optional sector adjacency, finite and ``>= 0``.
            # (num_sectors, num_sectors)
        extra_features: Optional further per-frame sector features, finite.
            # (num_frames, num_sectors, F_extra)
        source: The generator realisation behind a synthetic data set
            (:class:`warehouse_env.flow.waves.FlowSource`), or None. Privileged: only reference
            forecasters such as ``flow-oracle`` read it; files never store it, and slices keep it
            aligned with their frames.
    """

    name: str
    counts: np.ndarray  # (num_frames, num_sectors) float32
    interval_s: float = 30.0
    start_time: np.datetime64 = DEFAULT_START
    adjacency: np.ndarray | None = None  # (num_sectors, num_sectors) float32
    extra_features: np.ndarray | None = None  # (num_frames, num_sectors, F_extra) float32
    source: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ValueError(f"name must be a str, got {type(self.name).__name__}")
        counts = _as_float32("counts", self.counts)
        if counts.ndim != 2:
            raise ValueError(f"counts has shape {counts.shape}; expected (num_frames, num_sectors)")
        if counts.shape[1] < 1:
            raise ValueError(f"counts has shape {counts.shape}; expected at least one sector")
        negative = counts < 0
        if negative.any():
            t, n = np.unravel_index(int(np.flatnonzero(negative)[0]), counts.shape)
            raise ValueError(f"counts[{t}, {n}] is negative ({float(counts[t, n])!r})")
        object.__setattr__(self, "counts", counts)
        num_frames, num_sectors = counts.shape

        interval = self.interval_s
        if isinstance(interval, bool) or not isinstance(interval, (int, float, np.number)):
            raise ValueError(f"interval_s must be a number, got {interval!r}")
        if not (np.isfinite(interval) and interval > 0):
            raise ValueError(f"interval_s must be a positive finite number, got {interval!r}")
        object.__setattr__(self, "interval_s", float(interval))
        object.__setattr__(self, "start_time", _to_datetime64_s(self.start_time))

        if self.adjacency is not None:
            adjacency = _as_float32("adjacency", self.adjacency)
            if adjacency.shape != (num_sectors, num_sectors):
                raise ValueError(
                    f"adjacency has shape {adjacency.shape}; expected "
                    f"({num_sectors}, {num_sectors}) for {num_sectors} sectors"
                )
            negative = adjacency < 0
            if negative.any():
                i, j = np.unravel_index(int(np.flatnonzero(negative)[0]), adjacency.shape)
                raise ValueError(
                    f"adjacency[{i}, {j}] is negative ({float(adjacency[i, j])!r}); sector "
                    "adjacency weights must be >= 0"
                )
            object.__setattr__(self, "adjacency", adjacency)
        if self.extra_features is not None:
            extra = _as_float32("extra_features", self.extra_features)
            if extra.ndim != 3 or extra.shape[:2] != (num_frames, num_sectors):
                raise ValueError(
                    f"extra_features has shape {extra.shape}; expected "
                    f"({num_frames}, {num_sectors}, F_extra) for {num_frames} frames and "
                    f"{num_sectors} sectors"
                )
            object.__setattr__(self, "extra_features", extra)

    @property
    def num_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.counts.shape[0])

    @property
    def num_sectors(self) -> int:
        """Number of sectors ``N`` (the paper's λ)."""
        return int(self.counts.shape[1])

    @property
    def num_extra_features(self) -> int:
        """Number of extra features (0 without ``extra_features``)."""
        return 0 if self.extra_features is None else int(self.extra_features.shape[2])

    def _frame_seconds(self) -> np.ndarray:
        """Seconds since the Unix epoch of each frame's start. # (num_frames,) float64"""
        start = float(self.start_time.astype(np.int64))
        return start + np.arange(self.num_frames, dtype=np.float64) * self.interval_s

    def frame_times(self) -> np.ndarray:
        """Start time of every frame, rounded to whole seconds.

        Returns:
            ``(num_frames,)`` datetime64[s].
        """
        offsets = np.round(np.arange(self.num_frames, dtype=np.float64) * self.interval_s)
        return self.start_time + offsets.astype(np.int64).astype("timedelta64[s]")

    def time_of_day(self) -> np.ndarray:
        """Fraction of the (UTC) day elapsed at each frame's start.

        Returns:
            ``(num_frames,)`` float32 in ``[0, 1)``; 0 at midnight.
        """
        seconds = np.mod(self._frame_seconds(), _SECONDS_PER_DAY)
        tod = (seconds / _SECONDS_PER_DAY).astype(np.float32)
        # float32 rounding could turn 0.99999999 into 1.0; keep the documented half-open range.
        return np.minimum(tod, np.nextafter(np.float32(1.0), np.float32(0.0)))

    def day_of_week(self) -> np.ndarray:
        """Day of the week of each frame's start, Monday = 0 ... Sunday = 6.

        Returns:
            ``(num_frames,)`` int64.
        """
        days = np.floor(self._frame_seconds() / _SECONDS_PER_DAY).astype(np.int64)
        return np.mod(days + 3, 7)  # 1970-01-01 was a Thursday (3)

    def tensor(self, time_features: bool = True) -> np.ndarray:
        """The paper's input tensor ``X``.

        Args:
            time_features: Append time of day in ``[0, 1)`` and day of week / 7 as the last two
                features.

        Returns:
            ``(num_sectors, num_frames, F)`` float32 with feature 0 = counts, then the extra
            features in order, then (if ``time_features``) time of day and day of week / 7, the
            time features being equal across sectors.
        """
        T, N = self.counts.shape
        parts = [self.counts[:, :, None]]
        if self.extra_features is not None:
            parts.append(self.extra_features)
        if time_features:
            tod = np.broadcast_to(self.time_of_day()[:, None, None], (T, N, 1))
            dow = (self.day_of_week().astype(np.float32) / np.float32(7.0))[:, None, None]
            parts.extend([tod, np.broadcast_to(dow, (T, N, 1))])
        stacked = np.concatenate(parts, axis=2).astype(np.float32, copy=False)
        return np.ascontiguousarray(stacked.transpose(1, 0, 2))

    def extended(self, counts: np.ndarray) -> TaskFlowDataset:
        """This data set followed by more frames of counts (e.g. an episode's frames so far).

        Raises:
            ValueError: When ``counts`` has another sector count, or the data set has extra
                features (their continuation is unknown).
        """
        counts = np.asarray(counts, dtype=np.float32)
        if counts.ndim != 2 or counts.shape[1] != self.num_sectors:
            raise ValueError(
                f"cannot extend {self.name!r} ({self.num_sectors} sectors) with counts of shape "
                f"{counts.shape}"
            )
        if self.extra_features is not None:
            raise ValueError(f"cannot extend {self.name!r}: it has extra features")
        return TaskFlowDataset(
            name=self.name,
            counts=np.concatenate([self.counts, counts], axis=0),
            interval_s=self.interval_s,
            start_time=self.start_time,
            adjacency=self.adjacency,
        )

    def slice_frames(self, start: int, stop: int) -> TaskFlowDataset:
        """Frames ``start .. stop-1`` as a new data set with its start time moved accordingly.

        Args:
            start: First frame kept, ``0 <= start <= stop``.
            stop: One past the last frame kept, ``<= num_frames``.

        Returns:
            A new data set (copies of the arrays; adjacency shared by value).

        Raises:
            ValueError: The range is out of bounds, or the new start is not a whole second.
        """
        if not (0 <= start <= stop <= self.num_frames):
            raise ValueError(
                f"slice [{start}, {stop}) is out of range for {self.num_frames} frames"
            )
        offset = start * self.interval_s
        if offset != round(offset):
            raise ValueError(
                f"slice start {start} lies {offset} s after start_time, not a whole second; "
                "start_time has 1 s resolution"
            )
        extra = None if self.extra_features is None else self.extra_features[start:stop]
        return TaskFlowDataset(
            name=self.name,
            counts=self.counts[start:stop],
            interval_s=self.interval_s,
            start_time=self.start_time + np.timedelta64(round(offset), "s"),
            adjacency=self.adjacency,
            extra_features=extra,
            source=None if self.source is None else self.source.shifted(start),
        )
