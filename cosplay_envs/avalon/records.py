"""What an Avalon game remembers: messages, resolved votes, played quests, action outcomes.

Why a module of its own: these frozen records are the public history of a game, written by the
rules (:mod:`cosplay_envs.avalon.rules`) and read by everything that shows a game to a player
(the text view, the adapter's info, the rendered table). They hold data only, no rules;
:mod:`cosplay_envs.avalon.rules` re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Message", "Outcome", "QuestRecord", "VoteRecord"]


@dataclass(frozen=True)
class Message:
    """One discussion turn; ``quest == -1`` marks the evil players' talk before the kill."""

    quest: int
    attempt: int
    speaker: int
    text: str


@dataclass(frozen=True)
class VoteRecord:
    """A resolved team vote; the votes are public once everyone has voted."""

    quest: int
    attempt: int
    leader: int
    team: tuple[int, ...]
    votes: tuple[bool, ...]
    approved: bool


@dataclass(frozen=True)
class QuestRecord:
    """A played quest: who went and how many Fail cards came out (never who played them)."""

    team: tuple[int, ...]
    fails: int

    @property
    def success(self) -> bool:
        """One Fail card sinks a quest at five players."""
        return self.fails == 0


@dataclass(frozen=True)
class Outcome:
    """What :meth:`AvalonGame.act` made of an action: its canonical form and any override."""

    canonical: str
    illegal_reason: str | None = None
