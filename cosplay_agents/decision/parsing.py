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

Small models also echo the prompt. Given the ``prompt``, every reader first drops what the
reply copied from it (:func:`drop_echo`): lines equal to a prompt line (board rows, stats such
as ``Max tile: 4``, the format line), the legal list when two or more of its lines come back
(numbered, or bare option names as a backend lists them when it must parse the reply; one
copied option line is an answer, and stays), and, inside the remaining lines, numbers
whose neighbouring words are the prompt's (``... max_tile=4 ...``). So no rule reads an action
out of the prompt's own numbers. Numbers are read only up to six digits: a longer run of
digits is no list number, and never reaches ``int`` (whose size limit would raise).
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
    "drop_echo",
    "parse_choice",
    "parse_diplomacy_orders",
    "parse_intention",
    "parse_message_action",
    "strip_think",
]

_THINK = re.compile(r"<think>.*?(</think>|$)", re.IGNORECASE | re.DOTALL)
_NUMBER_LINE = re.compile(r"^\s*[\(\[#]?(\d{1,6})[\)\].:]?(?:\s|$)", re.MULTILINE)
_NUMBERS = re.compile(r"(?<![\w.])(\d{1,6})(?![\w])")
_LIST_LINE = re.compile(r"^[\(\[#]?\d{1,6}[\)\].]\s")
_PIECE = re.compile(r"\w+|[^\w\s]")
#: What an echoed number is replaced with: no rule reads it as a number.
_MASK = "~"

#: A prompt as the readers take it: its text, or its chat messages.
Prompt = str | Sequence[Mapping[str, str]] | None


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
    match = re.match(r"^[\(\[#]?(\d{1,6})[\)\].]?(?:\s|$)", value.strip())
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


def _ws(text: str) -> str:
    return re.sub(r"\s+", " ", text).strip()


def _prompt_text(prompt: Prompt) -> str:
    if prompt is None or isinstance(prompt, str):
        return prompt or ""
    return "\n".join(str(m.get("content", "")) for m in prompt)


def drop_echo(text: str, prompt: Prompt, options: Sequence[str] = ()) -> str:
    """``text`` without what it copied from ``prompt`` (see the module docstring).

    A line equal to an option, or one copied line of the numbered list, is kept: that is how
    a model answers. Without a prompt the text is returned as it is.
    """
    source = _prompt_text(prompt)
    if not source or not text:
        return text
    lines = {_ws(line) for line in source.splitlines() if _ws(line)}
    listed = [line for line in lines if _LIST_LINE.match(line)]
    names = {_norm(o) for o in options}
    kept: list[tuple[str, bool]] = []  # (line, holds a line of the prompt's numbered list)
    for line in text.splitlines():
        flat = _ws(line)
        if flat in lines and _norm(flat) not in names and not _LIST_LINE.match(flat):
            continue  # a board row, a stat, a header: never an answer
        # a line of the numbered list, or a bare option name (the list the backend appends
        # when it must parse): one of them is an answer, two different ones a copied list
        kept.append((line, any(item in flat for item in listed) or _norm(flat) in names))
    copied_list = len({_ws(line) for line, from_list in kept if from_list}) >= 2
    flat_prompt = _ws(source)
    return "\n".join(
        _mask_numbers(line, flat_prompt)
        for line, from_list in kept
        if not (from_list and copied_list)
    )


def _mask_numbers(line: str, flat_prompt: str) -> str:
    """``line`` with each number whose neighbouring words are the prompt's replaced."""

    def echoed(match: re.Match[str]) -> str:
        left = list(_PIECE.finditer(line, 0, match.start()))
        if len(left) >= 2 and _in(line[left[-2].start() : match.end()], flat_prompt):
            return _MASK * len(match.group())
        right = list(_PIECE.finditer(line, match.end()))
        list_number = re.match(r"[\)\].]", line[match.end() :])
        if not list_number and len(right) >= 2:
            if _in(line[match.start() : right[1].end()], flat_prompt):
                return _MASK * len(match.group())
        return match.group()

    return re.sub(r"(?<!\d)\d{1,6}(?!\d)", echoed, line)


def _in(snippet: str, flat_prompt: str) -> bool:
    """Whether ``snippet`` occurs in the prompt, not as part of a longer number."""
    return re.search(rf"(?<!\d){re.escape(_ws(snippet))}(?!\d)", flat_prompt) is not None


def parse_choice(
    reply: str, options: Sequence[str], *, label: str = "ACTION", prompt: Prompt = None
) -> Parsed:
    """Which of the numbered ``options`` (1-based in the prompt) the reply picks.

    With the ``prompt`` the reply answered, what the reply echoes of it is ignored.
    """
    if not options:
        return Parsed(None, "no_options")
    text = drop_echo(strip_think(reply), prompt, options).strip()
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
    reply: str,
    options: Sequence[str],
    templates: Sequence[str],
    *,
    limit: int = 240,
    prompt: Prompt = None,
) -> tuple[str | None, str]:
    """A talk turn (Avalon discussion, Diplomacy press): an option, or a templated message.

    ``templates`` are forms such as ``"say <message>"`` or ``"to FRANCE: <message>"``. A reply
    line starting with a template's fixed prefix keeps the model's own words (cut to
    ``limit`` characters); several press lines are kept, one per recipient. Otherwise the
    reply is read as a choice among the concrete ``options`` (which exclude the templates).
    Returns ``(action, method)``; ``action`` None means unusable. With the ``prompt``, what
    the reply echoes of it is ignored.
    """
    text = drop_echo(strip_think(reply), prompt, options)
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
    reply: str,
    legal_orders: Mapping[str, Sequence[str]],
    numbered: Sequence[str],
    *,
    prompt: Prompt = None,
) -> tuple[dict[str, str], str]:
    """All of a power's orders from one reply: at most one per unit.

    Orders are read from each line in the canonical text form (``A PAR - BUR``; case and
    spacing do not matter) or as numbers of the prompt's list ``numbered`` (1-based; several per
    line, ``"ACTION: 2, 7, 12"``). The first order given for a unit wins. Returns ``(orders,
    method)``: unit -> order for every unit the reply covered. With the ``prompt``, a copied
    order list (two or more of its lines) and other echoed lines are ignored.
    """
    text = drop_echo(strip_think(reply), prompt, numbered)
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
            for number in re.findall(r"(?<!\d)\d{1,6}(?!\d)", body):
                k = int(number)
                if 1 <= k <= len(numbered):
                    take(numbered[k - 1], "number")
    return chosen, "+".join(sorted(methods)) or "unparsed"
