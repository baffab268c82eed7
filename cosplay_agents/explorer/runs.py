"""A run folder as the explorer reads it: records, trajectories, skill banks, checkpoints.

Two layouts are understood, both read-only:

* a **benchmark run** (``cosplay bench``): ``records/``, ``trajectories/``, ``skipped.json``
  and optional banks under ``skills/*.json``;
* a **co-evolution run** (``cosplay coevolve``): ``config.json``, ``metrics.json``,
  ``checkpoints/iter-*/bank.json`` (the bank at every checkpointed iteration), the training
  rollouts under ``rollouts/iter-*/`` (trajectories without records) and, once ``cosplay
  ablations`` ran, an ``ablation/`` folder laid out like a benchmark run.

Everything the site shows comes from these files, so a run copied to another machine (or
opened years later) explores the same; nothing is recomputed from code that may have moved.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosplay_agents.harness.report.skills import find_banks
from cosplay_agents.harness.run.records import iter_records, trajectory_path

__all__ = ["BankRef", "EpisodeRef", "Run", "load_run", "records_root"]

_ITERATION = re.compile(r"^iter-(\d+)$")


@dataclass(frozen=True)
class BankRef:
    """One skill-bank file of a run.

    Attributes:
        label: what the site calls it (the file stem, or ``iteration 3`` in a co-evolution run).
        path: the bank's JSON file.
        iteration: the checkpointed iteration it was saved at (``None`` outside co-evolution).
    """

    label: str
    path: Path
    iteration: int | None = None


@dataclass(frozen=True)
class EpisodeRef:
    """One episode of a run: its record (benchmark episodes) and/or its trajectory.

    Attributes:
        episode_id: the trajectory's episode id (the record's file stem when there is one).
        group: where it comes from (``records``, ``rollouts``), so the list can tell
            evaluation episodes from training rollouts.
        record: the harness record, or ``None`` for a training rollout.
        trajectory: the MCAP file, or ``None`` when the run wrote none.
        iteration: the co-evolution iteration of a rollout.
    """

    episode_id: str
    group: str
    record: dict[str, Any] | None
    trajectory: Path | None
    iteration: int | None = None


@dataclass
class Run:
    """Everything the explorer reads from one run folder."""

    path: Path
    kind: str
    records: list[dict[str, Any]]
    episodes: list[EpisodeRef]
    banks: list[BankRef]
    skipped: dict[str, str] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    metrics: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """The folder's name, how the site and ``cosplay compare`` refer to the run."""
        return self.path.name or str(self.path)


def _json_file(path: Path, default: Any) -> Any:
    """A JSON file's content, or ``default`` when it is absent or unreadable.

    The explorer is a reader: one damaged side file should cost its section, not the site.
    """
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return default


def _iterations(folder: Path) -> list[tuple[int, Path]]:
    """``(n, path)`` of every ``iter-N`` sub-folder, in iteration order."""
    if not folder.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := _ITERATION.match(p.name))]
    return sorted(p for p in found if p[1].is_dir())


def records_root(path: str | os.PathLike[str]) -> Path | None:
    """The folder holding ``records/`` for ``path``: the run itself, or its ``ablation/``."""
    run = Path(path)
    for candidate in (run, run / "ablation"):
        if (candidate / "records").is_dir():
            return candidate
    return None


def load_run(path: str | os.PathLike[str]) -> Run:
    """Read a run folder (see the module docstring for the layouts).

    Raises:
        FileNotFoundError: ``path`` holds neither records nor co-evolution checkpoints.
    """
    run = Path(path)
    coevolve = (run / "checkpoints").is_dir() and (run / "config.json").is_file()
    root = records_root(run)
    if root is None and not coevolve:
        raise FileNotFoundError(
            f"{run} has no records/ folder and no co-evolution checkpoints; "
            "is it a cosplay run folder?"
        )
    records = list(iter_records(root)) if root is not None else []
    episodes = []
    for record in records:
        mcap = trajectory_path(root, str(record["episode_id"])) if root is not None else None
        episodes.append(
            EpisodeRef(
                str(record["episode_id"]),
                "records",
                record,
                mcap if mcap is not None and mcap.is_file() else None,
            )
        )
    for iteration, folder in _iterations(run / "rollouts"):
        for mcap in sorted(folder.glob("*.mcap")):
            episodes.append(EpisodeRef(mcap.stem, "rollouts", None, mcap, iteration))
    banks = [BankRef(p.stem, p) for p in find_banks(run)]
    for iteration, folder in _iterations(run / "checkpoints"):
        if (folder / "bank.json").is_file():
            banks.append(BankRef(f"iteration {iteration}", folder / "bank.json", iteration))
    skipped = _json_file((root or run) / "skipped.json", {})
    metrics = _json_file(run / "metrics.json", [])
    return Run(
        path=run,
        kind="coevolve" if coevolve else "bench",
        records=records,
        episodes=episodes,
        banks=banks,
        skipped=skipped if isinstance(skipped, dict) else {},
        config=_json_file(run / "config.json", {}) if coevolve else {},
        metrics=metrics if isinstance(metrics, list) else [],
        summary=_json_file(run / "summary.json", {}) if coevolve else {},
    )
