"""Whole-or-absent writes: a failure at any step leaves the earlier file and no temporary one."""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import IO

import pytest

from warehouse_env import files
from warehouse_env.files import write_atomically, write_text_atomically


def test_write_atomically__writes_the_content_into_a_new_folder(tmp_path: Path) -> None:
    target = tmp_path / "new" / "folder" / "entry.bin"

    write_atomically(target, lambda handle: handle.write(b"\x00\x01payload"))

    assert target.read_bytes() == b"\x00\x01payload"
    assert os.listdir(target.parent) == ["entry.bin"]


def test_write_atomically__gives_the_file_the_umask_permissions_not_owner_only(
    tmp_path: Path,
) -> None:
    target = tmp_path / "entry.json"

    write_text_atomically(target, "{}")

    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~files._UMASK


def test_write_atomically__keeps_the_earlier_file_when_the_writer_raises(tmp_path: Path) -> None:
    target = tmp_path / "curves.json"
    target.write_text("earlier")

    def half_then_fail(handle: IO[bytes]) -> None:
        handle.write(b"half of the new con")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_atomically(target, half_then_fail)

    assert target.read_text() == "earlier"
    assert os.listdir(tmp_path) == ["curves.json"]  # no temporary file left


def test_write_atomically__keeps_the_earlier_file_when_the_rename_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "last.pt"
    target.write_bytes(b"earlier")

    def failing_replace(src: str, dst: str) -> None:
        raise OSError("rename failed")

    monkeypatch.setattr(files.os, "replace", failing_replace)

    with pytest.raises(OSError, match="rename failed"):
        write_text_atomically(target, "new")

    assert target.read_bytes() == b"earlier"
    assert os.listdir(tmp_path) == ["last.pt"]


def test_write_text_atomically__writes_utf8(tmp_path: Path) -> None:
    target = tmp_path / "note.txt"

    write_text_atomically(target, "Ω ± 0.5\n")

    assert target.read_bytes() == "Ω ± 0.5\n".encode()
