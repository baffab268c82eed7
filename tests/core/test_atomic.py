"""Atomic writes: the whole new file or the old one, with one file mode, and no debris."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cosplay_agents.core import atomic
from cosplay_agents.core.atomic import FILE_MODE, write_bytes_atomic, write_text_atomic


def test_write_bytes_atomic_creates_the_folder_and_gives_the_ordinary_mode(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "x.bin"
    assert write_bytes_atomic(target, b"\x00\x01" * 70_000, fsync=False) == target
    assert target.read_bytes() == b"\x00\x01" * 70_000
    assert target.stat().st_mode & 0o777 == FILE_MODE
    assert [p.name for p in target.parent.iterdir()] == ["x.bin"]


def test_a_replaced_file_is_whole_and_the_temporary_names_never_collide(tmp_path: Path) -> None:
    target = tmp_path / "r.json"
    write_text_atomic(target, "old")
    # A leftover of a killed process with this pid and the next number is skipped, not reused.
    number = next(atomic._TMP_NUMBERS) + 1
    leftover = tmp_path / f".r.json.{os.getpid()}-{number}.tmp"
    leftover.write_text("debris of another writer")
    write_text_atomic(target, "new ✓")
    assert target.read_text(encoding="utf-8") == "new ✓"
    assert leftover.read_text() == "debris of another writer"
    assert sorted(p.name for p in tmp_path.iterdir()) == [leftover.name, "r.json"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "t.mcap"
    write_bytes_atomic(target, b"old")

    def disk_full(fd: int, data: object) -> int:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "write", disk_full)
    with pytest.raises(OSError, match="No space left"):
        write_bytes_atomic(target, b"new")
    monkeypatch.undo()
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["t.mcap"]
