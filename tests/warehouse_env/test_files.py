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


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_write_atomically__gives_the_file_the_umask_of_the_moment_not_owner_only(
    tmp_path: Path, umask: int, mode: int
) -> None:
    target = tmp_path / "entry.json"
    before = os.umask(umask)  # set after the module was imported: read at each write
    try:
        write_text_atomically(target, "{}")
    finally:
        os.umask(before)

    assert stat.S_IMODE(target.stat().st_mode) == mode


def test_write_atomically__draws_another_name_when_a_temporary_one_is_taken(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "last.pt"
    taken = tmp_path / "last.pt.00000000.tmp"
    taken.write_bytes(b"another writer's")
    draws = iter(["00000000", "00000001"])
    monkeypatch.setattr(files.secrets, "token_hex", lambda n: next(draws))

    write_text_atomically(target, "mine")

    assert target.read_text() == "mine"
    assert taken.read_bytes() == b"another writer's"  # never opened, never removed
    assert sorted(os.listdir(tmp_path)) == ["last.pt", "last.pt.00000000.tmp"]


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


def test_leftover_temporaries__finds_a_killed_writes_file_at_any_depth(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What a process killed between creating and renaming its temporary file leaves (the real
    writer's name: a kill is an interrupt whose cleanup never runs) is found by its name, and
    nothing else that merely ends in ``.tmp``."""
    target = tmp_path / "checkpoints" / "cell" / "last.pt"

    def killed(handle: IO[bytes]) -> None:
        handle.write(b"half")
        raise KeyboardInterrupt

    monkeypatch.setattr(files.secrets, "token_hex", lambda n: "0a1b2c3d")
    monkeypatch.setattr(Path, "unlink", lambda self, missing_ok=False: None)  # no cleanup
    with pytest.raises(KeyboardInterrupt):
        write_atomically(target, killed)
    monkeypatch.undo()
    (tmp_path / "notes.tmp").write_text("a user's file")
    (tmp_path / "cell.ABCDEFGH.tmp").write_text("not hex")
    write_text_atomically(tmp_path / "results.json", "{}")  # a finished write leaves nothing

    assert files.leftover_temporaries(tmp_path) == [target.with_name("last.pt.0a1b2c3d.tmp")]
    assert files.leftover_temporaries(tmp_path / "missing") == []


def test_is_temporary__matches_the_names_the_writer_draws(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The pattern follows the writer's own naming (a real drawn name, not a copy of it)."""
    drawn: list[Path] = []
    real_replace = os.replace

    def spy(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        drawn.append(Path(src))
        real_replace(src, dst)

    monkeypatch.setattr(files.os, "replace", spy)
    write_text_atomically(tmp_path / "entry.json", "{}")
    assert len(drawn) == 1 and files.is_temporary(drawn[0])
    assert drawn[0].name.startswith("entry.json.")
    for other in ("entry.json", "notes.tmp", "entry.json.0a1b2c3.tmp", "entry.json.0A1B2C3D.tmp"):
        assert not files.is_temporary(tmp_path / other), other
