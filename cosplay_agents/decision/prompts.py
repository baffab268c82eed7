"""The decision agent's prompts: one for the action, one for choosing among skills.

Both are plain chat messages (a system rule block and one user block) so any backend serves
them, and both end in a one-line answer format the parser reads first (``ACTION: <n>``,
``SKILL: <n>``). Options are numbered 1..K by the prompt itself, because env action names
can contain digits (``rot1_col3``, ``propose 0,2``) and a bare number must mean one thing.

The action prompt holds, in this order: the state summary (with change and urgency), the
current intention, the active skill's protocol with a ``>>`` marker on the current plan step
and the contract literals done and pending, the last few actions with their rewards, the
env's text view (cut to a budget), and the numbered legal actions.

Where the view has one line per legal action (Tetris's placements with their lines, holes and
height; Candy Crush's swaps with the candies they clear; 2048's moves with their merge score),
that line is moved onto the action's numbered entry instead of being shown twice
(:func:`annotate_options`). The prompt keeps every fact of the view, the per-action facts are
no longer lost when a long view is cut, no env-internal id competes with the list number, and
the prompt is shorter: a local model's time per decision is mostly the prompt's prefill.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from cosplay_agents.decision.retrieval import Candidate
from cosplay_agents.decision.state import INTENTION_TAGS
from cosplay_agents.skills.bank import Skill

__all__ = [
    "DEFAULT_VIEW_CHARS",
    "GAME_TITLES",
    "action_messages",
    "annotate_options",
    "intention_messages",
    "numbered",
    "orders_messages",
    "skill_block",
    "skill_messages",
]

#: Readable game names for the system prompt.
GAME_TITLES: dict[str, str] = {
    "2048": "2048",
    "tetris": "Tetris",
    "candy": "Candy Crush",
    "mario": "Super Mario Bros",
    "avalon": "The Resistance: Avalon",
    "diplomacy": "Diplomacy",
}

_TAGS = ", ".join(INTENTION_TAGS)

#: How many characters of the env's text view the action and orders prompts show unless told
#: otherwise (the agent's ``max_view_chars``). Enough for the whole view of the single-player
#: games once :func:`annotate_options` has moved the per-action lines onto the options
#: (Tetris's opening view: 782 characters), while a long view is held to about 670 tokens at
#: the budget's estimate (:func:`~cosplay_agents.decision.budget.approx_tokens`).
DEFAULT_VIEW_CHARS = 2000

#: The view budget of the skill-selection and intention prompts: less than the action
#: prompt's, since they choose a goal, not a move, and the views open with the state they need
#: (the per-action lines come last, where the cut falls).
_GOAL_VIEW_CHARS = 1500


def numbered(options: Sequence[str]) -> str:
    """The options as a 1-based numbered list, one per line."""
    return "\n".join(f"{i}. {o}" for i, o in enumerate(options, 1))


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: max(0, limit - 15)].rstrip() + "\n[...cut...]"


def skill_block(skill: Skill, progress: Mapping[str, Any], max_plan: int = 7) -> str:
    """The active skill as the action prompt shows it: strategy, progress, plan, criteria."""
    proto = skill.protocol
    lines = [f"Active skill: {skill.name} ({skill.skill_id})", f"Strategy: {proto.summary}"]
    steps, limit = progress.get("steps", 0), progress.get("limit", proto.expected_duration)
    done, pending = progress.get("done", []), progress.get("pending", [])
    lines.append(
        f"Progress: step {steps} of about {limit}; effects done {len(done)}/"
        f"{len(done) + len(pending)}" + (f" (pending: {', '.join(pending)})" if pending else "")
    )
    if proto.plan:
        current = int(progress.get("plan_step", 0))
        lines.append("Plan:")
        for i, step in enumerate(proto.plan[:max_plan]):
            lines.append(f"{'>>' if i == current else '  '} {i + 1}. {step}")
    if proto.preconditions:
        lines.append("Preconditions: " + "; ".join(proto.preconditions[:5]))
    if proto.success_criteria:
        lines.append("Done when: " + "; ".join(proto.success_criteria[:5]))
    if proto.abort_criteria:
        lines.append("Abort if: " + "; ".join(proto.abort_criteria[:5]))
    return "\n".join(lines)


#: What may follow an action's name on a view line that describes that action.
_ANNOTATION = re.compile(r"\s*(?::|->|=)")
#: Shown in the view where per-action lines were moved onto the numbered list.
MOVED_NOTE = "  (one line per legal action: shown with the legal actions below)"


def annotate_options(view: str, options: Sequence[str]) -> tuple[str, list[str]]:
    """Move the view's per-action lines onto the options; return (view, option labels).

    A view line describes option ``o`` when, stripped and without a leading integer id, it
    starts with ``o`` followed by ``:``, ``->`` or ``=`` (``rot0_col3: lines 0, new holes 0``,
    ``9 ((1,1),(2,1)) -> 3``, ``up: merges 0, +0 points, 14 empty``); the longest such option
    wins and the first line per option counts. Such lines leave the view (one note marks where they
    were) and the option's label becomes the line from the option's name on. Options without
    a line keep their bare name; a view without such lines is returned unchanged.
    """
    labels = {o: o for o in options}
    described: set[str] = set()
    kept: list[str] = []
    for line in view.splitlines():
        text = line.strip()
        option = _described_option(text, options, described)
        if option is None:
            kept.append(line)
            continue
        body = text[text.index(option) :]
        labels[option] = body
        described.add(option)
        if not kept or kept[-1] != MOVED_NOTE:
            kept.append(MOVED_NOTE)
    if not described:
        return view, list(options)
    return "\n".join(kept), [labels[o] for o in options]


def _described_option(text: str, options: Sequence[str], taken: set[str]) -> str | None:
    """The option ``text`` describes (see :func:`annotate_options`), or None."""
    starts = [text]
    match = re.match(r"^\d+\s+", text)
    if match:
        starts.append(text[match.end() :])
    best = None
    for start in starts:
        for option in options:
            if option in taken or not start.startswith(option):
                continue
            if _ANNOTATION.match(start, len(option)) and (best is None or len(option) > len(best)):
                best = option
    return best


def _recent(history: Sequence[tuple[str, float]]) -> str:
    if not history:
        return "Recent actions: none yet"
    return "Recent actions (action -> reward): " + ", ".join(f"{a} -> {r:+g}" for a, r in history)


def _system(game: str, answer: str) -> str:
    title = GAME_TITLES.get(game, game or "a game")
    return (
        f"You are an expert player of {title}. Read the state and choose well.\n"
        "Answer with exactly two lines:\n"
        f"INTENTION: [TAG] your goal in a few words (TAG is one of {_TAGS})\n"
        f"{answer}\n"
        "Do not repeat an action that just earned nothing more than twice."
    )


def _context(
    summary: str,
    intention: str,
    skill_text: str,
    history: Sequence[tuple[str, float]],
    view: str,
    max_view_chars: int,
) -> list[str]:
    parts = [f"State: {summary}", f"Current intention: {intention or 'none yet'}"]
    if skill_text:
        parts.append(skill_text)
    parts.append(_recent(history))
    if view and max_view_chars > 0:
        parts.append("Game view:\n" + _cut(view, max_view_chars))
    return parts


def action_messages(
    game: str,
    *,
    summary: str,
    intention: str,
    skill_text: str,
    history: Sequence[tuple[str, float]],
    view: str,
    options: Sequence[str],
    max_view_chars: int = DEFAULT_VIEW_CHARS,
    templates: Sequence[str] = (),
) -> list[dict[str, str]]:
    """Messages asking for one action among the numbered ``options``.

    ``templates`` (``"say <message>"``) are free-text forms the game also accepts; they are
    listed after the numbered options with their own instruction.
    """
    answer = "ACTION: <number of the chosen action>"
    if templates:
        answer += " (or a line in one of the free forms below)"
    view, labels = annotate_options(view, options)
    parts = _context(summary, intention, skill_text, history, view, max_view_chars)
    parts.append("Legal actions:\n" + numbered(labels))
    if templates:
        parts.append("Free forms (write the whole line): " + " | ".join(templates))
    parts.append("Your answer:")
    return [
        {"role": "system", "content": _system(game, answer)},
        {"role": "user", "content": "\n\n".join(parts)},
    ]


def orders_messages(
    game: str,
    *,
    summary: str,
    intention: str,
    skill_text: str,
    history: Sequence[tuple[str, float]],
    view: str,
    legal_orders: Mapping[str, Sequence[str]],
    max_view_chars: int = DEFAULT_VIEW_CHARS,
) -> tuple[list[dict[str, str]], list[str]]:
    """Messages asking for one order per unit (Diplomacy), and the numbered order list.

    Orders are numbered across units (1..K), grouped by unit, so ``ACTION: 2, 9, 14`` orders
    three units in one line; the canonical text of each order is accepted as well.
    """
    flat: list[str] = []
    groups = []
    for unit in sorted(legal_orders):
        lines = []
        for order in legal_orders[unit]:
            flat.append(order)
            lines.append(f"  {len(flat)}. {order}")
        groups.append(f"{unit}:\n" + "\n".join(lines))
    answer = "ACTION: <one order number per unit, comma separated>"
    parts = _context(summary, intention, skill_text, history, view, max_view_chars)
    parts.append("Legal orders, by unit (give every unit exactly one):\n" + "\n".join(groups))
    parts.append("Your answer:")
    messages = [
        {"role": "system", "content": _system(game, answer)},
        {"role": "user", "content": "\n\n".join(parts)},
    ]
    return messages, flat


def skill_messages(
    game: str, *, summary: str, intention: str, candidates: Sequence[Candidate], view: str = ""
) -> list[dict[str, str]]:
    """Messages asking which of the numbered candidate skills to follow next."""
    blocks = []
    for i, cand in enumerate(candidates, 1):
        proto = cand.skill.protocol
        plan = "; ".join(proto.plan[:4]) or "no plan recorded"
        blocks.append(
            f"{i}. {cand.skill.name}\n   Strategy: {proto.summary}\n   Plan: {plan}\n"
            f"   Confidence: {cand.confidence:.2f}"
        )
    title = GAME_TITLES.get(game, game or "a game")
    system = (
        f"You choose the next strategy (skill) for a {title} player.\n"
        "Answer with exactly two lines:\nREASONING: one short sentence\nSKILL: <number>"
    )
    parts = [f"State: {summary}", f"Current intention: {intention or 'none yet'}"]
    if view:
        parts.append("Game view:\n" + _cut(view, _GOAL_VIEW_CHARS))
    parts += ["Candidate skills:\n" + "\n".join(blocks), "Your answer:"]
    return [
        {"role": "system", "content": system},
        {"role": "user", "content": "\n\n".join(parts)},
    ]


def intention_messages(game: str, *, summary: str, view: str) -> list[dict[str, str]]:
    """Messages asking only for the intention (the paper's separate base-model call)."""
    title = GAME_TITLES.get(game, game or "a game")
    system = (
        f"You are an expert player of {title}. State your immediate goal as one line:\n"
        f"INTENTION: [TAG] a phrase of at most 15 words\nTAG is one of {_TAGS}."
    )
    user = f"State: {summary}\n\nGame view:\n{_cut(view, _GOAL_VIEW_CHARS)}\n\nYour answer:"
    return [{"role": "system", "content": system}, {"role": "user", "content": user}]
