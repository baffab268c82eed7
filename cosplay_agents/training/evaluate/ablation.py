"""The paper's ablation rows (Table 2), evaluated by the harness from a run's saved artefacts.

Rows and what each loads from ``RUN_DIR/checkpoints`` (``iter-0000`` is the cold start):

==================== ==================================== ===========================
row                  adapters                             skill bank
==================== ==================================== ===========================
base                 none (base model)                    none
sft_no_skills        iter-0000 (SFT)                      none
sft_first_bank       iter-0000 (SFT)                      bank of iter-0001
sft_final_bank       iter-0000 (SFT)                      bank of the best iteration
grpo_no_skills       best of a ``--no-skills`` run (*)    none
grpo_first_bank      best iteration                       bank of iter-0001
full                 best iteration                       bank of the best iteration
merged               best of a merged-adapter run (**)    that run's best bank
==================== ==================================== ===========================

(*) given with ``no_skills_run``; without one, the co-evolved adapters play without a bank and
the table says so. (**) only with ``merged_run`` (a ``coevolve --adapters merged`` run: one
LoRA adapter for every function, the paper's Candy Crush sub-table); without one the row is
left out and the table says how to add it. Each row is one harness agent
(``cosplay_agents.training.evaluate.ablation:trained_agent`` with its options), run by
:func:`~cosplay_agents.harness.run.runner.run_suite` on the run's evaluation seeds, so records,
resume and trajectories are the harness's own.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.harness.games import (
    AVALON_ROLES,
    DIPLOMACY_POWERS,
    GAMES,
    GameSpec,
    game_spec,
)
from cosplay_agents.harness.report.build import own_counts
from cosplay_agents.harness.report.stats import Bounds, t_ci
from cosplay_agents.harness.run.runner import run_suite
from cosplay_agents.harness.suite.load import parse_suite
from cosplay_agents.skills.bank import SkillBank
from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
from cosplay_agents.training.optim.checkpoint import load_checkpoint
from cosplay_agents.training.optim.grpo import GRPOTrainer
from cosplay_agents.training.rollout.agent import training_agent
from cosplay_agents.training.rollout.chat import TrainerChatBackend

__all__ = [
    "MERGED_ROW",
    "ROWS",
    "ablation_suite",
    "ablation_table",
    "run_ablations",
    "trained_agent",
]

ROWS: dict[str, str] = {
    "base": "Base model",
    "sft_no_skills": "SFT w/o Skill",
    "sft_first_bank": "SFT + 1st Skill",
    "sft_final_bank": "SFT + Final Skill",
    "grpo_no_skills": "GRPO w/o Skill",
    "grpo_first_bank": "GRPO + 1st Skill",
    "full": "COS-PLAY (full co-evolution)",
}
#: The merged-adapter variant's row, present when a merged run is given.
MERGED_ROW = ("merged", "COS-PLAY, merged LoRA (1 adapter)")

_CACHE: dict[tuple[str, str, str, AdapterMap], Any] = {}


def _trainer(
    model: str,
    lora: dict[str, Any],
    checkpoint: str | None,
    dtype: str = "float32",
    adapters: AdapterMap = DEFAULT_ADAPTERS,
) -> Any:
    """A trainer over ``model`` with ``checkpoint``'s adapters (cached per process)."""
    key = (model, str(checkpoint), dtype, adapters)
    if key not in _CACHE:
        settings = LoraSettings(**{**lora, "target_modules": tuple(lora["target_modules"])})
        base = AdapterModel.from_pretrained(
            model, names=adapters.names(), settings=settings, dtype=dtype
        )
        trainer = GRPOTrainer(base)
        if checkpoint is not None:
            load_checkpoint(checkpoint, trainer.model, trainer)
        _CACHE[key] = trainer
    return _CACHE[key]


def trained_agent(
    seed: int | None = None,
    *,
    game: str,
    run_dir: str,
    checkpoint: str | None = None,
    bank: str | None = None,
) -> Any:
    """The decision agent of a saved run (the harness builds it as ``module:function``).

    It is training's own agent (:func:`~cosplay_agents.training.rollout.agent.training_agent`)
    with the run's sizes, decoding greedily with a frozen bank, named ``"cosplay"`` (a harness
    record names the row by its label).

    Args:
        seed: the harness's policy seed (sampling seeds derive from it).
        game: the game key.
        run_dir: the training run (its ``config.json`` names the model and LoRA settings).
        checkpoint: checkpoint folder whose adapters act; ``None`` for the base model.
        bank: a checkpoint folder whose ``bank.json`` is the (frozen) skill bank; ``None``
            for no skills.
    """
    cfg = json.loads((Path(run_dir) / "config.json").read_text())
    adapters = AdapterMap.from_mapping(cfg.get("adapters") or {})
    dtype = str(cfg.get("dtype", "float32"))
    trainer = _trainer(cfg["model"], cfg["lora"], checkpoint, dtype, adapters)
    budget = int(cfg["max_prompt_tokens"])
    return training_agent(
        TrainerChatBackend(trainer, max_prompt_tokens=budget, greedy=True),
        game,
        adapters,
        name="cosplay",
        bank=_saved_bank(bank),
        frozen_bank=True,
        use_adapters=checkpoint is not None,
        max_tokens=int(cfg["derived"]["reply_budget"]["tokens"]),
        max_view_chars=int(cfg["max_view_chars"]),
        seed=seed,
    )


def _saved_bank(checkpoint: str | None) -> SkillBank | None:
    """The skill bank saved in ``checkpoint`` (``None``: no folder, or it saved no bank)."""
    if checkpoint is None or not (Path(checkpoint) / "bank.json").is_file():
        return None
    return SkillBank.from_dict(json.loads((Path(checkpoint) / "bank.json").read_text()))


def _best(run: Path) -> Path:
    summary = run / "summary.json"
    if not summary.is_file():
        raise FileNotFoundError(f"{run} has no summary.json: finish the run first")
    it = json.loads(summary.read_text())["best"]["iteration"]
    return run / "checkpoints" / f"iter-{int(it):04d}"


#: Each row's checkpoint folders: whose adapters act and whose bank it plays with (``None``:
#: the base model, or no skills).
RowPlan = dict[str, tuple[Path | None, Path | None]]


def ablation_suite(
    run_dir: str | Path,
    no_skills_run: str | Path | None = None,
    merged_run: str | Path | None = None,
) -> Any:
    """The harness suite of the seven rows (and the merged row) on the run's evaluation seeds."""
    run = Path(run_dir).resolve()
    cfg = json.loads((run / "config.json").read_text())
    plan, row_runs = _row_plan(run, no_skills_run, merged_run)
    agents = [
        _row_agent(row, cfg["game"], row_runs.get(row, run), adapters, bank)
        for row, (adapters, bank) in plan.items()
    ]
    return parse_suite(
        {
            "name": "ablation",
            "agents": agents,
            "games": {cfg["game"]: _suite_game(cfg)},
            "concurrency": 1,
        }
    )


def _row_plan(
    run: Path, no_skills_run: str | Path | None, merged_run: str | Path | None
) -> tuple[RowPlan, dict[str, Path]]:
    """Every row's checkpoints, and the rows played from another run than ``run`` (its folder)."""
    ck = run / "checkpoints"
    sft, first, best = ck / "iter-0000", ck / "iter-0001", _best(run)
    grpo_ns = _best(Path(no_skills_run).resolve()) if no_skills_run else best
    plan: RowPlan = {
        "base": (None, None),
        "sft_no_skills": (sft, None),
        "sft_first_bank": (sft, first),
        "sft_final_bank": (sft, best),
        "grpo_no_skills": (grpo_ns, None),
        "grpo_first_bank": (best, first),
        "full": (best, best),
    }
    row_runs = {}
    if no_skills_run:
        row_runs["grpo_no_skills"] = Path(no_skills_run).resolve()
    if merged_run:
        merged_best = _best(Path(merged_run).resolve())
        plan[MERGED_ROW[0]] = (merged_best, merged_best)
        row_runs[MERGED_ROW[0]] = Path(merged_run).resolve()
    return plan, row_runs


def _row_agent(
    row: str, game: str, run: Path, adapters: Path | None, bank: Path | None
) -> dict[str, Any]:
    """The harness agent entry of one row: :func:`trained_agent` with that row's folders."""
    options: dict[str, Any] = {"game": game, "run_dir": str(run)}
    if adapters is not None:
        options["checkpoint"] = str(adapters)
    if bank is not None:
        options["bank"] = str(bank)
    return {
        "name": "cosplay_agents.training.evaluate.ablation:trained_agent",
        "label": row,
        "options": options,
    }


def _suite_game(cfg: dict[str, Any]) -> dict[str, Any]:
    """The suite's game entry: the run's evaluation seeds and horizon (and opponents).

    ``cfg["game"]`` is the key the run resolved when it started.
    """
    steps = cfg["derived"]["horizon"]["steps"]
    game: dict[str, Any] = {"seeds": list(cfg["eval_seeds"])}
    if steps is not None:
        game["max_steps"] = int(steps)
    if GAMES[cfg["game"]].multiplayer:  # every seat in turn, against the fixed bots
        game["opponents"] = str(cfg.get("validation_opponents") or "scripted")
        if cfg.get("env_kwargs"):
            game["env_kwargs"] = dict(cfg["env_kwargs"])
    return game


def _cell(values: list[float], bounds: Bounds = (None, None), digits: int = 1) -> str:
    """``mean ± 95% CI half-width``, or ``mean [low, high]`` when clipped to ``bounds``.

    The metric's possible range keeps an interval honest (a win rate of 0 and 100 is
    ``50.0 [0.0, 100.0]``, not ``50.0 ± 635.3``); ``n/a`` without values, the value alone
    for one.
    """
    if not values:
        return "n/a"
    if len(values) < 2:
        return f"{values[0]:.{digits}f}"
    s = t_ci(values, bounds=bounds)
    if s.clipped:
        return f"{s.mean:.{digits}f} [{s.low:.{digits}f}, {s.high:.{digits}f}]"
    return f"{s.mean:.{digits}f} ± {s.half_width:.{digits}f}"


def _records(out_dir: str | Path) -> list[dict[str, Any]]:
    """The ``ok`` harness records under ``out_dir`` (unreadable files are skipped)."""
    out = []
    for path in sorted((Path(out_dir)).rglob("*.json")):
        try:
            rec = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            continue
        if isinstance(rec, dict) and rec.get("status") == "ok" and "agent" in rec:
            out.append(rec)
    return out


def _fallback(records: list[dict[str, Any]]) -> str:
    """The share of the row's own decisions whose reply a rule replaced (``-``: none counted).

    A row played mostly by the fallback says so: its score is the rule's, not the model's.
    """
    fell_back = decisions = 0
    for rec in records:
        counts = own_counts(rec)
        if counts is not None:
            fell_back += int(counts.get("fallbacks", 0))
            decisions += int(counts["decisions"])
    return f"{100.0 * fell_back / decisions:.1f}" if decisions else "-"


def ablation_table(out_dir: str | Path, game: str, note: str = "", merged: bool = False) -> str:
    """Markdown table (rows x game, mean +- 95% CI of the return) from the harness records.

    ``game`` is any name the game table accepts. Avalon and Diplomacy get the paper's
    per-seat breakdown instead: the win rate (%) of the agent per role it was dealt, or its
    final supply centres per power it played, each row against the same fixed opponents
    (named under the table).
    """
    rows = dict(ROWS) | (dict([MERGED_ROW]) if merged else {})
    records = [r for r in _records(out_dir) if r["agent"] in rows]
    spec = game_spec(game)  # resolved here, the public entry; the seat table takes the spec
    if spec.key in ("avalon", "diplomacy"):
        return _seat_table(records, spec, rows, note)
    lines = [f"| Model | {game} | fallback % | n |", "|---|---|---|---|"]
    for row, label in rows.items():
        mine = [r for r in records if r["agent"] == row]
        cell = _cell([float(r["return"]) for r in mine], spec.bounds)
        lines.append(f"| {label} | {cell} | {_fallback(mine)} | {len(mine)} |")
    text = "\n".join(lines) + "\n"
    return text + (f"\n{note}\n" if note else "")


#: What a seat table reads from a record: its column (role or power), and its value there.
SeatReader = Callable[[dict[str, Any]], Any]


def _seat_columns(game: str) -> tuple[list[str], SeatReader, SeatReader]:
    """The columns of ``game``'s seat table and how a record is read: Avalon, else Diplomacy."""
    if game == "avalon":

        def role(rec: dict[str, Any]) -> str:
            return str(rec.get("outcome", {}).get("role", ""))

        def won(rec: dict[str, Any]) -> float:
            return 100.0 * bool(rec.get("outcome", {}).get("won"))

        return list(AVALON_ROLES), role, won

    def power(rec: dict[str, Any]) -> str:
        return str(rec.get("seat", ""))

    def centres(rec: dict[str, Any]) -> float:
        return float(rec.get("outcome", {}).get("centres", rec.get("score") or 0))

    return list(DIPLOMACY_POWERS), power, centres


def _seat_table(
    records: list[dict[str, Any]], spec: GameSpec, rows: dict[str, str], note: str
) -> str:
    """Per-role win rates (Avalon) or per-power supply centres (Diplomacy), rows x seats."""
    game = spec.key
    columns, column, value = _seat_columns(game)
    what = "win rate % per role" if game == "avalon" else "final supply centres per power"
    lines = [
        f"| Model ({game}, {what}) | "
        + " | ".join(c.title() for c in columns)
        + " | fallback % | n |",
        "|---|" + "---|" * (len(columns) + 2),
    ]
    for row, label in rows.items():
        mine = [r for r in records if r["agent"] == row]
        cells = [_cell([value(r) for r in mine if column(r) == c], spec.bounds) for c in columns]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {_fallback(mine)} | {len(mine)} |")
    opponents = sorted({str(o) for r in records for o in (r.get("opponents") or {}).values()})
    text = "\n".join(lines) + "\n"
    text += f"\nOpponents in every other seat: {', '.join(opponents) or 'n/a'}.\n"
    return text + (f"\n{note}\n" if note else "")


def run_ablations(
    run_dir: str | Path,
    no_skills_run: str | Path | None = None,
    log: Callable[[str], None] = print,
    merged_run: str | Path | None = None,
) -> str:
    """Run the rows through the harness into ``RUN_DIR/ablation``; write the table."""
    run = Path(run_dir)
    cfg = json.loads((run / "config.json").read_text())
    out = run / "ablation"
    summary = run_suite(ablation_suite(run, no_skills_run, merged_run), out)
    if summary.failed:
        log(f"{summary.failed} ablation episode(s) failed; see {out}/records")
    note = (
        ""
        if no_skills_run
        else "GRPO w/o Skill: no --no-skills run was given; the co-evolved adapters play "
        "without a bank."
    )
    if not merged_run:
        note += (
            " The merged-LoRA row needs a `coevolve --adapters merged` run "
            "(`cosplay ablations RUN --merged-run MERGED_RUN`)."
        )
    table = ablation_table(out, cfg["game"], note.strip(), merged=bool(merged_run))
    (out / "table.md").write_text(table)
    log(table)
    return table
