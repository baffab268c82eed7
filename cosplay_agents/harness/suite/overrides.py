"""Command-line flags that change a suite's agents' and opponents' options.

``--llm`` / ``--base-url`` set the options of the agents under test, ``--opponent-llm`` /
``--opponent-base-url`` those of the agent in the other seats. Both go through
:func:`merge_options`, so the same rules hold on both sides: another backend drops the old
backend's settings (its URL, key variable and specific options such as the fake server's
script) but keeps those that mean the same on any HTTP backend (timeout, retries, headers,
concurrency) when the new one talks HTTP too; the merged table is checked by the agent's own
check, and an error names the flag (``--opponent-llm: ...``) rather than a key the user never
wrote.

``--llm`` also renames the rows it moves to another backend (:func:`label_llm_rows`), with
labels built from the rows' fields by :func:`~cosplay_agents.harness.suite.entries.agent_label`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from cosplay_agents.decision.checkpoints import AGENT_KEYS as CHECKPOINT_OPTIONS
from cosplay_agents.harness.agents import OptionError, check_agent_options
from cosplay_agents.harness.games import game_spec
from cosplay_agents.harness.opponents import OpponentSpec
from cosplay_agents.harness.secrets import find_secret
from cosplay_agents.harness.suite.entries import NO_KEYS, AgentEntry, GameEntry, agent_label
from cosplay_agents.harness.suite.fields import fail
from cosplay_agents.llm import GENERIC_HTTP_OPTIONS, is_http_spec

__all__ = [
    "BACKEND_SETTINGS",
    "DEFAULT_LLM",
    "label_checkpoint_rows",
    "label_llm_rows",
    "merge_options",
    "option_flag",
    "override_opponents",
]

#: The backend of an agent entry whose options name no ``llm`` (the decision agent's default).
DEFAULT_LLM = "smollm2"
#: Agent options that configure a backend (a checkpoint's adapters belong to one base model);
#: an ``llm`` naming another backend drops them.
BACKEND_SETTINGS = ("base_url", "api_key_env", "backend_options", "checkpoint")
#: Agent options for any HTTP backend; kept when the new ``llm`` talks HTTP too.
HTTP_SETTINGS = ("llm_timeout", "llm_retries")


def _kept_settings(options: Mapping[str, Any], new_llm: Any) -> dict[str, Any]:
    """The backend settings of ``options`` that still apply after ``llm`` becomes ``new_llm``."""
    old_llm = options.get("llm", DEFAULT_LLM)
    http = all(isinstance(s, str) and is_http_spec(s) for s in (old_llm, new_llm))
    if not http:
        return {}
    kept = {k: options[k] for k in HTTP_SETTINGS if k in options}
    backend = options.get("backend_options")
    generic = {k: v for k, v in (backend or {}).items() if k in GENERIC_HTTP_OPTIONS}
    if isinstance(backend, Mapping) and generic:
        kept["backend_options"] = generic
    return kept


def option_flag(prefix: str, key: str) -> str:
    """The command-line flag that sets option ``key`` (``--opponent-base-url``)."""
    return f"--{prefix}{key.replace('_', '-')}"


def merge_options(
    name: str, options: Mapping[str, Any], extra: Mapping[str, Any], prefix: str, where: str
) -> dict[str, Any]:
    """``options`` of agent ``name`` updated with the flags' ``extra``, then checked.

    ``prefix`` is the flags' (``""`` for ``--llm``, ``"opponent-"``); ``where`` names the
    entry, for an error in an option the flags did not set.

    Raises:
        SuiteError: an option is invalid, naming its flag (or ``where.options.KEY``).
    """
    found = find_secret(dict(extra))
    if found is not None:
        key = found[0].split(".")[0].split("[")[0]
        raise fail(option_flag(prefix, key), f"{found[1]}; {NO_KEYS}")
    merged = dict(options)
    if "llm" in extra and extra["llm"] != merged.get("llm"):
        # another backend: the entry's settings of the old one do not apply, bar generic ones
        kept = _kept_settings(merged, extra["llm"])
        for key in (*BACKEND_SETTINGS, *HTTP_SETTINGS):
            merged.pop(key, None)
        merged.update(kept)
    if "checkpoint" in extra and extra["checkpoint"] != merged.get("checkpoint"):
        # a trained agent brings the options it was trained with; the entry's give way
        for key in CHECKPOINT_OPTIONS:
            merged.pop(key, None)
    merged.update(extra)
    try:
        check_agent_options(name, merged)
    except OptionError as exc:
        if exc.key not in extra:
            raise fail(f"{where}.options.{exc.key}", exc.message) from None
        message = exc.message
        if prefix == "opponent-" and "takes no options" in message:
            message += "; these flags need an LLM opponent, e.g. --opponents cosplay"
        raise fail(option_flag(prefix, exc.key), message) from None
    return merged


def override_opponents(
    games: tuple[GameEntry, ...], opponents: OpponentSpec | None, extra: Mapping[str, Any]
) -> tuple[GameEntry, ...]:
    """``games`` with ``--opponents`` and the ``--opponent-*`` flags applied.

    Only multi-player games have opponents. ``opponents`` replaces each one's; a bare name
    equal to the game's own keeps the game's options (as ``--agents NAME`` keeps the suite's
    entry). ``extra`` then merges into each; the label is recomputed, since a label written
    for the old options would misname the new opponent.

    Raises:
        SuiteError: ``extra`` is given but no game has opponents, or an option is invalid.
    """
    entries, multi = [], 0
    for entry in games:
        if not game_spec(entry.game).multiplayer:
            entries.append(entry)
            continue
        multi += 1
        current = entry.opponents
        if opponents is not None and (opponents.name != current.name or opponents.options):
            current = opponents
        if extra:
            where = f"games.{entry.game}.opponents"
            options = merge_options(current.name, current.options, extra, "opponent-", where)
            current = OpponentSpec(current.name, options)
        entries.append(replace(entry, opponents=current))
    if extra and not multi:
        flags = ", ".join(option_flag("opponent-", k) for k in extra)
        raise fail(flags, "the suite has no multi-player game (avalon, diplomacy) to seat them")
    return tuple(entries)


def label_llm_rows(
    agents: tuple[AgentEntry, ...], loaded: tuple[AgentEntry, ...], llm: str
) -> tuple[AgentEntry, ...]:
    """``agents`` with each cosplay row that ``--llm`` moved to another backend named for it.

    ``loaded`` are the suite's rows before the overrides, which say each row's own backend. A
    preset's label names that backend ("cosplay (fake LLM)"); a row run on another must say
    which, or a table would credit the preset's backend with another model's results, so a
    moved row is relabelled from its fields (``"cosplay (openai:m; reduced: 1 episode, 10
    steps)"``). Should two rows then share a label, every renamed row keeps its old label
    tagged with the backend instead (``"cosplay (fake LLM) [openai:m]"``).
    """
    before = {entry.label: entry.options.get("llm", DEFAULT_LLM) for entry in loaded}
    renamed = tuple(
        replace(entry, label=_llm_label(entry, llm))
        if entry.name == "cosplay" and before.get(entry.label, DEFAULT_LLM) != llm
        else entry
        for entry in agents
    )
    labels = [entry.label for entry in renamed]
    if len(set(labels)) == len(labels):
        return renamed
    return tuple(
        new if new.label == old.label else replace(new, label=f"{old.label} [{llm}]")
        for new, old in zip(renamed, agents, strict=True)
    )


def label_checkpoint_rows(
    agents: tuple[AgentEntry, ...], loaded: tuple[AgentEntry, ...], checkpoint: str
) -> tuple[AgentEntry, ...]:
    """``agents`` with each cosplay row that ``--checkpoint`` gave a new checkpoint named for it.

    As :func:`label_llm_rows` does for a backend: a row that plays a trained agent must not
    keep the label of the suite's untrained one (``"cosplay (smollm2 + checkpoint tetris)"``).
    """
    before = {entry.label: entry.options.get("checkpoint") for entry in loaded}
    name = Path(checkpoint).name
    return tuple(
        replace(
            entry,
            label=agent_label(
                entry.name,
                llm=f"{entry.options.get('llm', DEFAULT_LLM)} + checkpoint {name}",
                episodes=entry.episodes,
                max_steps=entry.max_steps,
            ),
        )
        if entry.name == "cosplay" and before.get(entry.label) != checkpoint
        else entry
        for entry in agents
    )


def _llm_label(entry: AgentEntry, llm: str) -> str:
    """The label of ``entry`` run on backend ``llm``: its name, the backend and its budget."""
    return agent_label(entry.name, llm=llm, episodes=entry.episodes, max_steps=entry.max_steps)
