"""Atomic file writes: a reader sees the old file or the new one, never half of either.

Episode records, trajectories, skill banks and checkpoints are all written this way, so a run
killed at any instant loses at most the file being written and never leaves a corrupt one
that a resumed run would trust.

The file gets the mode any ordinary ``open(path, "w")`` would give it (``0o666`` less the
umask: ``0644`` under the usual umask 022), not the ``0600`` of the temporary file it was
written as, so every output of a run (records, trajectories, banks, checkpoints, reports)
follows one policy. Nothing secret is written: the harness refuses or redacts keys first
(:mod:`cosplay_agents.harness.secrets`).
"""

from __future__ import annotations

import itertools
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = [
    "FILE_MODE",
    "atomic_directory",
    "atomic_path",
    "write_bytes_atomic",
    "write_text_atomic",
]


def _creation_mode() -> int:
    """``0o666`` less the process umask (read once, at import, while nothing else runs)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


#: The mode every atomically written file ends with.
FILE_MODE = _creation_mode()


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` in one step.

    The temporary file lives in the target's folder (``os.replace`` is atomic only within one
    file system) and is removed if the body raises, so failures leave no debris.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


#: Makes each temporary name of :func:`write_bytes_atomic` unique within this process.
_TMP_NUMBERS = itertools.count()


def _create_temporary(target: Path) -> tuple[int, str]:
    """Open a new temporary file beside ``target`` (creating the folder if it is missing).

    The name carries the process id and a per-process number, so no two writers share one;
    ``O_EXCL`` skips any leftover of a killed process that had the same id.
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    made_folder = False
    while True:
        tmp = f"{target.parent}{os.sep}.{target.name}.{os.getpid()}-{next(_TMP_NUMBERS)}.tmp"
        try:
            return os.open(tmp, flags, 0o666), tmp  # the umask applies: FILE_MODE
        except FileExistsError:
            continue
        except FileNotFoundError:
            if made_folder:  # the folder vanished again: say so rather than loop
                raise
            target.parent.mkdir(parents=True, exist_ok=True)
            made_folder = True


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes, *, fsync: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically and return the path.

    The same guarantee as :func:`atomic_path` with the fewest system calls (open, write,
    rename), since the harness writes two files per episode from its event loop: no
    ``mkstemp`` and reopen, no ``chmod`` (the file is created with :data:`FILE_MODE`), and
    the folder is created only when the first open finds it missing. ``fsync`` flushes the
    data before the rename, so even a power cut cannot leave an empty file under the name.
    """
    target = Path(path)
    fd, tmp = _create_temporary(target)
    try:
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            if fsync:
                os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def write_text_atomic(path: str | os.PathLike[str], text: str, *, fsync: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically and return the path.

    ``fsync`` flushes the data to disk before the rename, so even a power cut cannot leave an
    empty file under the final name; records written by the thousand may skip it.
    """
    return write_bytes_atomic(path, text.encode("utf-8"), fsync=fsync)


@contextmanager
def atomic_directory(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary folder beside ``target``; on success it replaces ``target``.

    A previous ``target`` is moved aside first and deleted only after the new one is in place,
    so at every instant one complete version exists under ``target`` or its ``.old`` sibling.
    On an exception the temporary folder is removed and ``target`` is untouched.
    """
    final = Path(target)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=final.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = final.with_name(final.name + ".old")
    if old.exists():
        shutil.rmtree(old)
    if final.exists():
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)
