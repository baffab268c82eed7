"""Views of Avalon: each player's text, numeric and symbolic view.

The view functions (:func:`render_text`, :func:`encode`, :func:`predicates`) take an
:class:`~cosplay_envs.avalon.rules.AvalonGame` and only read it (constants through the game's
class attributes, so this module never imports the rules at run time); they are kept apart from
the rules so the state machine stays short and testable. Action strings are parsed in
:mod:`cosplay_envs.avalon.actions`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from cosplay_envs.avalon.actions import MESSAGE_MAX_LENGTH, canonical_team

if TYPE_CHECKING:
    from cosplay_envs.avalon.rules import AvalonGame

__all__ = ["TRANSCRIPT_BUDGET", "encode", "predicates", "render_text"]

#: How much of the discussion transcript the text view keeps (newest messages win).
TRANSCRIPT_BUDGET = 6000


def _seats(seats: tuple[int, ...] | list[int]) -> str:
    return ",".join(str(seat) for seat in seats) if seats else "none"


def _knowledge(game: AvalonGame, player: int) -> str:
    role = game.roles[player]
    if role == "Merlin":
        evil = ", ".join(f"player_{seat}" for seat in game.known_evil(player))
        return f"You are Merlin (good side). You see the evil players: {evil}. Stay hidden."
    if role in game.EVIL_ROLES:
        mates = [seat for seat in game.known_evil(player) if seat != player]
        mate = ", ".join(f"player_{seat} ({game.roles[seat]})" for seat in mates)
        return f"You are the {role} (evil side). Your fellow evil player: {mate}."
    return "You are a Servant of Arthur (good side). You know no one else's role."


def _history(game: AvalonGame) -> list[str]:
    lines = []
    for number in range(len(game.TEAM_SIZES)):
        size = game.TEAM_SIZES[number]
        if number < len(game.quests):
            record = game.quests[number]
            verdict = "success" if record.success else "FAIL"
            team = f"team {_seats(record.team)}, " if record.team else ""
            lines.append(f"  quest {number + 1}: {verdict} ({team}{record.fails} fail cards)")
        else:
            lines.append(f"  quest {number + 1}: not played (team of {size})")
    return lines


def _votes(game: AvalonGame) -> list[str]:
    lines = []
    for record in game.vote_history:
        yes = [seat for seat, vote in enumerate(record.votes) if vote]
        no = [seat for seat, vote in enumerate(record.votes) if not vote]
        outcome = "approved" if record.approved else "rejected"
        lines.append(
            f"  quest {record.quest + 1} proposal {record.attempt}: leader player_{record.leader} "
            f"proposed {_seats(record.team)} -> {outcome} (approve: {_seats(yes)}; "
            f"reject: {_seats(no)})"
        )
    return lines or ["  none yet"]


def _transcript(game: AvalonGame) -> list[str]:
    lines = []
    for message in game.messages:
        said = message.text or "(passes)"
        where = "assassination" if message.quest < 0 else f"q{message.quest + 1}p{message.attempt}"
        lines.append(f"  [{where}] player_{message.speaker}: {said}")
    kept: list[str] = []
    total = 0
    for line in reversed(lines):
        total += len(line) + 1
        if total > TRANSCRIPT_BUDGET:
            kept.append(f"  ({len(lines) - len(kept)} earlier messages not shown)")
            break
        kept.append(line)
    return list(reversed(kept)) or ["  none yet"]


def _request(game: AvalonGame, player: int) -> str:
    """What the player is asked to do now (or whom the table is waiting for)."""
    if game.is_over:
        return f"Game over: {game.winner} wins ({game.reason})."
    actor = game.current_player
    phase = game.phase
    tasks = {
        "discussion": "speak",
        "proposal": f"propose a team of {game.team_size}",
        "vote": "vote",
        "quest": "play a quest card",
        "evil_discussion": "speak before the assassination",
        "assassination": "name Merlin",
    }
    if actor != player:
        return f"Waiting for player_{actor} to {tasks[phase]}."
    if phase in {"discussion", "evil_discussion"}:
        return (
            "Your turn to speak: reply 'say <message>' (at most "
            f"{MESSAGE_MAX_LENGTH} characters) or 'pass'."
        )
    if phase == "proposal":
        return (
            f"You are the leader: propose a team of {game.team_size} players, "
            f"e.g. '{canonical_team(tuple(range(game.team_size)))}'."
        )
    if phase == "vote":
        return f"Vote on team {_seats(game.proposal)}: 'approve' or 'reject'."
    if phase == "quest":
        cards = "'success' or 'fail'" if game.is_evil(player) else "'success' (good must succeed)"
        return f"You are on the quest team: play {cards}."
    return "You are the Assassin: name the good player you believe is Merlin: 'assassinate <seat>'."


def render_text(game: AvalonGame, player: int) -> str:
    """The full text observation of one player: everything needed to play from it alone."""
    lines = [
        f"Avalon, 5 players. You are player_{player}.",
        _knowledge(game, player),
        "Rules: 3 good (Merlin, 2 Servants) vs 2 evil (Minion, Assassin). Team sizes "
        "2-3-2-3-3. A team needs 3 of 5 approvals; the leader passes clockwise after every "
        "proposal. One Fail card fails a quest. 5 rejected teams in a row on one quest, or 3 "
        "failed quests: evil wins. 3 successful quests: the Assassin names a good player and "
        "wins for evil if it is Merlin.",
        f"Score: good {game.successes}, evil {game.failures}.",
        "Quests:",
        *_history(game),
    ]
    if not game.is_over and game.phase not in {"evil_discussion", "assassination"}:
        lines += [
            f"Current quest: {game.quest + 1} (team of {game.team_size}), proposal "
            f"{game.attempt} of 5, rejections in a row: {game.rejections}.",
            f"Leader: player_{game.leader}.",
            f"Proposed team: {_seats(game.proposal) if game.proposal else 'none yet'}.",
        ]
        if game.phase == "vote":
            mine = game.pending_vote(player)
            own = "" if mine is None else f" You voted {'approve' if mine else 'reject'}."
            lines.append(f"Votes cast: {game.votes_cast} of 5 (secret until all vote).{own}")
    lines += ["Team votes:", *_votes(game), "Discussion:", *_transcript(game)]
    if game.is_over:
        roles = ", ".join(f"player_{seat} {role}" for seat, role in enumerate(game.roles))
        lines.append(f"Roles: {roles}.")
    lines.append("Now: " + _request(game, player))
    return "\n".join(lines)


def predicates(game: AvalonGame, player: int) -> dict[str, bool | int | str]:
    """Flat symbolic facts about the game from ``player``'s point of view.

    These are what skill contracts are learned over, so they name things a player can know:
    the proposed team's known-evil count uses only the player's own knowledge.
    """
    team = game.proposal or ()
    known = set(game.known_evil(player))
    side = "evil" if game.is_evil(player) else "good"
    return {
        "phase": game.phase,
        "role": game.roles[player],
        "side": side,
        "quest": min(game.quest, len(game.TEAM_SIZES) - 1) + 1,
        "team_size": game.team_size,
        "quests_won": game.successes,
        "quests_lost": game.failures,
        "rejections_in_a_row": game.rejections,
        "is_leader": game.leader == player,
        "my_turn": game.current_player == player,
        "team_proposed": bool(team),
        "on_team": player in team,
        "team_known_evil": len(known & set(team)),
        "known_evil_count": len(known),
        "last_quest_failed": bool(game.quests) and not game.quests[-1].success,
        "game_over": game.is_over,
        "won": game.winner == side,
    }


def encode(game: AvalonGame, player: int) -> np.ndarray:
    """The numeric observation of ``player`` (blocks in ``OBS_LAYOUT``), as ``int8``.

    It carries the same public and private state as the text view except the discussion:
    seat, role, known evil seats, quest results and teams, leader, rejections, phase,
    proposal, the last resolved vote, whose turn it is, the player's own secret vote,
    winner and assassination target.
    """
    n = game.N_PLAYERS
    parts = {name: np.zeros(size, np.int8) for name, size, _ in game.OBS_LAYOUT}
    parts["seat"][player] = 1
    parts["role"][game.ROLE_NAMES.index(game.roles[player])] = 1
    parts["known_evil"][list(game.known_evil(player))] = 1
    for number, record in enumerate(game.quests):
        parts["quest_result"][number] = record.fails + 1
        parts["quest_teams"][[number * n + seat for seat in record.team]] = 1
    parts["quest"][min(game.quest, len(game.TEAM_SIZES) - 1)] = 1
    parts["leader"][game.leader] = 1
    parts["rejections"][0] = game.rejections
    parts["phase"][game.PHASES.index(game.phase)] = 1
    parts["proposal"][list(game.proposal or ())] = 1
    if game.vote_history:
        parts["last_vote"][:] = [1 if vote else 2 for vote in game.vote_history[-1].votes]
    if game.current_player is not None:
        parts["turn"][game.current_player] = 1
    own = game.pending_vote(player)
    parts["own_vote"][0] = 0 if own is None else (1 if own else 2)
    parts["winner"][0] = {None: 0, "good": 1, "evil": 2}[game.winner]
    if game.assassination_target is not None:
        parts["assassination_target"][game.assassination_target] = 1
    return np.concatenate([parts[name] for name, _, _ in game.OBS_LAYOUT])
