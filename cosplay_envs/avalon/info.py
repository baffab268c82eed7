"""What each Avalon player's ``info`` holds: legal actions, predicates and the public record.

Why a module of its own: the adapter (:mod:`cosplay_envs.avalon.env`) maps the rules onto the
AEC API; the info dict is a view of the game for one seat, the same in the AEC and the parallel
env, and what the harness records and the skill bank reads. Building it is a pure function of
the game, the seat, that seat's score and its last action's outcome, kept here so the adapter
stays a thin map. Only what the seat may know goes in; the roles only once the game is over.
"""

from __future__ import annotations

from typing import Any

from cosplay_envs.avalon import rules
from cosplay_envs.avalon import text as views
from cosplay_envs.core import json_safe

__all__ = ["player_info"]


def player_info(
    game: rules.AvalonGame, seat: int, score: float, outcome: rules.Outcome | None
) -> dict[str, Any]:
    """The JSON-safe ``info`` of ``seat`` (see the env card's Info section)."""
    talking = game.current_player == seat and game.phase in {"discussion", "evil_discussion"}
    info: dict[str, Any] = {
        "valid_actions": game.valid_actions(seat),
        "action_templates": ["say <message>"] if talking else [],
        "predicates": views.predicates(game, seat),
        "score": score,
        "seat": seat,
        "role": game.roles[seat],
        "known_evil": list(game.known_evil(seat)),
        "phase": game.phase,
        "quest": min(game.quest, len(rules.TEAM_SIZES) - 1) + 1,
        "team_size": game.team_size,
        "leader": game.leader,
        "proposal": list(game.proposal or ()),
        "rejections": game.rejections,
        "quests": [{"team": list(q.team), "fails": q.fails} for q in game.quests],
        "votes": [
            {
                "quest": v.quest + 1,
                "attempt": v.attempt,
                "leader": v.leader,
                "team": list(v.team),
                "votes": list(v.votes),
                "approved": v.approved,
            }
            for v in game.vote_history
        ],
    }
    if outcome is not None:
        info["last_action"] = outcome.canonical
        if outcome.illegal_reason is not None:
            info["illegal_reason"] = outcome.illegal_reason
    if game.is_over:
        info.update(
            winner=game.winner,
            reason=game.reason,
            roles=list(game.roles),
            assassination_target=game.assassination_target,
        )
    return json_safe(info)
