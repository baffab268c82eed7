"""Turning a model's reply into a legal action, or saying clearly that it names none.

Small models wrap their answer in reasoning, repeat the prompt, number things their own way
and misspell option names. :func:`parse_choice` tries, in order, the rule most likely to be
what the model meant, and reports *which* rule matched, so a training log can tell "answered
in format" from "we guessed":

1. ``"label"``: the value after ``ACTION:`` (or the given label) as a list number, or as an
   option name (exact, then whole words);
2. ``"exact"``: the whole reply is an option (ignoring case, punctuation and spacing);
3. ``"words"``: exactly one option occurs in the reply as whole words;
4. ``"number"``: a list number at the start of a line (``"3"``, ``"3."``, ``"(3)"``), else the
   last number in range;
5. ``"fuzzy"``: the option closest to the answer line by :mod:`difflib` ratio, if >= 0.8.

``None`` means the reply named nothing; the agent then takes its deterministic fallback and
counts it. Avalon and Diplomacy get their own readers: free ``say`` / press messages, and all
of a power's orders (one per unit, by number or in the canonical text form).
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from cosplay_agents.core.replies import match_choice
from cosplay_agents.decision.state import INTENTION_TAGS, format_intention

__all__ = [
    "Parsed",
    "parse_choice",
    "parse_diplomacy_orders",
    "parse_intention",
    "parse_message_action",
    "strip_think",
]

_THINK = re.compile(r"<think>.*?(</think>|$)", re.IGNORECASE | re.DOTALL)
_NUMBER_LINE = re.compile(r"^\s*[\(\[#]?(\d+)[\)\].:]?(?:\s|$)", re.MULTILINE)
_NUMBERS = re.compile(r"(?<![\w.])(\d+)(?![\w])")


@dataclass(frozen=True)
class Parsed:
    """A parsed reply: the chosen option index (None: unusable) and the rule that matched."""

    index: int | None
    method: str

    @property
    def ok(self) -> bool:
        """Whether the reply named an option."""
        return self.index is not None


def strip_think(text: str) -> str:
    """Drop ``<think>...</think>`` blocks (an unclosed one runs to the end) and code fences."""
    return _THINK.sub(" ", text).replace("```", " ").strip()


def _norm(text: str) -> str:
    return re.sub(r"\s+", " ", re.sub(r"[^\w\s]", " ", text.casefold())).strip()


def _label_value(text: str, label: str) -> str | None:
    matches = re.findall(rf"(?im)^\W*{label}\s*[:=]\s*(.+)$", text)
    if not matches:
        matches = re.findall(rf"(?i)\b{label}\s*[:=]\s*(.+)", text)
    return matches[-1].strip().strip("*`'\" ") if matches else None


def _as_number(value: str, n: int) -> int | None:
    match = re.match(r"^[\(\[#]?(\d+)[\)\].]?(?:\s|$)", value.strip())
    if match and 1 <= int(match.group(1)) <= n:
        return int(match.group(1)) - 1
    return None


def _name_index(value: str, options: Sequence[str]) -> int | None:
    target = _norm(value)
    exact = [i for i, o in enumerate(options) if _norm(o) == target and target]
    if len(exact) == 1:
        return exact[0]
    found = match_choice(value, options)
    return options.index(found) if found is not None else None


def _words_index(text: str, options: Sequence[str]) -> int | None:
    """The one option named in ``text`` as whole words.

    ``_`` counts as a space, so the reply "rot1 col3" names ``rot1_col3``.
    """
    found = match_choice(text, options)
    if found is not None:
        return options.index(found)
    spaced = [o.replace("_", " ") for o in options]
    if len(set(spaced)) == len(spaced):
        found = match_choice(text.replace("_", " "), spaced)
        if found is not None:
            return spaced.index(found)
    return None


def parse_choice(reply: str, options: Sequence[str], *, label: str = "ACTION") -> Parsed:
    """Which of the numbered ``options`` (1-based in the prompt) the reply picks."""
    if not options:
        return Parsed(None, "no_options")
    text = strip_think(reply)
    if not text:
        return Parsed(None, "empty")
    n = len(options)
    value = _label_value(text, label)
    if value is not None:
        # A name wins over a number when the option names themselves hold numbers
        # ("propose 1,2"), so try the name first, then the list number.
        index = _name_index(value, options)
        if index is None:
            index = _as_number(value, n)
        if index is not None:
            return Parsed(index, "label")
    index = next((i for i, o in enumerate(options) if _norm(o) == _norm(text)), None)
    if index is not None:
        return Parsed(index, "exact")
    index = _words_index(text, options)
    if index is not None:
        return Parsed(index, "words")
    for match in _NUMBER_LINE.finditer(text):
        if 1 <= int(match.group(1)) <= n:
            return Parsed(int(match.group(1)) - 1, "number")
    numbers = [int(m) for m in _NUMBERS.findall(text) if 1 <= int(m) <= n]
    if numbers:
        return Parsed(numbers[-1] - 1, "number")
    line = value if value is not None else text.splitlines()[0]
    normed = [_norm(o) for o in options]
    close = difflib.get_close_matches(_norm(line), normed, n=1, cutoff=0.8)
    if close:
        return Parsed(normed.index(close[0]), "fuzzy")
    return Parsed(None, "unparsed")


def parse_intention(reply: str) -> str | None:
    """The ``"[TAG] phrase"`` a reply states (``INTENTION: [MERGE] ...`` or a bare tag line)."""
    text = strip_think(reply)
    value = _label_value(text, "INTENTION")
    candidates = [value] if value else []
    candidates += [line.strip() for line in text.splitlines()]
    for candidate in candidates:
        match = re.match(r"^\W*\[?\s*([A-Za-z]+)\s*\]?\s*[:\-]?\s*(.*)$", candidate)
        if match and match.group(1).upper() in INTENTION_TAGS:
            phrase = re.split(r"(?i)\baction\s*[:=]", match.group(2))[0]
            return format_intention(match.group(1).upper(), phrase.strip(" .-"))
    return None


def parse_message_action(
    reply: str, options: Sequence[str], templates: Sequence[str], *, limit: int = 240
) -> tuple[str | None, str]:
    """A talk turn (Avalon discussion, Diplomacy press): an option, or a templated message.

    ``templates`` are forms such as ``"say <message>"`` or ``"to FRANCE: <message>"``. A reply
    line starting with a template's fixed prefix keeps the model's own words (cut to
    ``limit`` characters); several press lines are kept, one per recipient. Otherwise the
    reply is read as a choice among the concrete ``options`` (which exclude the templates).
    Returns ``(action, method)``; ``action`` None means unusable.
    """
    text = strip_think(reply)
    value = _label_value(text, "ACTION")
    lines = ([value] if value else []) + [ln.strip() for ln in text.splitlines() if ln.strip()]
    prefixes = [t.split("<", 1)[0] for t in templates if "<" in t]
    picked: list[str] = []
    seen: set[str] = set()
    for line in lines:
        for prefix in prefixes:
            if line.casefold().startswith(prefix.casefold()) and len(line) > len(prefix):
                body = line[len(prefix) :].strip()
                key = prefix.casefold()
                if body and key not in seen:
                    seen.add(key)
                    picked.append(f"{prefix}{body}"[: len(prefix) + limit])
    if picked:
        return "\n".join(picked), "template"
    concrete = [o for o in options if "<" not in o]
    parsed = parse_choice(text, concrete)
    return (concrete[parsed.index], parsed.method) if parsed.ok else (None, parsed.method)


def parse_diplomacy_orders(
    reply: str, legal_orders: Mapping[str, Sequence[str]], numbered: Sequence[str]
) -> tuple[dict[str, str], str]:
    """All of a power's orders from one reply: at most one per unit.

    Orders are read from each line in the canonical text form (``A PAR - BUR``; case and
    spacing do not matter) or as numbers of the prompt's list ``numbered`` (1-based; several per
    line, ``"ACTION: 2, 7, 12"``). The first order given for a unit wins. Returns ``(orders,
    method)``: unit -> order for every unit the reply covered.
    """
    text = strip_think(reply)
    by_norm = {_norm(o): o for orders in legal_orders.values() for o in orders}
    unit_of = {o: unit for unit, orders in legal_orders.items() for o in orders}
    chosen: dict[str, str] = {}
    methods: set[str] = set()

    def take(order: str, method: str) -> None:
        unit = unit_of[order]
        if unit not in chosen:
            chosen[unit] = order
            methods.add(method)

    for line in text.splitlines():
        body = re.sub(r"(?i)^\W*(action|orders?)\s*[:=]\s*", "", line).strip()
        body = re.sub(r"^\s*(\d+)[.)]\s+(?=[AF]\s)", "", body)  # "3. A PAR - BUR"
        order = by_norm.get(_norm(body))
        if order is not None:
            take(order, "text")
            continue
        if re.fullmatch(r"[\d\s,;.()\[\]]+", body):
            for number in re.findall(r"\d+", body):
                k = int(number)
                if 1 <= k <= len(numbered):
                    take(numbered[k - 1], "number")
    return chosen, "+".join(sorted(methods)) or "unparsed"
