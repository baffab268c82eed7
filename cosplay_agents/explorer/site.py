"""Write the explorer's static site from one run folder (and the runs it is compared with).

Layout of the output folder::

    index.html                  the page (opens from disk: no server, no network)
    assets/*.js, explorer.css   the viewer (package data of cosplay_agents.explorer)
    data/index.js               the index: run info, tables, episode list, banks, comparisons
    data/ep/<key>.js            one episode each, loaded when it is opened
    data/bank/<key>.js          one skill bank each (one per checkpointed iteration)
    frames/<key>/<t>.png        what the seat saw, for games that draw (see ``frames``)
    .cosplay-explorer           marks the folder as a site, so a rebuild may clear it

Data files are scripts calling ``cosplayData(kind, key, value)``, not JSON: Chromium refuses
``fetch()`` on ``file://`` pages, but loads ``<script src>``; so the index stays small and an
episode costs nothing until it is opened, whatever the run's size.
"""

from __future__ import annotations

import html
import json
import math
import os
import shutil
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from cosplay_agents.core.trajectory import read_mcap
from cosplay_agents.explorer.banks import bank_payload, bank_summary, skill_versions
from cosplay_agents.explorer.compare import compare_runs
from cosplay_agents.explorer.compare_text import comparison_payload
from cosplay_agents.explorer.episodes import episode_payload, episode_summary
from cosplay_agents.explorer.frames import replay_frames
from cosplay_agents.explorer.runs import EpisodeRef, Run, load_run
from cosplay_agents.explorer.tables import site_tables
from cosplay_agents.skills.bank import BankFormatError, SkillBank

__all__ = ["ASSETS", "MARKER", "SiteError", "SiteResult", "build_site", "data_script"]

#: The viewer's files, in the order the page loads them.
ASSETS = ("core.js", "plots.js", "run.js", "episode.js", "bank.js", "compare.js", "app.js")
#: File that marks a folder as written by the explorer.
MARKER = ".cosplay-explorer"


class SiteError(RuntimeError):
    """The output folder cannot be used (it holds something that is not an explorer site)."""


@dataclass(frozen=True)
class SiteResult:
    """Where the site went and what it holds."""

    out: Path
    episodes: int
    banks: int
    frames: int
    notes: tuple[str, ...]


def _finite(value: Any) -> Any:
    """``value`` with NaN and infinities as ``None`` (JSON has neither; metrics may hold them)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def data_script(kind: str, key: str, value: Any) -> str:
    """The script form of one data file (ASCII JSON, so any byte of a reply is safe)."""
    body = json.dumps(_finite(value), separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return f"cosplayData({json.dumps(kind)},{json.dumps(key)},{body});\n"


def _prepare(out: Path) -> None:
    """Create ``out``, or clear the data of an earlier site there (never anything else)."""
    if out.exists() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise SiteError(f"{out} is not empty and is not an explorer site; choose another --out")
    for name in ("data", "frames", "assets"):
        shutil.rmtree(out / name, ignore_errors=True)
    for sub in ("assets", "data/ep", "data/bank", "frames"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("written by cosplay explore; rebuilt in place\n")


def _copy_assets(out: Path) -> None:
    folder = resources.files("cosplay_agents.explorer") / "assets"
    for name in (*ASSETS, "explorer.css"):
        (out / "assets" / name).write_bytes((folder / name).read_bytes())


def _index_html(title: str) -> str:
    # core.js defines cosplayData(), which data/index.js calls; the views come after both.
    scripts = [f'<script src="assets/{name}"></script>' for name in ASSETS]
    scripts.insert(1, '<script src="data/index.js"></script>')
    return (
        '<!doctype html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{html.escape(title)}</title>\n"
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        '<link rel="stylesheet" href="assets/explorer.css">\n</head>\n<body>\n'
        '<header id="top"></header>\n<main id="app"><p class="muted">Loading...</p></main>\n'
        + "\n".join(scripts)
        + "\n</body>\n</html>\n"
    )


def _write(path: Path, text: str) -> None:
    path.write_text(text, encoding="ascii")


class _Builder:
    """Writes the data files of one site; holds the episode id -> site key maps per run."""

    def __init__(self, out: Path, frames: bool) -> None:
        self.out, self.frames = out, frames
        self.rows: list[dict[str, Any]] = []
        self.keys: list[dict[str, str]] = []
        self.notes: list[str] = []
        self.frame_count = 0
        self.loaded: dict[str, SkillBank] = {}

    def episodes(self, number: int, run: Run, wanted: set[str] | None = None) -> None:
        """Write the episode files of ``run`` (all, or the ids in ``wanted``)."""
        keys: dict[str, str] = {}
        for j, ref in enumerate(run.episodes):
            if wanted is not None and ref.episode_id not in wanted:
                continue
            key = f"r{number}-{j}"
            keys.setdefault(ref.episode_id, key)
            self.rows.append(self._episode(number, key, ref))
        self.keys.append(keys)

    def _episode(self, number: int, key: str, ref: EpisodeRef) -> dict[str, Any]:
        record = ref.record or {}
        row: dict[str, Any] = {
            "key": key,
            "run": number,
            "id": ref.episode_id,
            "group": ref.group,
            "iteration": ref.iteration,
            "agent": record.get("agent"),
            "game": record.get("game"),
            "seat": record.get("seat"),
            "seed": record.get("seed"),
            "status": record.get("status", "rollout"),
            "return": record.get("return"),
            "score": record.get("score"),
            "length": record.get("length"),
            "error": str(record.get("error") or "")[:300] or None,
            "has_trajectory": ref.trajectory is not None,
        }
        if ref.trajectory is None:
            return row
        try:
            trajectory = read_mcap(ref.trajectory)
        except Exception as exc:  # a damaged file costs its episode view, not the site
            self.notes.append(f"{ref.episode_id}: trajectory unreadable ({type(exc).__name__})")
            row["has_trajectory"] = False
            return row
        frame_paths: dict[int, str] = {}
        if self.frames:
            images, note = replay_frames(trajectory, record.get("env_kwargs"))
            if note:
                self.notes.append(f"{ref.episode_id}: {note}")
            if images:
                (self.out / "frames" / key).mkdir(parents=True, exist_ok=True)
            for t, png in images.items():
                (self.out / "frames" / key / f"{t}.png").write_bytes(png)
                frame_paths[t] = f"frames/{key}/{t}.png"
            self.frame_count += len(images)
        payload = episode_payload(key, trajectory, ref.record, frame_paths)
        _write(self.out / "data" / "ep" / f"{key}.js", data_script("ep", key, payload))
        row.update(episode_summary(payload), steps=len(trajectory.steps), frames=len(frame_paths))
        if ref.record is None:  # a rollout: who played, and each seat's return
            row.update(
                agent=", ".join(sorted(set(trajectory.agents.values()))),
                game=trajectory.game,
                seed=trajectory.seed,
                returns=payload["returns"],
            )
        return row

    def banks(self, run: Run) -> list[dict[str, Any]]:
        """Write every bank of ``run``; the rows the index lists them by."""
        keys = self.keys[0]
        out = []
        for j, ref in enumerate(run.banks):
            key = f"b{j}"
            try:
                bank = SkillBank.load(ref.path)
            except (BankFormatError, OSError) as exc:
                self.notes.append(f"bank {ref.path} not loaded: {exc}")
                continue
            self.loaded[key] = bank
            payload = bank_payload(key, ref.label, bank, keys.get)
            _write(self.out / "data" / "bank" / f"{key}.js", data_script("bank", key, payload))
            out.append(
                {"key": key, "label": ref.label, "iteration": ref.iteration, "path": str(ref.path)}
                | bank_summary(bank)
            )
        return out


def _run_info(run: Run) -> dict[str, Any]:
    return {
        "label": run.label,
        "path": str(run.path),
        "kind": run.kind,
        "records": len(run.records),
        "episodes": len(run.episodes),
        "skipped": run.skipped,
        "config": run.config,
        "summary": run.summary,
    }


def build_site(
    run_dir: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    *,
    compare: Iterable[str | os.PathLike[str]] = (),
    frames: bool = True,
    method: str = "t",
    progress: Callable[[str], None] | None = None,
) -> SiteResult:
    """Write the site of ``run_dir`` into ``out`` (default ``RUN_DIR/explorer``).

    ``compare`` names runs to compare with (each against ``run_dir``); their paired episodes
    are written too, so each pair opens both sides. ``frames`` replays single-player episodes
    of games that draw (see :mod:`cosplay_agents.explorer.frames`).

    Raises:
        FileNotFoundError: a folder is not a run folder.
        SiteError: ``out`` holds something other than an explorer site.
    """
    say = progress or (lambda _message: None)
    main = load_run(run_dir)
    others = [load_run(path) for path in compare]
    target = Path(out) if out is not None else main.path / "explorer"
    _prepare(target)
    _copy_assets(target)
    builder = _Builder(target, frames)
    say(f"{len(main.episodes)} episodes of {main.label}")
    builder.episodes(0, main)
    comparisons = []
    for number, other in enumerate(others, start=1):
        comp = compare_runs(main, other, method=method)
        wanted = {p.b for g in comp.groups for p in g.pairs}
        say(f"{len(wanted)} paired episodes of {other.label}")
        builder.episodes(number, other, wanted)
        payload = comparison_payload(comp, builder.keys[0], builder.keys[number])
        comparisons.append({"run": number, **payload})
    banks = builder.banks(main)
    say(f"{len(banks)} skill bank(s)")
    index = {
        "title": f"cosplay explorer: {main.label}",
        "runs": [_run_info(main), *(_run_info(o) for o in others)],
        "tables": site_tables(main.records, builder.keys[0], method),
        "episodes": builder.rows,
        "banks": banks,
        "skill_versions": skill_versions(builder.loaded),
        "metrics": main.metrics,
        "comparisons": comparisons,
        "notes": builder.notes,
    }
    _write(target / "data" / "index.js", data_script("index", "index", index))
    _write(target / "index.html", _index_html(str(index["title"])))
    return SiteResult(
        target, len(builder.rows), len(banks), builder.frame_count, tuple(builder.notes)
    )
