"""Avalon's action strings: messy free text read into decisions, and their canonical forms.

Everything an LLM sends is a string, so every phase has one parser here that turns free text
into a canonical decision or ``None`` ("could not tell"). The parsers are deliberately
conservative: a vote counts as approval only when an approving word appears without a negation
in front of it ("I do not approve" is a rejection), and a team is read from the first bracketed
list if there is one, so "Team for quest 2: [1, 3]" does not pick up the quest number.

The rules (:mod:`cosplay_envs.avalon.rules`) and the views (:mod:`cosplay_envs.avalon.text`)
both import this module, and it imports neither, so the three form no circle.
"""

from __future__ import annotations

import re

__all__ = [
    "MESSAGE_MAX_LENGTH",
    "canonical_team",
    "discussion_actions",
    "parse_message",
    "parse_quest_card",
    "parse_target",
    "parse_team",
    "parse_vote",
]

#: Longest message kept from one discussion turn; the rest is cut so a runaway reply (or the
#: random strings PettingZoo's checkers send) cannot push the rest of the prompt out.
MESSAGE_MAX_LENGTH = 240

_NEGATIONS = frozenset({"not", "no", "never", "dont", "don't", "won't", "wont", "cannot", "can't"})
_APPROVE = frozenset(
    {"approve", "approved", "accept", "accepted", "yes", "agree", "support", "aye"}
)
_REJECT = frozenset({"reject", "rejected", "disapprove", "deny", "decline", "refuse", "nay", "no"})
_SUCCESS = frozenset({"success", "succeed", "succeeds", "successful", "pass", "support"})
_FAIL = frozenset({"fail", "fails", "failure", "sabotage"})
_WORD = re.compile(r"[a-z]+(?:'[a-z]+)?")


def _words(text: str) -> list[str]:
    return _WORD.findall(text.lower())


def _polar_choice(text: str, yes: frozenset[str], no: frozenset[str]) -> bool | None:
    """Read a yes/no decision: the first decisive word wins, a negation just before flips it.

    "no" alone is a rejection; "not" and friends only act as negations of a following word
    within three words, so "I do not approve" is read as a rejection and "I will not fail" as
    playing Success.
    """
    words = _words(text)
    for index, word in enumerate(words):
        is_yes, is_no = word in yes, word in no
        if not (is_yes or is_no):
            continue
        if word in _NEGATIONS and index + 1 < len(words):
            nxt = words[index + 1 : index + 4]
            if any(w in yes or w in no for w in nxt):
                continue  # "no" used as a negation of what follows
        negated = any(w in _NEGATIONS for w in words[max(0, index - 3) : index])
        return is_yes != negated if is_yes else negated
    return None


def parse_vote(text: str) -> bool | None:
    """``True`` for approval, ``False`` for rejection, ``None`` if the text says neither."""
    return _polar_choice(text, _APPROVE, _REJECT)


def parse_quest_card(text: str) -> bool | None:
    """``True`` for Success, ``False`` for Fail, ``None`` if the text names neither card."""
    return _polar_choice(text, _SUCCESS, _FAIL)


#: Seat numbers are read only this long: any longer token is no seat (and ``int`` of a
#: 5,000-digit token would raise Python's integer-size ``ValueError`` instead).
_MAX_DIGITS = 6
_OFF_TABLE = 10**_MAX_DIGITS


def _number(token: str) -> int:
    """A seat token as an int; an over-long one as a number off every table."""
    return int(token) if len(token) <= _MAX_DIGITS else _OFF_TABLE


def _integers(text: str) -> list[int]:
    bracket = re.search(r"[\[(]([^\])]*)[\])]", text)
    source = bracket.group(1) if bracket else text
    return [_number(token) for token in re.findall(r"\d+", source)]


def parse_team(text: str, size: int, n_players: int) -> tuple[int, ...] | None:
    """The proposed team as sorted seats, or ``None`` unless exactly ``size`` valid seats appear.

    Seats are read from the first ``[...]`` / ``(...)`` list when there is one, otherwise from
    every integer in the text (``player_1`` gives 1). Repeats are dropped; any seat outside the
    table, or the wrong number of seats, makes the proposal unreadable.
    """
    seats: list[int] = []
    for seat in _integers(text):
        if seat not in seats:
            seats.append(seat)
    if len(seats) != size or any(not 0 <= seat < n_players for seat in seats):
        return None
    return tuple(sorted(seats))


def parse_target(text: str, n_players: int) -> int | None:
    """The first seat number named in the text, or ``None`` if there is none on the table."""
    for token in re.findall(r"\d+", text):
        seat = _number(token)
        return seat if 0 <= seat < n_players else None
    return None


def parse_message(text: str) -> str:
    """The message of a discussion turn: a leading ``say`` is dropped, ``pass`` means silence.

    Whitespace is collapsed and the message is cut to :data:`MESSAGE_MAX_LENGTH` characters.
    An empty string means the player passed.
    """
    message = " ".join(text.split())
    match = re.match(r"(?i)^say\b[\s:,-]*", message)
    if match:
        message = message[match.end() :]
    if message.lower().strip(" .!") in {"pass", ""}:
        return ""
    return message[:MESSAGE_MAX_LENGTH]


def canonical_team(team: tuple[int, ...]) -> str:
    """``propose 0,2,3``: the form listed in ``valid_actions``."""
    return "propose " + ",".join(str(seat) for seat in team)


def discussion_actions(player: int, n_players: int) -> list[str]:
    """Concrete discussion actions a random policy can send verbatim.

    Any ``say <message>`` is accepted; these are a small, fixed menu of useful statements
    (claim good, trust or suspect each other player) plus ``pass``.
    """
    others = [seat for seat in range(n_players) if seat != player]
    return (
        ["pass", "say I am on the good side."]
        + [f"say I trust player {seat}." for seat in others]
        + [f"say I suspect player {seat}." for seat in others]
    )
