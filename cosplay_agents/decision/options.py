"""The decision as a choice among lettered options: what the model reads and how it is read.

With ``SkillAgent(decide="option")`` the action is not a generated reply but the model's
next-token distribution over option letters (``A``, ``B``, ...) after one short prompt, so
nothing can fail to parse and the same distribution is what SFT and GRPO train
(:mod:`cosplay_agents.training.optim.choice`). The prompt is built here, once, for play and
for training alike:

* **One option per distinct effect.** Where the env describes each legal action's immediate
  effect (``info["action_effects"]``, computed by its rules and documented on its env card),
  an option is printed as that effect (``A: 0, 0, 5`` under the header ``Options (lines, new
  holes, height):``), and legal actions whose effects are identical are merged into one
  option, played by the first of them in ``valid_actions`` order: the model could not tell
  them apart, so a label between them would be noise. Without effects, each legal action is
  an option named as the env names it. In the games of :data:`NAMED_ACTIONS` the name means
  something without the board (a 2048 slide's direction decides where the big tiles go, which
  no effect number says), so there every legal action is its own option, named, with its
  effect beside it (``A: left; 1, 4, 9``).
* **No position to learn.** The options' order is shuffled per decision with the agent's own
  seeded generator: a model that learned "pick A" (the base model's habit) or "pick the last"
  gains nothing, and training examples built with another generator shuffle the same way.
* **Short.** The score and the game's first summary fields (:data:`STATE_FIELDS` of them),
  the intention and the active skill's line, then the options; the fixed instructions are
  the system message, which every prompt shares (the prefix cache keeps it). About 100-200
  tokens, against ~900 for the reply prompt's full view: the cost of a decision and of an SFT
  example grows with it (``benchmarks/choice_cost.py`` prints both).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosplay_agents.core.policy import legal_action_ids
from cosplay_agents.llm.options import OPTION_LABELS

__all__ = [
    "OPTION_SYSTEM",
    "NAMED_ACTIONS",
    "STATE_FIELDS",
    "OptionList",
    "build_options",
    "effect_columns",
    "option_messages",
    "option_prompt",
]

OPTION_SYSTEM = (
    "You play a game. Each option is one legal move and what it would do. "
    "Answer with the letter of the best option."
)

#: Games whose action names carry what the effects do not (a direction): options are not
#: merged there, and each shows its name (:func:`build_options`).
NAMED_ACTIONS: frozenset[str] = frozenset({"2048"})

#: How many ``|``-separated fields of the state summary's first line the prompt keeps: the
#: score and the game's two lead predicates (``decision.state.GAME_KEYS``: Tetris stack
#: height and holes, 2048 largest tile and empty cells). The rest of the summary repeats what
#: the options print, at ~100 tokens a decision.
STATE_FIELDS: int = 3


@dataclass(frozen=True)
class OptionList:
    """The options of one decision, in the order the prompt shows them.

    Attributes:
        labels: the letter of each option (``A``, ``B``, ...).
        actions: the env action each option plays.
        names: the name (``valid_actions`` entry) of the action each option plays.
        effects: each option's printed effect, or None where the env gives none.
        members: every legal action name merged into each option (its own name first).
        named: the prompt shows each option's name beside its effect (no merging).
    """

    labels: tuple[str, ...]
    actions: tuple[Any, ...]
    names: tuple[str, ...]
    effects: tuple[Mapping[str, int] | None, ...]
    members: tuple[tuple[str, ...], ...]
    named: bool = False

    def __len__(self) -> int:
        return len(self.labels)

    def index_of(self, name: str) -> int:
        """The option that plays or merges the legal action ``name``."""
        for k, group in enumerate(self.members):
            if name in group:
                return k
        raise KeyError(f"{name!r} is not among the options' actions")


def effect_columns(effects: Sequence[Mapping[str, int] | None]) -> tuple[str, ...] | None:
    """The effect keys every option shares, in order, or None where any option lacks them.

    Printed once as the options' header (``Options (lines, new holes, height):``) so each
    option line is only its numbers (``A: 0, 1, 4``): about half the tokens of naming every
    number on every line, for the same information.
    """
    if not effects or any(effect is None for effect in effects):
        return None
    keys = tuple(effects[0])  # type: ignore[arg-type]
    if any(tuple(effect) != keys for effect in effects):  # type: ignore[arg-type]
        return None
    return keys


def build_options(
    valid_actions: Sequence[str],
    actions: Sequence[Any],
    effects: Mapping[str, Mapping[str, int]] | None,
    rng: np.random.Generator | None,
    *,
    named: bool = False,
) -> OptionList:
    """Merge legal actions with identical effects, then shuffle the options with ``rng``.

    Args:
        valid_actions: the legal actions' names (``info["valid_actions"]``).
        actions: the env action of each name, in the same order.
        effects: ``info["action_effects"]`` (name -> effect), or None to list every action.
        rng: the generator that orders the options; None keeps ``valid_actions`` order.
        named: every action is its own option, shown with its name (:data:`NAMED_ACTIONS`).
    """
    if len(valid_actions) != len(actions):
        raise ValueError(
            f"valid_actions and actions differ in length ({len(valid_actions)} vs {len(actions)})"
        )
    if not valid_actions:
        raise ValueError("a decision needs at least one legal action")
    groups: dict[Any, list[int]] = {}
    for k, name in enumerate(valid_actions):
        effect = effects.get(name) if effects is not None else None
        key = (
            tuple(sorted(effect.items())) if effect is not None and not named else ("action", name)
        )
        groups.setdefault(key, []).append(k)
    merged = list(groups.values())
    if len(merged) > len(OPTION_LABELS):
        raise ValueError(f"{len(merged)} options, more than the {len(OPTION_LABELS)} labels")
    order = rng.permutation(len(merged)) if rng is not None else np.arange(len(merged))
    picked = [merged[int(i)] for i in order]
    first = [group[0] for group in picked]
    return OptionList(
        labels=OPTION_LABELS[: len(picked)],
        actions=tuple(actions[k] for k in first),
        names=tuple(str(valid_actions[k]) for k in first),
        effects=tuple(
            effects.get(valid_actions[k]) if effects is not None else None for k in first
        ),
        members=tuple(tuple(str(valid_actions[k]) for k in group) for group in picked),
        named=named,
    )


def option_messages(
    game: str,
    options: OptionList,
    *,
    summary: str = "",
    intention: str = "",
    skill_text: str = "",
) -> list[dict[str, str]]:
    """The option prompt: the state, the intention, the skill, then one line per option.

    The state is the first :data:`STATE_FIELDS` fields of the summary's first line: its
    ``changed:`` line is left out, since each option already says what that move would
    change, and it would make every prompt differ from its predecessor early (the prefix
    cache reuses what consecutive prompts share).
    """
    lines = [f"Game: {game}."]
    first = summary.splitlines()[0] if summary else ""
    state = " | ".join(first.split(" | ")[:STATE_FIELDS]) if first else ""
    if state:
        lines.append(f"State: {state}")
    if intention:
        lines.append(f"Intention: {intention}")
    if skill_text:
        lines.append(skill_text.strip())
    columns = effect_columns(options.effects)
    if columns is None:
        lines.append("Options:")
        pairs = zip(options.labels, options.names, strict=True)
        lines += [f"{label}: {name}" for label, name in pairs]
    else:
        header = ", ".join(key.replace("_", " ") for key in columns)
        lines.append(f"Options (move; {header}):" if options.named else f"Options ({header}):")
        rows = zip(options.labels, options.names, options.effects, strict=True)
        for label, name, effect in rows:
            numbers = ", ".join(str(effect[key]) for key in columns)  # type: ignore[index]
            lines.append(f"{label}: {name}; {numbers}" if options.named else f"{label}: {numbers}")
    return [
        {"role": "system", "content": OPTION_SYSTEM},
        {"role": "user", "content": "\n".join(lines)},
    ]


def option_prompt(
    game: str,
    observation: Any,
    info: Mapping[str, Any],
    rng: np.random.Generator | None,
    *,
    summary: str = "",
    intention: str = "",
    skill_text: str = "",
) -> tuple[list[dict[str, str]], OptionList]:
    """The option prompt of one state of a Discrete game, and its options.

    The one builder of what the model reads in ``decide="option"``: the agent calls it to play,
    training calls it to label states the agent would see, so the two cannot drift apart.
    """
    if not (isinstance(observation, Mapping) and "action_mask" in observation):
        raise ValueError(
            f"an option prompt needs an action_mask (a Discrete game); {game} has none"
        )
    ids = [int(i) for i in legal_action_ids(observation)]
    valid = [str(v) for v in info.get("valid_actions") or []]
    names = valid if len(valid) == len(ids) else [str(i) for i in ids]
    effects = info.get("action_effects")
    effects = effects if isinstance(effects, Mapping) else None
    options = build_options(names, ids, effects, rng, named=game in NAMED_ACTIONS)
    messages = option_messages(
        game, options, summary=summary, intention=intention, skill_text=skill_text
    )
    return messages, options
