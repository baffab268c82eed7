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

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["FILE_MODE", "atomic_path", "write_text_atomic"]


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


def write_text_atomic(path: str | os.PathLike[str], text: str, *, fsync: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically and return the path.

    ``fsync`` flushes the data to disk before the rename, so even a power cut cannot leave an
    empty file under the final name; records written by the thousand may skip it.
    """
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as stream:
            stream.write(text)
            if fsync:
                stream.flush()
                os.fsync(stream.fileno())
    return Path(path)
