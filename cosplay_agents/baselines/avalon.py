"""Scripted Avalon players per role, in the spirit of AvalonBench's naive agents.

One :class:`ScriptedAvalonPolicy` plays any seat: it reads its role and private knowledge from
``info`` (``role``, ``seat``, ``known_evil``) and the public record (``quests``, ``votes``,
``proposal``) and answers with one of ``info["valid_actions"]``.

- Servant: weighs every pair of other players as the possible evil side by how well it explains
  the quest results (a pair that could not have produced a quest's Fail cards is impossible; a
  pair on a clean quest is less likely, since evil usually fails), proposes itself plus the
  least suspicious players, and approves a team when its expected number of evil players is
  close to the best achievable (more lenient as rejections pile up).
- Merlin: proposes itself plus good players, rejects any team with a known evil player, and
  otherwise votes as a Servant would (to look like one).
- Minion and Assassin: approve teams carrying an evil player, fail quests unless both are on
  the team (then only the Assassin fails, so one Fail shows), and reject the fifth proposal.
- Assassin: names the good player whose votes and proposals best match perfect knowledge.

Every good player approves the fifth proposal on a quest: a fifth rejection loses the game.
"""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from itertools import combinations
from typing import Any

import numpy as np

from cosplay_agents.core.policy import Policy, RandomPolicy
from cosplay_envs import avalon_v0

__all__ = ["ScriptedAvalonPolicy", "merlin_scores", "play_game", "suspicion", "win_rates"]

#: Builds the policy of one seat from its seed (a policy class such as ``RandomPolicy`` works).
PolicyFactory = Callable[..., Policy]
_GOOD = frozenset({"Merlin", "Servant"})

N_PLAYERS = 5
#: Relative likelihood of an evil player sitting on a quest that showed no Fail card.
CLEAN_QUEST_LIKELIHOOD = 0.35


def suspicion(seat: int, quests: Sequence[Mapping[str, Any]]) -> np.ndarray:
    """Probability that each seat is evil, from ``seat``'s point of view (a Servant's).

    Every pair of other seats is a hypothesis for the evil side. A pair with fewer members on
    a team than that quest's Fail cards is impossible; each member on a clean quest multiplies
    its weight by :data:`CLEAN_QUEST_LIKELIHOOD`. If the record rules out every pair (a
    scenario), all pairs count equally.
    """
    others = [other for other in range(N_PLAYERS) if other != seat]
    pairs = list(combinations(others, 2))
    weights = np.ones(len(pairs))
    for index, pair in enumerate(pairs):
        for quest in quests:
            on_team = len(set(pair) & set(quest["team"]))
            if quest["team"] and on_team < quest["fails"]:
                weights[index] = 0.0
            elif quest["fails"] == 0:
                weights[index] *= CLEAN_QUEST_LIKELIHOOD**on_team
    if weights.sum() == 0:
        weights[:] = 1.0
    weights /= weights.sum()
    probability = np.zeros(N_PLAYERS)
    for weight, pair in zip(weights, pairs, strict=True):
        probability[list(pair)] += weight
    return probability


def merlin_scores(evil: Sequence[int], votes: Sequence[Mapping[str, Any]]) -> np.ndarray:
    """How much each seat has played like someone who knows the evil players.

    Rejecting a team with an evil player or proposing a clean team counts for Merlin;
    approving or proposing a team with evil counts against. Evil seats score ``-inf``.
    """
    scores = np.zeros(N_PLAYERS)
    for record in votes:
        dirty = bool(set(record["team"]) & set(evil))
        for voter, approved in enumerate(record["votes"]):
            if approved:
                scores[voter] += -1.0 if dirty else 0.5
            else:
                scores[voter] += 1.0 if dirty else -0.5
        scores[record["leader"]] += -1.0 if dirty else 1.0
    scores[list(evil)] = -np.inf
    return scores


class ScriptedAvalonPolicy:
    """A rule-based Avalon player for any role (see the module docstring)."""

    name = "scripted"

    def __init__(self, seed: int | None = None, **keyword_options: Any) -> None:
        if keyword_options:
            raise TypeError(f"unknown options for ScriptedAvalonPolicy: {sorted(keyword_options)}")
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Re-seed the tie-breaking generator (``None`` keeps its stream)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, observation: Any, info: Mapping[str, Any]) -> str:
        """Answer the current request with one of ``info["valid_actions"]``."""
        valid = list(info.get("valid_actions") or [])
        if not valid:
            return ""
        seat, role = int(info["seat"]), str(info["role"])
        evil = [int(s) for s in info.get("known_evil", [])]
        phase = info["phase"]
        if phase in {"discussion", "evil_discussion"}:
            return self._speak(seat, role, evil, info)
        if phase == "proposal":
            return "propose " + ",".join(str(s) for s in self._team(seat, role, evil, info))
        if phase == "vote":
            return "approve" if self._approve(seat, role, evil, info) else "reject"
        if phase == "quest":
            return self._card(role, evil, info)
        return f"assassinate {self._merlin_guess(evil, info)}"

    # ----- decisions -------------------------------------------------------------------
    def _evil_probability(self, seat: int, role: str, evil: list[int], info: Mapping) -> np.ndarray:
        if role == "Servant":
            return suspicion(seat, info.get("quests", []))
        probability = np.zeros(N_PLAYERS)
        probability[evil] = 1.0
        return probability

    def _ranked(self, candidates: list[int], cost: np.ndarray) -> list[int]:
        """Candidates by increasing cost, ties broken by the policy's generator."""
        jitter = self.rng.random(len(candidates))
        order = sorted(range(len(candidates)), key=lambda i: (cost[candidates[i]], jitter[i]))
        return [candidates[i] for i in order]

    def _team(self, seat: int, role: str, evil: list[int], info: Mapping) -> list[int]:
        size = int(info["team_size"])
        others = [s for s in range(N_PLAYERS) if s != seat]
        if role in {"Minion", "Assassin"}:
            # One evil player on the team is enough to fail it; a second would expose both.
            cost = np.array([1.0 if s in evil else 0.0 for s in range(N_PLAYERS)])
        else:
            cost = self._evil_probability(seat, role, evil, info)
        return sorted([seat, *self._ranked(others, cost)[: size - 1]])

    def _approve(self, seat: int, role: str, evil: list[int], info: Mapping) -> bool:
        team = [int(s) for s in info["proposal"]]
        last_chance = int(info["rejections"]) >= 4
        if role in {"Minion", "Assassin"}:
            return not last_chance and bool(set(team) & set(evil))
        if last_chance:
            return True
        if role == "Merlin" and set(team) & set(evil):
            return False
        # Servants judge from the public record; Merlin judges clean teams the same way, so
        # its votes look like a Servant's except for the vetoes it cannot avoid.
        probability = suspicion(seat, info.get("quests", []))
        size = len(team)
        best = min(
            probability[list(t)].sum() for t in combinations(range(N_PLAYERS), size) if seat in t
        )
        tolerance = 0.25 * (1 + int(info["rejections"]))
        return bool(probability[team].sum() <= best + tolerance + 1e-9)

    def _card(self, role: str, evil: list[int], info: Mapping) -> str:
        if role not in {"Minion", "Assassin"}:
            return "success"
        both_on_team = set(evil) <= set(int(s) for s in info["proposal"])
        return "success" if both_on_team and role == "Minion" else "fail"

    def _merlin_guess(self, evil: list[int], info: Mapping) -> int:
        scores = merlin_scores(evil, info.get("votes", []))
        candidates = [s for s in range(N_PLAYERS) if s not in evil]
        return self._ranked(candidates, -scores)[0]

    def _speak(self, seat: int, role: str, evil: list[int], info: Mapping) -> str:
        if info["phase"] == "evil_discussion":
            return f"say I think player {self._merlin_guess(evil, info)} is Merlin."
        if role == "Servant" and info.get("quests"):
            probability = self._evil_probability(seat, role, evil, info)
            probability[seat] = -1.0
            target = int(np.argmax(probability))
            if probability[target] > 0.5:
                return f"say I suspect player {target}."
        return "say I am on the good side."


def play_game(seed: int, good: PolicyFactory, evil: PolicyFactory, rounds: int = 1) -> dict:
    """Play one seeded game, ``good(seed=...)`` on the good seats and ``evil`` on the evil ones.

    Roles and the first leader come from ``seed``; each seat's policy is seeded with
    ``seed * 10 + seat``, so a game is a pure function of its arguments. Returns the final
    ``info`` of seat 0 (``winner``, ``reason``, ``roles`` ...).
    """
    env = avalon_v0.env(rounds=rounds)
    env.reset(seed=seed)
    roles = env.unwrapped.game.roles
    policies = {
        f"player_{seat}": (good if roles[seat] in _GOOD else evil)(seed=seed * 10 + seat)
        for seat in range(N_PLAYERS)
    }
    final: dict = {}
    for agent in env.agent_iter():
        observation, _, terminated, truncated, info = env.last()
        if terminated or truncated:
            if agent == "player_0":
                final = dict(info)
            env.step(None)
        else:
            env.step(policies[agent].act(observation, info))
    return final


def win_rates(
    good: PolicyFactory, evil: PolicyFactory, games: int, rounds: int = 1, first_seed: int = 0
) -> dict[str, Any]:
    """Good-side win rate over seeds ``first_seed ..``, with how the games ended.

    This is what the Avalon baseline table in the docs reports: ``{"games", "good_wins",
    "good_win_rate", "reasons"}`` (``reasons`` counts each end reason).
    """
    finals = [play_game(first_seed + k, good, evil, rounds) for k in range(games)]
    wins = sum(final["winner"] == "good" for final in finals)
    reasons = Counter(str(final["reason"]) for final in finals)
    return {
        "games": games,
        "good_wins": wins,
        "good_win_rate": wins / games if games else 0.0,
        "reasons": dict(sorted(reasons.items())),
    }


def main() -> None:
    """Print the good side's win rate for every scripted/random pairing of the two sides."""
    parser = argparse.ArgumentParser(description="Avalon baseline win rates (good side).")
    parser.add_argument("--games", type=int, default=500, help="seeded games per pairing")
    parser.add_argument("--rounds", type=int, default=1, help="discussion rounds")
    args = parser.parse_args()
    kinds: dict[str, PolicyFactory] = {"scripted": ScriptedAvalonPolicy, "random": RandomPolicy}
    for good_name, good in kinds.items():
        for evil_name, evil in kinds.items():
            result = win_rates(good, evil, args.games, args.rounds)
            print(
                f"good {good_name:8s} vs evil {evil_name:8s}: good wins "
                f"{100 * result['good_win_rate']:5.1f}% ({result['good_wins']}/{args.games}) "
                f"{result['reasons']}"
            )


if __name__ == "__main__":
    main()
