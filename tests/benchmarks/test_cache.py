"""warehouse-bench cache: lists the distance tables with their last use, removes stale ones."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from benchmarks.cli import main
from warehouse_env.world.distance_cache import cache_entries
from warehouse_env.world.warehouse import Warehouse

DAY_S = 86400.0


def age(entry_paths: tuple[Path, ...], days: float) -> None:
    then = time.time() - days * DAY_S
    for path in entry_paths:
        os.utime(path, (then, then))


def two_tables(directory: Path) -> None:
    """The small and large presets' tables, cached in ``directory``."""
    Warehouse.from_preset("small", cache_dir=directory)
    Warehouse.from_preset("large", cache_dir=directory)


def test_cache__a_load_marks_its_entry_used(tmp_path: Path) -> None:
    Warehouse.from_preset("small", cache_dir=tmp_path)
    (entry,) = cache_entries(tmp_path)
    assert entry.usable and entry.description == "(554, 2705) float32"
    age(entry.paths, 40)
    assert cache_entries(tmp_path)[0].age_days() > 39
    Warehouse.from_preset("small", cache_dir=tmp_path)  # loaded from the cache
    assert cache_entries(tmp_path)[0].age_days() < 1


def test_cache__unused_days_removes_only_stale_entries_and_partial_writes(
    tmp_path: Path, capsys
) -> None:
    two_tables(tmp_path)
    old, recent = cache_entries(tmp_path)
    age(old.paths, 40)
    partial = tmp_path / "dist-0123.npy.6b3f02a9.tmp"  # what a process killed mid-write leaves
    partial.write_bytes(b"\0" * 100)
    age((partial,), 35)
    assert main(["cache", "--dir", str(tmp_path), "--unused-days", "30", "--dry-run"]) == 0
    assert "would free" in capsys.readouterr().out
    assert len(cache_entries(tmp_path)) == 3  # a dry run removes nothing
    assert main(["cache", "--dir", str(tmp_path), "--unused-days", "30", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["freed_bytes"] == old.size_bytes + 100
    assert sorted(r["removed"] for r in summary["entries"]) == [False, True, True]
    (left,) = cache_entries(tmp_path)
    assert left.paths == recent.paths
    assert not partial.exists()


def test_cache__clear_removes_every_entry_and_the_listing_says_so(tmp_path: Path, capsys) -> None:
    two_tables(tmp_path)
    (tmp_path / "dist-feed.json").write_text("{not json")  # an unreadable entry is listed too
    assert main(["cache", "--dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "3 entries" in out and "(554, 2705) float32" in out and "metadata unreadable" in out
    assert main(["cache", "--dir", str(tmp_path), "--clear"]) == 0
    assert "freed" in capsys.readouterr().out
    assert cache_entries(tmp_path) == []
    assert list(tmp_path.iterdir()) == []


def test_cache__a_fresh_partial_write_is_kept_and_a_stray_file_is_listed(
    tmp_path: Path, capsys
) -> None:
    Warehouse.from_preset("small", cache_dir=tmp_path)
    building = tmp_path / "dist-0123.npy.ab12cd34.tmp"  # another process writing a table right now
    building.write_bytes(b"\0" * 10)
    stray = tmp_path / "dist-abc.old.npy"  # a file of no entry's name
    stray.write_bytes(b"\0" * 7)
    assert main(["cache", "--dir", str(tmp_path), "--clear"]) == 0
    out = capsys.readouterr().out
    assert "metadata missing" in out and "partial write" in out
    assert building.exists() and not stray.exists()
    assert [e.paths for e in cache_entries(tmp_path)] == [(building,)]


def test_cache__a_file_that_cannot_be_removed_is_reported(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    Warehouse.from_preset("small", cache_dir=tmp_path)
    unlink = Path.unlink

    def refuse_data(path: Path, missing_ok: bool = False) -> None:
        if path.suffix == ".npy":
            raise PermissionError(13, "Permission denied")
        unlink(path, missing_ok)

    monkeypatch.setattr(Path, "unlink", refuse_data)
    assert main(["cache", "--dir", str(tmp_path), "--clear"]) == 1
    captured = capsys.readouterr()
    assert "could not remove" in captured.err and "Permission denied" in captured.err
    assert "freed" in captured.out  # the metadata file went; the rest was still tried


def test_cache__negative_days_and_a_missing_folder(tmp_path: Path, capsys) -> None:
    assert main(["cache", "--dir", str(tmp_path), "--unused-days", "-1"]) == 2
    assert "--unused-days must be >= 0" in capsys.readouterr().err
    assert main(["cache", "--dir", str(tmp_path / "none")]) == 0
    assert "0 entries" in capsys.readouterr().out
