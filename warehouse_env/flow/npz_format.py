"""The NPZ format of a task-flow data set: :func:`save_npz` and :func:`load_npz`.

A NumPy ``.npz`` archive (a zip), read with ``allow_pickle=False``, holding:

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

Errors say what is wrong and where: the file, the key, and the index of the first bad value.
The long CSV format is :mod:`warehouse_env.flow.csv_format`; :mod:`warehouse_env.flow.formats`
re-exports both with the loader of any source.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from warehouse_env.flow.dataset import (
    TaskFlowDataset,
    _first_nonfinite,
    _is_numeric,
    _to_datetime64_s,
)
from warehouse_env.flow.reader_args import PathLike, check_interval_arg

__all__ = ["load_npz", "save_npz"]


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
    given = check_interval_arg(interval_s)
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
