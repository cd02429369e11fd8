"""The disk cache of distance tables: one ``.npy`` data file and one ``.json`` metadata file each.

An entry is keyed by the SHA-256 of the graph, the target list and (for compact tables) the
storage type; its metadata holds the key, the shape, the dtype and a CRC-32 of the data. A
missing, truncated, corrupted or stale entry is reported with a warning and rebuilt, never trusted.
Writes go through a temporary file and an atomic rename, so an interrupted build leaves no half
entry behind (a process killed while writing leaves a ``.tmp`` file, which
:func:`cache_entries` lists and :func:`remove_entries` deletes).

A table of a competition map is large (``warehouse_large``: 1.9 GB), so each load marks its
entry as used (the metadata file's modification time): :func:`cache_entries` lists entries with
their size and last use, and ``warehouse-bench cache --unused-days N`` removes the stale ones.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from warehouse_env.files import write_atomically
from warehouse_env.world.roadmap import Roadmap

TABLE_VERSION = 1


def cache_key(roadmap: Roadmap, targets: np.ndarray, dtype: str = "float32") -> str:
    """The key of a table of ``roadmap`` for ``targets`` stored as ``dtype``."""
    digest = hashlib.sha256(f"distance-table-v{TABLE_VERSION}".encode())
    digest.update(roadmap.graph_hash.encode())
    digest.update(np.ascontiguousarray(targets, dtype=np.int64).tobytes())
    if dtype != "float32":  # float32 keys are those of the first release: old entries stay valid
        digest.update(dtype.encode())
    return digest.hexdigest()


def cache_paths(directory: Path, key: str) -> tuple[Path, Path]:
    stem = f"dist-{key[:32]}"
    return directory / f"{stem}.npy", directory / f"{stem}.json"


def checksum(data: np.ndarray) -> int:
    """CRC-32 of the array's bytes, read in place (no copy of a 2 GB table)."""
    return zlib.crc32(np.ascontiguousarray(data).reshape(-1).view(np.uint8).data)


def load_cached(
    directory: Path, key: str, shape: tuple[int, int], dtype: str = "float32"
) -> np.ndarray | None:
    """The cached table of ``key``, or None (with a warning when an entry is there but bad)."""
    data_path, meta_path = cache_paths(directory, key)
    if not data_path.exists() and not meta_path.exists():
        return None
    try:
        meta = json.loads(meta_path.read_text())
        if meta.get("key") != key:
            raise ValueError(f"it belongs to another map (key {str(meta.get('key'))[:12]}...)")
        if tuple(meta.get("shape", ())) != shape or meta.get("dtype") != dtype:
            raise ValueError(
                f"its shape {meta.get('shape')} {meta.get('dtype')} does not match "
                f"{list(shape)} {dtype}"
            )
        data = np.load(data_path, allow_pickle=False)
        if data.shape != shape or data.dtype != np.dtype(dtype):
            raise ValueError(f"the data file holds {data.dtype} {data.shape}")
        if checksum(data) != meta.get("crc32"):
            raise ValueError("its checksum does not match (the file is corrupted)")
        _mark_used(meta_path)
        return data
    except (OSError, ValueError, EOFError, json.JSONDecodeError, TypeError, AttributeError) as exc:
        warnings.warn(
            f"distance cache {data_path} is unusable ({exc}); rebuilding it",
            RuntimeWarning,
            stacklevel=3,
        )
        return None


def store_cached(directory: Path, key: str, data: np.ndarray) -> None:
    """Writes ``data`` as the entry of ``key`` (a warning, not an error, when it cannot)."""
    data_path, meta_path = cache_paths(directory, key)
    try:
        meta = {
            "key": key,
            "shape": list(data.shape),
            "dtype": str(data.dtype),
            "crc32": checksum(data),
            "version": TABLE_VERSION,
        }
        for path, write in (
            (data_path, lambda f: np.save(f, data, allow_pickle=False)),
            (meta_path, lambda f: f.write(json.dumps(meta).encode())),
        ):
            write_atomically(path, write)
    except OSError as exc:
        warnings.warn(
            f"cannot write the distance cache in {directory} ({exc}); continuing without it",
            RuntimeWarning,
            stacklevel=3,
        )


def _mark_used(meta_path: Path) -> None:
    """Sets the entry's last use to now (nothing happens on a read-only cache)."""
    with contextlib.suppress(OSError):
        os.utime(meta_path)


@dataclass(frozen=True)
class CacheEntry:
    """One entry of a distance-table cache folder.

    Attributes:
        paths: Its files (the data and the metadata; one ``.tmp`` file for a partial write).
        size_bytes: Their total size.
        last_used_s: When it was last written or loaded (seconds since the epoch).
        description: ``"(targets, nodes) dtype"``, or why the entry is unusable.
        usable: Both files there and the metadata readable (a load still checks the data).
        partial: A ``.tmp`` file: an interrupted write, or one in progress in another process.
    """

    paths: tuple[Path, ...]
    size_bytes: int
    last_used_s: float
    description: str
    usable: bool
    partial: bool = False

    def age_days(self, now_s: float | None = None) -> float:
        """Days since its last use."""
        return ((time.time() if now_s is None else now_s) - self.last_used_s) / 86400.0


def cache_entries(directory: Path) -> list[CacheEntry]:
    """The distance tables (and partial writes) in ``directory``, least recently used first."""
    if not directory.is_dir():
        return []
    stems = {p.name[: -len(".npy")] for p in directory.glob("dist-*.npy")}
    stems |= {p.name[: -len(".json")] for p in directory.glob("dist-*.json")}
    entries = []
    for stem in sorted(stems):
        data_path, meta_path = directory / f"{stem}.npy", directory / f"{stem}.json"
        usable, description = False, "metadata missing"
        if meta_path.exists():
            try:
                meta = json.loads(meta_path.read_text())
                shape, dtype = tuple(meta["shape"]), str(meta["dtype"])
                usable = data_path.exists()
                description = f"{shape} {dtype}" if usable else "data file missing"
            except (OSError, ValueError, KeyError, TypeError) as exc:
                description = f"metadata unreadable ({exc})"
        entries.append(_entry((data_path, meta_path), description, usable))
    # Any ``.tmp`` of an entry, not only files.is_temporary's names: older versions named
    # their partial writes otherwise, and this listing is what removes them.
    for tmp in sorted(directory.glob("dist-*.tmp")):
        entries.append(_entry((tmp,), "partial write", False, partial=True))
    found = [e for e in entries if e is not None]
    return sorted(found, key=lambda e: e.last_used_s)


def _entry(
    paths: tuple[Path, ...], description: str, usable: bool, partial: bool = False
) -> CacheEntry | None:
    """The entry of the files of ``paths`` that exist (None when none does any more)."""
    stats = []
    for path in paths:
        with contextlib.suppress(FileNotFoundError):  # removed meanwhile
            stats.append((path, path.stat()))
    if not stats:
        return None
    return CacheEntry(
        paths=tuple(path for path, _ in stats),
        size_bytes=sum(st.st_size for _, st in stats),
        last_used_s=max(st.st_mtime for _, st in stats),
        description=description,
        usable=usable,
        partial=partial,
    )


def remove_entries(entries: list[CacheEntry]) -> tuple[int, list[str]]:
    """Deletes the entries' files (those already gone are skipped).

    Returns:
        The bytes freed and, for each file that could not be removed, ``"path: reason"``.
    """
    freed, failed = 0, []
    for entry in entries:
        for path in entry.paths:
            try:
                size = path.stat().st_size
                path.unlink()
                freed += size
            except FileNotFoundError:
                continue
            except OSError as exc:
                failed.append(f"{path}: {exc.strerror or exc}")
    return freed, failed
