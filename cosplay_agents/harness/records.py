"""Episode records on disk: one JSON file per finished episode, written atomically.

Run folder layout (the caller names the folder)::

    RUN_DIR/
      records/<episode_id>.json       one per finished (or failed) episode
      trajectories/<episode_id>.mcap  the episode's steps (see cosplay_agents.core.trajectory)
      skipped.json                    games that could not run here, with the reason
      report/                         tables and plots written by ``cosplay report``

A record is written only after its trajectory, each through a temporary file and
``os.replace``, so a record's presence means the episode is complete on disk; a killed run
loses only the episodes in flight, and a rerun skips every record whose fingerprint matches.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cosplay_agents.core.atomic import write_text_atomic
from cosplay_envs.core import json_safe

__all__ = [
    "RECORD_VERSION",
    "iter_records",
    "read_record",
    "record_path",
    "trajectory_path",
    "write_json_atomic",
]

#: Bumped when the record layout changes incompatibly.
RECORD_VERSION = 1


def record_path(run_dir: str | os.PathLike[str], episode_id: str) -> Path:
    """Where the record of ``episode_id`` lives."""
    return Path(run_dir) / "records" / f"{episode_id}.json"


def trajectory_path(run_dir: str | os.PathLike[str], episode_id: str) -> Path:
    """Where the MCAP trajectory of ``episode_id`` lives."""
    return Path(run_dir) / "trajectories" / f"{episode_id}.mcap"


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as JSON to ``path`` via a temporary file and ``os.replace``."""
    text = json.dumps(json_safe(data), indent=1, sort_keys=True) + "\n"
    # No fsync: records are written by the thousand and a lost one is simply rerun.
    return write_text_atomic(path, text, fsync=False)


def read_record(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """Read one record; ``None`` if it is unreadable (treated as missing, so it is rerun)."""
    try:
        with open(path, encoding="utf-8") as stream:
            data = json.load(stream)
    except (OSError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) and "episode_id" in data else None


def iter_records(run_dir: str | os.PathLike[str]) -> Iterator[dict[str, Any]]:
    """Yield every readable record of a run, sorted by episode id (one in memory at a time)."""
    folder = Path(run_dir) / "records"
    if not folder.is_dir():
        return
    for path in sorted(folder.glob("*.json")):
        record = read_record(path)
        if record is not None:
            yield record
