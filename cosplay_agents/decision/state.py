"""The decision agent's compact state summary and intention tags (COS-PLAY section 4.1).

The agent does not re-read the whole board to decide whether its skill still applies; it keeps
a short, deterministic ``key=value | ...`` summary built from the env's predicates (the same
symbolic facts the skill bank learns contracts over), the change against the previous summary,
and urgency notes. The summary is the retrieval query's core and the first block of every
prompt, so it is capped in length and stable in key order: two calls on the same state give
the same bytes.

An *intention* is the paper's ``"[TAG] phrase"``: one of :data:`INTENTION_TAGS` and a few
words. The model states it in its reply (see :mod:`cosplay_agents.decision.prompts`);
:func:`rule_intention` gives a deterministic one from the predicates when the model did not (or
when the agent runs with ``intention="rules"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from cosplay_agents.decision.conditions import Predicates

__all__ = [
    "GAME_KEYS",
    "INTENTION_TAGS",
    "StateSummary",
    "detect_game",
    "format_intention",
    "rule_intention",
    "summarize",
    "tag_of",
    "urgency",
]

#: The paper's intention-tag vocabulary, in its order.
INTENTION_TAGS: tuple[str, ...] = (
    "SETUP",
    "CLEAR",
    "MERGE",
    "ATTACK",
    "DEFEND",
    "NAVIGATE",
    "POSITION",
    "COLLECT",
    "BUILD",
    "SURVIVE",
    "OPTIMIZE",
    "EXPLORE",
    "EXECUTE",
)

#: Predicates that lead each game's summary (the rest follow in sorted order).
GAME_KEYS: dict[str, tuple[str, ...]] = {
    "2048": ("max_tile", "empty_cells", "merges_available", "max_tile_in_corner", "legal_moves"),
    "tetris": ("stack_height", "holes", "current_piece", "next_piece", "best_lines", "surface"),
    "candy": ("moves_left_bucket", "matching_swaps", "best_clear", "big_match_available"),
    "mario": ("progress_bucket", "enemy_ahead", "gap_ahead", "pipe_ahead", "on_ground", "power"),
    "avalon": ("phase", "role", "side", "quest", "quests_won", "quests_lost", "is_leader"),
    "diplomacy": ("phase_type", "year", "centres", "units", "threatened_home_centres"),
}

# Distinctive predicates that tell which game a state comes from (for agents built game-less).
_SIGNATURES: tuple[tuple[str, str], ...] = (
    ("max_tile", "2048"),
    ("stack_height", "tetris"),
    ("matching_swaps", "candy"),
    ("gap_ahead", "mario"),
    ("quests_won", "avalon"),
    ("home_centres_held", "diplomacy"),
)


def detect_game(predicates: Predicates) -> str:
    """The game key a predicate dict belongs to, or ``""`` if none is recognised."""
    for key, game in _SIGNATURES:
        if key in predicates:
            return game
    return ""


def _fmt(value: bool | int | str) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    return str(value)


def urgency(game: str, p: Predicates) -> tuple[str, ...]:
    """Danger notes for the state (the reference code's urgency rules, made per game)."""
    notes: list[str] = []

    def num(key: str, default: int = 0) -> int:
        value = p.get(key, default)
        return value if isinstance(value, int) and not isinstance(value, bool) else default

    if game == "2048" and "empty_cells" in p and num("empty_cells") < 3:
        notes.append("board nearly full: keep merges available")
    elif game == "tetris":
        if num("stack_height") > 14:
            notes.append("stack is high: clear lines now")
        if num("holes") > 25:
            notes.append("many holes: dig them out")
    elif game == "candy" and p.get("moves_left_bucket") in ("few", "last"):
        notes.append("few moves left: take the biggest clear")
    elif game == "avalon" and num("rejections_in_a_row") >= 3:
        notes.append("one more rejection streak loses the quest for good")
    elif game == "diplomacy" and num("threatened_home_centres") > 0:
        notes.append("home centres threatened: defend them")
    elif game == "mario" and p.get("enemy_ahead") is True:
        notes.append("enemy ahead: jump or stomp")
    return tuple(notes)


@dataclass(frozen=True)
class StateSummary:
    """One compact view of the state.

    Attributes:
        game: the game key.
        fields: ordered ``(key, value)`` pairs (the game's lead keys first).
        delta: ``key: old->new`` for every field that changed since the previous summary.
        urgent: urgency notes.
        text: the rendered summary (``key=value | ...``, then delta and urgency), capped.
    """

    game: str
    fields: tuple[tuple[str, bool | int | str], ...]
    delta: tuple[str, ...] = ()
    urgent: tuple[str, ...] = ()
    text: str = ""
    values: dict[str, bool | int | str] = field(default_factory=dict, compare=False)

    def __str__(self) -> str:
        return self.text


def summarize(
    game: str,
    predicates: Predicates,
    previous: StateSummary | None = None,
    *,
    score: float | int | None = None,
    max_chars: int = 400,
) -> StateSummary:
    """Build the summary of ``predicates`` (and the change since ``previous``).

    Args:
        game: the game key (``""``: detected from the predicates).
        predicates: the env's ``info["predicates"]``.
        previous: the last summary, for the delta (None at the start of an episode).
        score: the native score, shown first when given.
        max_chars: cap on the rendered text; fields beyond it are dropped, never cut mid-way.
    """
    game = game or detect_game(predicates)
    lead = [k for k in GAME_KEYS.get(game, ()) if k in predicates]
    rest = sorted(k for k in predicates if k not in lead)
    fields = tuple((k, predicates[k]) for k in lead + rest)
    values = dict(fields)
    delta: list[str] = []
    if previous is not None:
        for key, value in fields:
            old = previous.values.get(key)
            if key in previous.values and (old != value or type(old) is not type(value)):
                delta.append(f"{key}: {_fmt(old)}->{_fmt(value)}")  # type: ignore[arg-type]
    urgent = urgency(game, predicates)
    parts = [] if score is None else [f"score={score:g}"]
    parts += [f"{k}={_fmt(v)}" for k, v in fields]
    text = ""
    for part in parts:
        candidate = part if not text else f"{text} | {part}"
        if len(candidate) > max_chars:
            break
        text = candidate
    tail = ""
    if delta:
        tail += "\nchanged: " + ", ".join(delta[:8])
    if urgent:
        tail += "\nURGENT: " + "; ".join(urgent)
    return StateSummary(game, fields, tuple(delta), urgent, text + tail, values)


def format_intention(tag: str, phrase: str) -> str:
    """``"[TAG] phrase"``, with the phrase cut to 15 words (the paper's limit)."""
    words = phrase.split()[:15]
    return f"[{tag}] {' '.join(words)}".strip()


def rule_intention(game: str, p: Predicates) -> str:
    """A deterministic intention from the predicates: what a careful player would aim at now."""

    def num(key: str) -> int:
        value = p.get(key, 0)
        return value if isinstance(value, int) and not isinstance(value, bool) else 0

    if game == "2048":
        if "empty_cells" in p and num("empty_cells") < 3:
            return format_intention("SURVIVE", "free cells before the board locks")
        if p.get("merges_available"):
            return format_intention("MERGE", "combine equal tiles toward the corner")
        return format_intention("POSITION", "keep the largest tile in a corner")
    if game == "tetris":
        if num("stack_height") > 14:
            return format_intention("SURVIVE", "lower the stack before it tops out")
        if p.get("can_clear_line"):
            return format_intention("CLEAR", "complete and clear lines")
        if num("holes") > 0:
            return format_intention("DEFEND", "avoid new holes and uncover old ones")
        return format_intention("BUILD", "stack flat and keep a well open")
    if game == "candy":
        if p.get("moves_left_bucket") in ("few", "last"):
            return format_intention("OPTIMIZE", "take the biggest clear with few moves left")
        if p.get("big_match_available"):
            return format_intention("CLEAR", "make the large match available now")
        return format_intention("SETUP", "set up cascades for later moves")
    if game == "mario":
        if p.get("enemy_ahead") is True:
            return format_intention("ATTACK", "stomp or jump over the enemy ahead")
        if p.get("gap_ahead") is True:
            return format_intention("NAVIGATE", "jump the gap ahead")
        return format_intention("NAVIGATE", "run right toward the flag")
    if game == "avalon":
        phase = str(p.get("phase", ""))
        evil = p.get("side") == "evil"
        if phase == "proposal":
            return format_intention("BUILD", "propose a team I can trust")
        if phase in ("vote", "quest"):
            tag = "ATTACK" if evil else "DEFEND"
            return format_intention(tag, f"{phase} to help the {'evil' if evil else 'good'} side")
        if phase == "assassination":
            return format_intention("EXECUTE", "name the player who acts like Merlin")
        return format_intention("EXPLORE", "learn who is on which side")
    if game == "diplomacy":
        if num("threatened_home_centres") > 0:
            return format_intention("DEFEND", "hold the threatened home centres")
        if num("builds_pending") > 0:
            return format_intention("BUILD", "build units in free home centres")
        return format_intention("ATTACK", "take neutral and weak neighbour centres")
    return format_intention("EXPLORE", "find out what works")


def tag_of(intention: str) -> str:
    """The tag of ``"[TAG] phrase"`` (``""`` if it has none)."""
    text = intention.strip()
    if text.startswith("[") and "]" in text:
        return text[1 : text.index("]")].strip().upper()
    return ""
