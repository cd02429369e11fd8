"""Whole-or-absent file writes for every cache, checkpoint and study file the package writes.

A reader, or a process killed in the middle of a write, must never meet half a file: the
distance and load-calibration caches would be rebuilt from a truncated entry at best, a
checkpoint or a curves file may be the only copy of hours of training.
"""

from __future__ import annotations

import os
import re
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import IO

__all__ = ["is_temporary", "leftover_temporaries", "write_atomically", "write_text_atomically"]

_TRIES = 100  # names drawn before giving up (a collision of 32 random bits is already rare)
_TOKEN_BYTES = 4  # random bytes in a temporary file's name (8 hex digits)
_TEMPORARY_NAME = re.compile(rf".+\.[0-9a-f]{{{2 * _TOKEN_BYTES}}}\.tmp")  # as named below


def _create_temporary(target: Path) -> tuple[int, Path]:
    """A new, empty ``<name>.<8 hex digits>.tmp`` beside ``target``, opened for writing.

    Created with mode 0o666, so the process's umask of the moment sets its permissions as for
    any file it creates (``tempfile.mkstemp`` would make it readable by its owner only).
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(_TRIES):
        tmp = target.with_name(f"{target.name}.{secrets.token_hex(_TOKEN_BYTES)}.tmp")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {str(target)!r} in {_TRIES} tries")


def write_atomically(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> None:
    """Write ``path`` whole or not at all.

    ``write`` fills a temporary file in the same folder (``<name>.<random>.tmp``), which is
    flushed to disk and then replaces ``path`` in one rename: several writers at once each
    leave one whole version, and one that fails (an exception in ``write``, a full disk, a
    failed rename) leaves ``path`` as it was and no temporary file behind. A process killed
    outright can leave its temporary file (never a partial ``path``); nothing removes such a
    file but :func:`warehouse_env.world.distance_cache.remove_entries` for the distance cache;
    :func:`leftover_temporaries` finds them.

    Args:
        path: The file to write; its folder is created when missing.
        write: Writes the content to the binary handle it is given.

    Raises:
        OSError: The folder, the temporary file or the rename failed.
        Exception: Whatever ``write`` raised.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temporary(target)
    replaced = False
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())  # the data reaches the disk before the name does
        os.replace(tmp, target)
        replaced = True
    finally:
        if not replaced:
            tmp.unlink(missing_ok=True)


def write_text_atomically(path: str | os.PathLike[str], text: str) -> None:
    """:func:`write_atomically` for UTF-8 text."""
    data = text.encode("utf-8")
    write_atomically(path, lambda handle: handle.write(data))


def is_temporary(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is named as :func:`write_atomically` names its temporary files."""
    return _TEMPORARY_NAME.fullmatch(Path(path).name) is not None


def leftover_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """The temporary files of :func:`write_atomically` under ``folder`` (any depth), sorted.

    Each is a write in progress, or one whose process was killed outright: safe to delete while
    nothing writes under ``folder``. None when the folder does not exist.
    """
    root = Path(folder)
    if not root.is_dir():
        return []
    return sorted(p for p in root.rglob("*.tmp") if is_temporary(p))
