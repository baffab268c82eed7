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

Files written by older versions, by hand or by a failing disk may still be bad; reading one
raises :class:`BadRecord` (one line, with the path), never a raw decode error. Resume moves a
bad record (or a trajectory that does not match its record) into ``bad/`` beside it and
reruns the episode; the report lists bad records and goes on with the others.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from cosplay_agents.core.atomic import write_text_atomic
from cosplay_agents.core.trajectory import read_mcap
from cosplay_agents.harness.games import GAMES
from cosplay_envs.core import json_safe

__all__ = [
    "RECORD_VERSION",
    "BadRecord",
    "check_record",
    "check_trajectory",
    "iter_records",
    "move_aside",
    "read_record",
    "record_path",
    "records_dir",
    "trajectory_path",
    "write_json_atomic",
]

#: Bumped when the record layout changes incompatibly.
RECORD_VERSION = 1


def record_path(run_dir: str | os.PathLike[str], episode_id: str) -> Path:
    """Where the record of ``episode_id`` lives."""
    return records_dir(run_dir) / f"{episode_id}.json"


def records_dir(run_dir: str | os.PathLike[str]) -> Path:
    """The folder of a run's records (one JSON file per episode)."""
    return Path(run_dir) / "records"


def trajectory_path(run_dir: str | os.PathLike[str], episode_id: str) -> Path:
    """Where the MCAP trajectory of ``episode_id`` lives."""
    return Path(run_dir) / "trajectories" / f"{episode_id}.mcap"


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as JSON to ``path`` via a temporary file and ``os.replace``."""
    text = json.dumps(json_safe(data), indent=1, sort_keys=True) + "\n"
    # No fsync: records are written by the thousand and a lost one is simply rerun.
    return write_text_atomic(path, text, fsync=False)


class BadRecord(ValueError):
    """A record file that cannot be trusted: unreadable, truncated, or missing a field.

    ``path`` is the file and ``reason`` what is wrong with it; ``str()`` is the one line a user
    sees (``bad record runs/x/records/ID.json: not UTF-8 (byte 0xff at offset 12)``).
    """

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        super().__init__(f"bad record {path}: {reason}")
        self.path = Path(path)
        self.reason = reason


#: Fields every record has, with the types they must have (a record missing one, or with
#: another type, would fail the report or resume far from its cause).
_FIELDS: dict[str, type | tuple[type, ...]] = {
    "version": int,
    "episode_id": str,
    "fingerprint": str,
    "agent": str,
    "game": str,
    "seat": str,
    "seed": int,
    "status": str,
}
#: Further fields of an ``ok`` record, read by the tables.
_OK_FIELDS: dict[str, type | tuple[type, ...]] = {
    "return": (int, float),
    "length": int,
    "outcome": dict,
}
_STATUSES = ("ok", "failed")


def check_record(data: Any, path: str | os.PathLike[str]) -> dict[str, Any]:
    """``data`` (a parsed record read from ``path``) if it is complete, else :class:`BadRecord`."""
    if not isinstance(data, dict):
        raise BadRecord(path, f"not a JSON object (a {type(data).__name__})")
    fields = dict(_FIELDS, **(_OK_FIELDS if data.get("status") == "ok" else {}))
    for name, kind in fields.items():
        if name not in data:
            raise BadRecord(path, f"missing field {name!r}")
        value = data[name]
        if isinstance(value, bool) or not isinstance(value, kind):
            raise BadRecord(path, f"field {name!r} is {value!r}, not {_type_name(kind)}")
    if data["game"] not in GAMES:
        raise BadRecord(path, f"game {data['game']!r} is not one of {sorted(GAMES)}")
    score = data.get("score")
    if score is not None and (isinstance(score, bool) or not isinstance(score, int | float)):
        raise BadRecord(path, f"field 'score' is {score!r}, not a number")
    if data["status"] not in _STATUSES:
        raise BadRecord(path, f"status {data['status']!r} is not one of {_STATUSES}")
    if Path(path).stem != data["episode_id"]:
        raise BadRecord(path, f"it holds episode {data['episode_id']!r}, not {Path(path).stem!r}")
    return data


def _type_name(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(
        {int: "an integer", float: "a number", str: "a string"}.get(k, "a table") for k in kinds
    )


def read_record(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """Read one record; ``None`` when there is none.

    Raises:
        BadRecord: the file exists but is not UTF-8, not complete JSON (a truncated write
            from before records were atomic, a disk error) or misses a field.
    """
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise BadRecord(path, f"unreadable ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise BadRecord(
            path, f"not UTF-8 (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
        ) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        # a record always ends with its closing brace: without one, the write was cut short
        what = "truncated" if not text.rstrip().endswith(("}", "]")) else "not valid JSON"
        raise BadRecord(path, f"{what} (line {exc.lineno} column {exc.colno}: {exc.msg})") from None
    except ValueError as exc:  # a number too long for int(): Python's integer-size limit
        raise BadRecord(path, f"unreadable number ({exc})") from None
    return check_record(data, path)


def iter_records(
    run_dir: str | os.PathLike[str], on_bad: Callable[[BadRecord], None] | None = None
) -> Iterator[dict[str, Any]]:
    """Yield every good record of a run, sorted by episode id (one in memory at a time).

    A bad record is passed to ``on_bad`` (the report lists them; default: skipped) and never
    stops the others.
    """
    folder = records_dir(run_dir)
    if not folder.is_dir():
        return
    for path in sorted(folder.glob("*.json")):
        try:
            record = read_record(path)
        except BadRecord as bad:
            if on_bad is not None:
                on_bad(bad)
            continue
        if record is not None:
            yield record


def move_aside(path: str | os.PathLike[str]) -> Path:
    """Move a bad file into a ``bad/`` folder beside it and return where it went.

    Kept, not deleted (it may be worth a look), under a ``.bad`` suffix so that neither the
    record glob nor the trajectory glob ever picks it up again; a second bad copy of the same
    file gets a number.
    """
    source = Path(path)
    folder = source.parent / "bad"
    folder.mkdir(exist_ok=True)
    target = folder / f"{source.name}.bad"
    n = 1
    while target.exists():
        n += 1
        target = folder / f"{source.name}.{n}.bad"
    os.replace(source, target)
    return target


def check_trajectory(run_dir: str | os.PathLike[str], record: Mapping[str, Any]) -> str | None:
    """Why the MCAP of an ``ok`` record is missing or does not match it, or None when it does.

    Matching means readable, of the same episode, game and seed, with the record's number of
    steps; anything else (deleted, truncated, another episode's file) makes the episode
    rerun, which writes both again.
    """
    path = trajectory_path(run_dir, str(record["episode_id"]))
    if not path.is_file():
        return "missing"
    try:
        trajectory = read_mcap(path)
    except Exception as exc:  # any failure to parse is a corrupt file, whatever raised it
        return f"unreadable ({type(exc).__name__}: {exc})"[:300]
    expected = (record["episode_id"], record["game"], record["seed"])
    found = (trajectory.episode_id, trajectory.game, trajectory.seed)
    if found != expected:
        return f"holds {found}, not {expected}"
    steps = record.get("total_steps")
    if isinstance(steps, int) and len(trajectory.steps) != steps:
        return f"has {len(trajectory.steps)} steps, the record {steps}"
    return None
