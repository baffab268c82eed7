"""Pure text helpers for the Diplomacy environment: orders, messages, predicates, rendering.

The adjudication belongs to the ``diplomacy`` engine (an optional, AGPLv3 dependency), so this
module holds everything around it that is ours and can be tested without it: tidying the many
ways people and LLMs spell an order, parsing negotiation messages, computing the per-power
predicates, and rendering a power's view as the text an LLM reads. Every input is a plain dict
or list (what the adapter copies out of the engine, sorted); nothing here imports the engine.
"""

from __future__ import annotations

import re
import string
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = [
    "AGENTS",
    "GLOBAL",
    "MAX_MESSAGES_PER_TURN",
    "MAX_MESSAGE_CHARS",
    "PASS",
    "POWERS",
    "VICTORY_CENTRES",
    "clean_text",
    "message_templates",
    "normalise_order",
    "order_lines",
    "parse_messages",
    "plausible_order",
    "render_board",
    "render_orders",
    "render_view",
    "shared_board",
    "unit_location",
    "visible_messages",
]

#: The seven great powers, as the engine names them, in the engine's (alphabetical) order.
POWERS: tuple[str, ...] = (
    "AUSTRIA",
    "ENGLAND",
    "FRANCE",
    "GERMANY",
    "ITALY",
    "RUSSIA",
    "TURKEY",
)
#: PettingZoo agent names: the powers in lower case.
AGENTS: tuple[str, ...] = tuple(p.lower() for p in POWERS)
#: Recipient name of a message that every power receives.
GLOBAL = "ALL"
#: The action that sends no message (negotiation) or that leaves every unit holding (orders).
PASS = "PASS"
#: Supply centres needed for a solo win; the reward divides centres by this.
VICTORY_CENTRES = 18
#: Messages kept from one negotiation action; further lines are dropped and reported.
MAX_MESSAGES_PER_TURN = 8
#: Longest message body kept; longer bodies are cut (and the cut is reported).
MAX_MESSAGE_CHARS = 500

# Words an LLM writes for the engine's one-letter order codes.
_WORDS = {
    "ARMY": "A",
    "FLEET": "F",
    "HOLD": "H",
    "HOLDS": "H",
    "SUPPORT": "S",
    "SUPPORTS": "S",
    "CONVOY": "C",
    "CONVOYS": "C",
    "MOVE": "-",
    "MOVES": "-",
    "TO": "-",
    "RETREAT": "R",
    "RETREATS": "R",
    "BUILD": "B",
    "BUILDS": "B",
    "DISBAND": "D",
    "DISBANDS": "D",
}
_ARROW = re.compile(r"\s*(?:->|=>|-->|\u2192|\u2013|\u2014|-)\s*")
_BULLET = re.compile(r"^\s*(?:[-*\u2022]|\d+[.)]|\[\d+\])\s+")
_COAST = re.compile(r"\b([A-Z]{3})\s*[(/]\s*([NESW]C)(?:\s*\))?")
_PLAUSIBLE = re.compile(r"^(?:[AF] [A-Z]{3}(?:/[NESW]C)?(?: [A-Z0-9/-]+)*|WAIVE)$")
_UNPRINTABLE = re.compile(f"[^{re.escape(string.printable)}]")
_ORDER_SEPARATORS = re.compile(r"[\n\r;\x0b\x0c]+")
_RARE_SEPARATORS = re.compile(r"[\r;\x0b\x0c]")  # absent, plain newlines suffice
_MESSAGE_SEPARATORS = re.compile(r"[\n\r\x0b\x0c]+")
_MESSAGE = re.compile(r"^\s*to\s+([A-Za-z]+)\s*:\s*(.*)$", re.IGNORECASE)


def order_lines(action: str) -> list[str]:
    """Split a text action into its non-empty lines (``;`` also separates orders)."""
    parts = (
        _ORDER_SEPARATORS.split(action) if _RARE_SEPARATORS.search(action) else action.split("\n")
    )
    return [p.strip() for p in parts if p and not p.isspace()]


def normalise_order(line: str) -> str:
    """Tidy one order into the engine's spelling as far as is possible without the map.

    Upper-cases, drops list bullets and trailing full stops, turns arrows and spelled-out words
    (``army``, ``supports``, ``move to``) into the engine's codes and spaces them out, and
    writes coasts as ``STP/SC``. Province aliases (``MID`` for ``MAO``) are left to the
    engine, which the adapter asks when this spelling is not a legal order as it stands.
    """
    text = _BULLET.sub("", line.strip()).upper().rstrip(".!,")
    text = _COAST.sub(r"\1/\2", text)
    text = _ARROW.sub(" - ", text)
    words = [_WORDS.get(w, w) for w in text.split()]
    collapsed: list[str] = []
    for word in words:
        if word == "-" and collapsed and collapsed[-1] == "-":
            continue  # "MOVE TO" -> "- -" -> "-"
        collapsed.append(word)
    if len(collapsed) == 3 and collapsed[0] in ("B", "D") and collapsed[1] in ("A", "F"):
        collapsed = [collapsed[1], collapsed[2], collapsed[0]]  # "build army PAR" -> "A PAR B"
    return " ".join(collapsed)


def plausible_order(order: str) -> bool:
    """Whether a normalised line has the shape of an order (unit type, province, tokens).

    Only such lines are passed to the engine's parser, which raises ``IndexError`` on some
    fragments (``"A 1 - 2"``); everything else is rejected before it gets there.
    """
    return len(order) <= 64 and _PLAUSIBLE.match(order) is not None


def unit_location(unit: str) -> str:
    """Province of a unit string without its coast: ``"F STP/SC"`` -> ``"STP"``."""
    return unit.split()[-1][:3]


def message_templates(sender: str, active: Sequence[str]) -> list[str]:
    """Canonical negotiation actions for ``sender``: ``PASS`` and one template per recipient.

    ``<message>`` stands for free text: the whole line after the colon is delivered.
    """
    others = [f"to {p}: <message>" for p in sorted(active) if p != sender]
    return [PASS, f"to {GLOBAL}: <message>", *others]


def parse_messages(
    action: str, sender: str, recipients: Sequence[str], round_index: int, phase: str
) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """Parse a negotiation action into messages and rejected lines.

    Each line ``to POWER: text`` is a private message and ``to ALL: text`` a global one.
    ``PASS`` and empty actions send nothing. Lines without that prefix, to an unknown,
    eliminated or own power, with an empty body, or beyond :data:`MAX_MESSAGES_PER_TURN` are
    dropped with a reason; bodies longer than :data:`MAX_MESSAGE_CHARS` are cut.

    Returns:
        ``(messages, rejected)``: messages as ``{"phase", "round", "sender", "recipient",
        "text"}`` dicts in the order written, rejections as ``{"line", "reason"}``.
    """
    messages: list[dict[str, Any]] = []
    rejected: list[dict[str, str]] = []
    allowed = set(recipients) - {sender}
    for line in (x for x in _MESSAGE_SEPARATORS.split(action) if x.strip()):
        if line.strip().upper() == PASS:
            continue
        match = _MESSAGE.match(line)
        if match is None:
            rejected.append({"line": line, "reason": "not a message: write 'to POWER: text'"})
            continue
        recipient, body = match.group(1).upper(), clean_text(match.group(2).strip(), 10**6)
        if recipient not in allowed and recipient != GLOBAL:
            reason = "cannot message yourself" if recipient == sender else "unknown recipient"
            rejected.append({"line": line, "reason": f"{reason} {recipient}"})
        elif not body:
            rejected.append({"line": line, "reason": "empty message"})
        elif len(messages) >= MAX_MESSAGES_PER_TURN:
            rejected.append({"line": line, "reason": "too many messages this turn"})
        else:
            if len(body) > MAX_MESSAGE_CHARS:
                rejected.append({"line": line[:80], "reason": "message cut to 500 characters"})
                body = body[:MAX_MESSAGE_CHARS]
            messages.append(
                {
                    "phase": phase,
                    "round": round_index,
                    "sender": sender,
                    "recipient": recipient,
                    "text": body,
                }
            )
    return messages, rejected


def visible_messages(messages: Sequence[Mapping[str, Any]], power: str) -> list[Mapping[str, Any]]:
    """Messages ``power`` may read: global ones and private ones it sent or received."""
    return [
        m
        for m in messages
        if m["recipient"] == GLOBAL or m["recipient"] == power or m["sender"] == power
    ]


def _wrap(prefix: str, items: Sequence[str], width: int = 96) -> list[str]:
    """Lay ``items`` out after ``prefix``, two apart, on as many indented lines as needed.

    A line holds at least one item, however long.
    """
    lines: list[str] = []
    line: list[str] = []
    lead, used = prefix, len(prefix)
    for item in items:
        if line and used + len(item) + 2 > width:
            lines.append(lead + "  ".join(line))
            lead, line, used = " " * len(prefix), [], len(prefix)
        line.append(item)
        used += len(item) + 2
    lines.append((lead + "  ".join(line)).rstrip())
    return lines


def render_board(view: Mapping[str, Any]) -> str:
    """The part of the text every power sees alike: centres, units, the previous phase.

    Rendered once per phase by the adapter and shared by the seven views.
    """
    out = [f"Supply centres ({VICTORY_CENTRES} win; reward each phase = your centres / 18):"]
    for p in POWERS:
        out += _wrap(f"  {p:<8} {len(view['centres'][p]):>2}: ", view["centres"][p])
    out += _wrap(f"  {'neutral':<8} {len(view['neutral_centres']):>2}: ", view["neutral_centres"])
    out.append("Units:")
    for p in POWERS:
        out += _wrap(f"  {p:<8}: ", view["units"][p] or ["(none)"])
    previous = view.get("previous")
    if previous:
        out.append(f"Previous phase {previous['phase']}: orders and results")
        for p in POWERS:
            orders = previous["orders"].get(p, [])
            if orders:
                results = previous["results"]  # only units with a result are listed
                shown = [
                    f"{o} [{', '.join(results.get(_order_unit(o), ())) or 'ok'}]"
                    if results
                    else f"{o} [ok]"
                    for o in orders
                ]
                out += _wrap(f"  {p:<8}: ", shown)
    return "\n".join(out)


def shared_board(
    centres: Mapping[str, Sequence[str]],
    units: Mapping[str, Sequence[str]],
    scs: Sequence[str],
    previous: Mapping[str, Any] | None,
) -> str:
    """:func:`render_board` of a phase: ``scs`` (sorted) not in ``centres`` are neutral."""
    owned = {c for cs in centres.values() for c in cs}
    neutral = [c for c in scs if c not in owned]
    view = {"centres": centres, "units": units, "neutral_centres": neutral, "previous": previous}
    return render_board(view)


def render_orders(legal: Mapping[str, Sequence[str]]) -> str:
    """The power's units and their legal orders (empty when it has nothing to order)."""
    if not legal:
        return ""
    lines = (f"  {unit}: {' | '.join(legal[unit])}" for unit in sorted(legal))
    return "Your units and their legal orders (one line per unit, ' | ' between):\n" + "\n".join(
        lines
    )


def render_view(
    view: Mapping[str, Any], board_text: str | None = None, orders_text: str | None = None
) -> str:
    """Render one power's view of the game as the text an LLM reads.

    ``view`` holds ``power``, ``phase``, ``phase_long``, ``phase_index``, ``max_phases``,
    ``stage`` (``"negotiation"``, ``"orders"``, ``"waiting"`` or ``"done"``), ``round``,
    ``rounds``, ``centres`` and ``units`` (power -> sorted list), ``neutral_centres``,
    ``legal_orders`` (unit -> sorted list), ``builds``, ``messages`` (visible ones),
    ``previous`` (``{"phase", "orders": power -> list, "results": unit -> list}`` or
    ``None``) and ``predicates``. ``board_text`` and ``orders_text`` are the outputs of
    :func:`render_board` and :func:`render_orders` when the caller has them cached.
    """
    out = [
        f"Diplomacy (standard map). You are {view['power']}. "
        f"Phase {view['phase']} ({view['phase_long']}), "
        f"processed phase {view['phase_index'] + 1} of at most {view['max_phases']}.",
        render_board(view) if board_text is None else board_text,
    ]
    messages = view["messages"]
    out.append(f"Messages this phase ({len(messages)}):")
    for m in messages:
        out.append(f"  [round {m['round']}] {m['sender']} -> {m['recipient']}: {m['text']}")
    orders = render_orders(view["legal_orders"]) if orders_text is None else orders_text
    if orders:
        out.append(orders)
    facts = view["predicates"]
    out.append(
        f"You hold {facts['centres']} centres ({facts['centre_change']:+d} last phase), "
        f"{facts['units']} units; {facts['threatened_home_centres']} home centres threatened."
    )
    out += _asked(view)
    return "\n".join(out) + "\n"


def clean_text(text: str, max_length: int) -> str:
    """Replace characters outside ``string.printable`` by ``?`` and cut to ``max_length``."""
    return _UNPRINTABLE.sub("?", text)[:max_length]


def _order_unit(order: str) -> str:
    """The unit (or build site) an order is about, as the engine keys its results.

    That is its first two words (``A PAR - BUR`` -> ``A PAR``): the engine's orders are
    single-spaced.
    """
    second = order.find(" ", order.find(" ") + 1) if " " in order else -1
    return order[:second] if second > 0 else order


def _asked(view: Mapping[str, Any]) -> list[str]:
    """The closing instruction: what this power is asked for right now."""
    stage = view["stage"]
    if stage == "done":
        return ["The game is over."]
    if stage == "negotiation":
        return [
            f"NOW: negotiation round {view['round']} of {view['rounds']}. Send messages, one "
            f"per line: 'to FRANCE: <text>' reaches only that power, 'to {GLOBAL}: <text>' "
            f"reaches everyone; '{PASS}' sends nothing. Orders come after the talks."
        ]
    if stage == "orders":
        kind = {"M": "movement", "R": "retreat", "A": "adjustment"}[view["phase"][-1]]
        extra = ""
        if view["phase"][-1] == "A":
            extra = f" Builds allowed: {view['builds']} (negative: units to disband)."
        return [
            f"NOW: your {kind} orders. One order per line, e.g. 'A PAR - BUR', 'F BRE H', "
            f"'A MAR S A PAR - BUR'. Units without a valid order hold.{extra}"
        ]
    return ["NOW: nothing to do; waiting for the other powers."]
