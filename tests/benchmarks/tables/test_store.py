"""The resumable results store: appends with provenance, a half-written or foreign line
skipped, provenance pinned for a sweep and the note when cells come from several commits."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from benchmarks.tables.store import ResultsStore, cell_key


def test_store__appends_with_provenance_and_ignores_a_half_written_line(tmp_path: Path) -> None:
    store = ResultsStore(tmp_path / "r.jsonl")
    row = store.append(
        "3", "simulate", {"map": "small", "seed": 4}, {"err": 0.3, "x": float("nan")}
    )
    assert row["seed"] == 4 and row["metrics"] == {"err": 0.3, "x": None}
    assert {"version", "git_commit", "finished_at", "python"} <= set(row)
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", row["git_commit"])
    # A kill in the middle of a write leaves a line without its end.
    with (tmp_path / "r.jsonl").open("a") as handle:
        handle.write('{"key": "{\\"map\\":\\"small\\",\\"seed\\":5}", "metr')
    reread = ResultsStore(tmp_path / "r.jsonl")
    assert len(reread.load()) == 1 and reread.skipped_lines == [2]
    assert cell_key({"seed": 4, "map": "small"}) in reread
    # The next append starts a fresh line: the cut one stays ignored, the new one is read.
    reread.append("3", "simulate", {"map": "small", "seed": 5}, {"err": 0.2})
    final = ResultsStore(tmp_path / "r.jsonl")
    assert len(final.load()) == 2 and final.skipped_lines == [2]
    assert final.get(cell_key({"map": "small", "seed": 5}))["metrics"] == {"err": 0.2}


def test_store__pinned_provenance_is_the_one_every_later_row_records(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import benchmarks.tables.store as store_module

    monkeypatch.setattr(store_module, "git_commit", lambda: "a" * 40)
    store = ResultsStore(tmp_path / "r.jsonl")
    assert store.pin_provenance()["git_commit"] == "a" * 40
    monkeypatch.setattr(store_module, "git_commit", lambda: "b" * 40)  # HEAD moves mid-run
    first = store.append("2", "predict", {"seed": 0}, {"err": 0.1})
    second = store.append("2", "predict", {"seed": 1}, {"err": 0.2})
    assert first["git_commit"] == second["git_commit"] == "a" * 40
    # Unpinned, a store reads it at its first append.
    late = ResultsStore(tmp_path / "other.jsonl").append("2", "predict", {"seed": 0}, {"e": 1})
    assert late["git_commit"] == "b" * 40


def test_store__garbage_and_foreign_lines_are_skipped_not_fatal(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text('not json\n{"no_key": 1}\n[1, 2]\n\n')
    store = ResultsStore(path)
    assert store.load() == {} and store.skipped_lines == [1, 2, 3]


def test_provenance_note__warns_when_the_cells_come_from_several_commits() -> None:
    from benchmarks.tables.render import provenance_note

    one = [{"git_commit": "a" * 40, "version": "0.1.0"}] * 2
    assert provenance_note(one) == f"2 cells; version 0.1.0; commit {'a' * 40}\n"
    two = [*one, {"git_commit": "b" * 40, "version": "0.1.0"}]
    note = provenance_note(two)
    assert note.startswith(f"3 cells; version 0.1.0; commit {'a' * 40}, {'b' * 40} (")
    assert "cells from several commits" in note and "check that no change" in note
