"""Pure rules of five-player Avalon (The Resistance: Avalon), on the official rules.

One :class:`AvalonGame` is the whole state machine: discussion, team proposal, team vote,
quest, the evil players' last words and the assassination. It takes text actions (parsed by
:mod:`cosplay_envs.avalon.text`), never raises on what a player says, and reports what it
understood and why it overrode an action. No gym import: the PettingZoo adapter
(:mod:`cosplay_envs.avalon_v0`) is a thin layer over this module.

Official rules kept where common engines take shortcuts (see the project's social-games notes):
five rejected teams in a row on one quest win for evil (no auto-approved fifth team), good
players can only play Success, and the Assassin must name a good player.

The fixed tables (roles, team sizes, phases, the observation layout) are
:mod:`cosplay_envs.avalon.tables` and the history records
:mod:`cosplay_envs.avalon.records`; both are re-exported here, so this module stays the
one import for the rules.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

import numpy as np

from cosplay_envs.avalon import actions
from cosplay_envs.avalon.records import Message, Outcome, QuestRecord, VoteRecord
from cosplay_envs.avalon.tables import (
    ASSASSINATION_ATTEMPTS,
    DEFAULT_ROLES,
    EVIL_ROLES,
    GOOD_ROLES,
    MAX_REJECTIONS,
    N_PLAYERS,
    OBS_HIGH,
    OBS_LAYOUT,
    PHASES,
    QUESTS_TO_WIN,
    ROLE_NAMES,
    TEAM_SIZES,
)

__all__ = [
    "DEFAULT_ROLES",
    "OBS_HIGH",
    "OBS_LAYOUT",
    "ROLE_NAMES",
    "EVIL_ROLES",
    "GOOD_ROLES",
    "N_PLAYERS",
    "PHASES",
    "TEAM_SIZES",
    "AvalonGame",
    "Message",
    "Outcome",
    "QuestRecord",
    "VoteRecord",
]


class AvalonGame:
    """The state of one five-player game and the transitions between its phases.

    Args:
        roles: five role names, one per seat (two Servants, one each of the others).
        leader: seat of the first leader.
        rounds: discussion rounds per proposal (each player speaks once per round, starting
            with the leader) and rounds of evil talk before the assassination; 0 turns
            discussion off.
        fails: fail counts of quests already played (a scenario starting mid-game).
        rejections: rejected proposals in a row on the current quest (scenario).
    """

    # The rules constants, reachable from a game object by the view functions.
    N_PLAYERS = N_PLAYERS
    TEAM_SIZES = TEAM_SIZES
    EVIL_ROLES = EVIL_ROLES
    ROLE_NAMES = ROLE_NAMES
    PHASES = PHASES
    MAX_REJECTIONS = MAX_REJECTIONS
    OBS_LAYOUT = OBS_LAYOUT

    def __init__(
        self,
        roles: Sequence[str],
        leader: int,
        *,
        rounds: int = 1,
        fails: Sequence[int] = (),
        rejections: int = 0,
    ) -> None:
        if sorted(roles) != sorted(DEFAULT_ROLES):
            raise ValueError(f"roles must be a permutation of {list(DEFAULT_ROLES)}, got {roles}")
        if not 0 <= leader < N_PLAYERS:
            raise ValueError(f"leader must be a seat 0..{N_PLAYERS - 1}, got {leader}")
        if rounds < 0:
            raise ValueError(f"rounds must be >= 0, got {rounds}")
        self.roles: tuple[str, ...] = tuple(str(role) for role in roles)
        self.leader = int(leader)
        self.rounds = int(rounds)
        if len(fails) >= len(TEAM_SIZES) or any(
            not 0 <= count <= min(size, len(EVIL_ROLES))
            for count, size in zip(fails, TEAM_SIZES, strict=False)
        ):
            raise ValueError(f"fails: one Fail count (0..2) per played quest, got {list(fails)}")
        self.quests: list[QuestRecord] = [QuestRecord((), int(count)) for count in fails]
        if self.successes >= QUESTS_TO_WIN or self.failures >= QUESTS_TO_WIN:
            raise ValueError("fails: the game would already be decided")
        if not 0 <= rejections < MAX_REJECTIONS:
            raise ValueError(f"rejections must be 0..{MAX_REJECTIONS - 1}, got {rejections}")
        self.rejections = int(rejections)
        self.vote_history: list[VoteRecord] = []
        self.messages: list[Message] = []
        self.proposal: tuple[int, ...] | None = None
        self.phase = "discussion"
        self.winner: str | None = None
        self.reason: str | None = None
        self.assassination_target: int | None = None
        self._queue: list[int] = []
        self._votes: dict[int, bool] = {}
        self._cards: dict[int, bool] = {}
        self._refusals = 0
        self._start_proposal()

    @classmethod
    def random(cls, rng: np.random.Generator, *, rounds: int = 1) -> AvalonGame:
        """Deal roles and the first leader from ``rng``: every seat can get every role."""
        roles = [DEFAULT_ROLES[i] for i in rng.permutation(N_PLAYERS)]
        return cls(roles, int(rng.integers(N_PLAYERS)), rounds=rounds)

    # ----- read-only views -------------------------------------------------------------
    @property
    def quest(self) -> int:
        """Index (0-based) of the quest being decided."""
        return len(self.quests)

    @property
    def team_size(self) -> int:
        """Size of the team for the current quest."""
        return TEAM_SIZES[min(self.quest, len(TEAM_SIZES) - 1)]

    @property
    def attempt(self) -> int:
        """1-based number of the current proposal on this quest."""
        return self.rejections + 1

    @property
    def successes(self) -> int:
        """Quests won by the good side."""
        return sum(record.success for record in self.quests)

    @property
    def failures(self) -> int:
        """Quests failed (won by evil)."""
        return len(self.quests) - self.successes

    @property
    def is_over(self) -> bool:
        """Whether a side has won."""
        return self.winner is not None

    @property
    def current_player(self) -> int | None:
        """Seat whose action the game waits for, ``None`` once it is over."""
        if self.is_over:
            return None
        if self.phase == "proposal":
            return self.leader
        if self.phase == "assassination":
            return self.roles.index("Assassin")
        return self._queue[0]

    @property
    def votes_cast(self) -> int:
        """How many players have voted on the current proposal (the votes stay secret)."""
        return len(self._votes)

    def pending_vote(self, player: int) -> bool | None:
        """The player's own vote on the current proposal, if cast (only they may see it)."""
        return self._votes.get(player)

    def is_evil(self, player: int) -> bool:
        """Whether the seat plays for evil."""
        return self.roles[player] in EVIL_ROLES

    def known_evil(self, player: int) -> tuple[int, ...]:
        """Seats the player knows to be evil: Merlin and the evil players see both evil seats."""
        if self.roles[player] == "Servant":
            return ()
        return tuple(seat for seat in range(N_PLAYERS) if self.is_evil(seat))

    def valid_actions(self, player: int) -> list[str]:
        """Canonical actions the player may send now (empty when it is not their turn)."""
        if player != self.current_player:
            return []
        if self.phase == "discussion":
            return actions.discussion_actions(player, N_PLAYERS)
        if self.phase == "evil_discussion":
            good = [seat for seat in range(N_PLAYERS) if not self.is_evil(seat)]
            guesses = [f"say I think player {seat} is Merlin." for seat in good]
            return actions.discussion_actions(player, N_PLAYERS) + guesses
        if self.phase == "proposal":
            teams = combinations(range(N_PLAYERS), self.team_size)
            return [actions.canonical_team(team) for team in teams]
        if self.phase == "vote":
            return ["approve", "reject"]
        if self.phase == "quest":
            return ["success", "fail"] if self.is_evil(player) else ["success"]
        return [f"assassinate {seat}" for seat in range(N_PLAYERS) if not self.is_evil(seat)]

    # ----- transitions -----------------------------------------------------------------
    def act(self, player: int, action: str) -> Outcome:
        """Apply ``player``'s text action; unreadable actions become the documented defaults.

        Raises:
            ValueError: the game is over or it is not ``player``'s turn (a caller bug).
        """
        if self.is_over:
            raise ValueError("the game is over")
        if player != self.current_player:
            raise ValueError(f"it is player {self.current_player}'s turn, not player {player}'s")
        handler = {
            "discussion": self._say,
            "evil_discussion": self._say,
            "proposal": self._propose,
            "vote": self._vote,
            "quest": self._play_card,
            "assassination": self._assassinate,
        }[self.phase]
        return handler(player, action)

    def _say(self, player: int, action: str) -> Outcome:
        message = actions.parse_message(action)
        quest = -1 if self.phase == "evil_discussion" else self.quest
        self.messages.append(Message(quest, self.attempt, player, message))
        self._queue.pop(0)
        if not self._queue:
            if self.phase == "discussion":
                self.phase = "proposal"
            else:
                self.phase = "assassination"
        return Outcome(f"say {message}" if message else "pass")

    def _propose(self, player: int, action: str) -> Outcome:
        team = actions.parse_team(action, self.team_size, N_PLAYERS)
        reason = None
        if team is None:
            team = tuple(sorted((self.leader + i) % N_PLAYERS for i in range(self.team_size)))
            reason = (
                f"could not read a team of {self.team_size} distinct seats 0-4 from "
                f"{action[:80]!r}; default: the leader and the next seats clockwise"
            )
        self.proposal = team
        self.phase = "vote"
        self._votes = {}
        self._queue = self._from_leader()
        return Outcome(actions.canonical_team(team), reason)

    def _vote(self, player: int, action: str) -> Outcome:
        vote = actions.parse_vote(action)
        reason = None
        if vote is None:
            vote = False
            reason = f"could not read approve/reject from {action[:80]!r}; default: reject"
        self._votes[player] = vote
        self._queue.pop(0)
        if not self._queue:
            self._resolve_vote()
        return Outcome("approve" if vote else "reject", reason)

    def _resolve_vote(self) -> None:
        assert self.proposal is not None
        votes = tuple(self._votes[seat] for seat in range(N_PLAYERS))
        approved = sum(votes) * 2 > N_PLAYERS
        self.vote_history.append(
            VoteRecord(self.quest, self.attempt, self.leader, self.proposal, votes, approved)
        )
        if approved:
            self.phase = "quest"
            self._cards = {}
            self._queue = sorted(self.proposal, key=lambda seat: (seat - self.leader) % N_PLAYERS)
            return
        self.rejections += 1
        if self.rejections >= MAX_REJECTIONS:
            self._finish("evil", "five team proposals rejected in a row")
            return
        self._start_proposal(advance=True)

    def _play_card(self, player: int, action: str) -> Outcome:
        card = actions.parse_quest_card(action)
        reason = None
        if card is None:
            card = True
            reason = f"could not read success/fail from {action[:80]!r}; default: success"
        elif not card and not self.is_evil(player):
            card = True
            reason = "good players can only play Success; played success"
        self._cards[player] = card
        self._queue.pop(0)
        if not self._queue:
            self._resolve_quest()
        return Outcome("success" if card else "fail", reason)

    def _resolve_quest(self) -> None:
        assert self.proposal is not None
        fails = sum(not card for card in self._cards.values())
        self.quests.append(QuestRecord(self.proposal, fails))
        self.rejections = 0
        if self.failures >= QUESTS_TO_WIN:
            self._finish("evil", "three quests failed")
        elif self.successes >= QUESTS_TO_WIN:
            self.proposal = None
            evil = [self.roles.index("Minion"), self.roles.index("Assassin")]
            self._queue = evil * self.rounds
            self.phase = "evil_discussion" if self._queue else "assassination"
        else:
            self._start_proposal(advance=True)

    def _assassinate(self, player: int, action: str) -> Outcome:
        target = actions.parse_target(action, N_PLAYERS)
        if target is None or self.is_evil(target):
            self._refusals += 1
            why = (
                f"could not read a seat 0-4 from {action[:80]!r}"
                if target is None
                else f"player {target} is evil; the Assassin must name a good player"
            )
            if self._refusals < ASSASSINATION_ATTEMPTS:
                return Outcome("refused", f"{why}; refused, name a good player")
            target = min(seat for seat in range(N_PLAYERS) if not self.is_evil(seat))
            why += f"; {ASSASSINATION_ATTEMPTS} refusals, default: the lowest good seat"
            reason: str | None = why
        else:
            reason = None
        self.assassination_target = target
        if self.roles[target] == "Merlin":
            self._finish("evil", "the Assassin named Merlin")
        else:
            self._finish("good", "three quests succeeded and Merlin survived the assassination")
        return Outcome(f"assassinate {target}", reason)

    def _from_leader(self) -> list[int]:
        return [(self.leader + i) % N_PLAYERS for i in range(N_PLAYERS)]

    def _start_proposal(self, *, advance: bool = False) -> None:
        """Open the next proposal; ``advance`` passes the leadership clockwise first."""
        if advance:
            self.leader = (self.leader + 1) % N_PLAYERS
        self.proposal = None
        self._queue = self._from_leader() * self.rounds
        self.phase = "discussion" if self._queue else "proposal"

    def _finish(self, winner: str, reason: str) -> None:
        self.winner = winner
        self.reason = reason
        self.phase = "game_over"
        self._queue = []
