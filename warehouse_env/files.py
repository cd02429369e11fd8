"""Whole-or-absent file writes for every cache, checkpoint and study file the package writes.

A reader, or a process killed in the middle of a write, must never meet half a file: the
distance and load-calibration caches would be rebuilt from a truncated entry at best, a
checkpoint or a curves file may be the only copy of hours of training.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

# The process's file-creation mask, read once (reading it means setting it): ``mkstemp`` creates
# its files readable by their owner only, and a written file should get the usual permissions.
_UMASK = os.umask(0o022)
os.umask(_UMASK)


def write_atomically(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> None:
    """Write ``path`` whole or not at all.

    ``write`` fills a temporary file in the same folder (``<name>.<random>.tmp``), which then
    replaces ``path`` in one rename: several writers at once each leave one whole version, and
    one that fails (an exception in ``write``, a full disk, a failed rename) leaves ``path`` as
    it was and no temporary file behind. A process killed outright can leave the temporary file,
    never a partial ``path``.

    Args:
        path: The file to write; its folder is created when missing.
        write: Writes the content to the binary handle it is given.

    Raises:
        OSError: The folder, the temporary file or the rename failed.
        Exception: Whatever ``write`` raised.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=target.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text_atomically(path: str | os.PathLike[str], text: str) -> None:
    """:func:`write_atomically` for UTF-8 text."""
    data = text.encode("utf-8")
    write_atomically(path, lambda handle: handle.write(data))
