"""Unit tests of the pure Avalon rules (cosplay_envs.avalon.rules) and its parsers."""

from __future__ import annotations

import numpy as np
import pytest

from cosplay_envs.avalon import actions
from cosplay_envs.avalon import text as views
from cosplay_envs.avalon.rules import DEFAULT_ROLES, OBS_HIGH, OBS_LAYOUT, AvalonGame

# Seat 0 Merlin, 1-2 Servants, 3 Minion, 4 Assassin.
ROLES = ["Merlin", "Servant", "Servant", "Minion", "Assassin"]


def game(leader: int = 0, rounds: int = 0, **kwargs) -> AvalonGame:
    return AvalonGame(ROLES, leader, rounds=rounds, **kwargs)


def vote_all(g: AvalonGame, approvals: set[int]) -> None:
    for _ in range(5):
        seat = g.current_player
        g.act(seat, "approve" if seat in approvals else "reject")


def play_quest(g: AvalonGame, team: str, cards: dict[int, str] | None = None) -> None:
    """Propose ``team``, approve it unanimously and play the cards (default success)."""
    g.act(g.leader, team)
    vote_all(g, set(range(5)))
    while g.phase == "quest":
        seat = g.current_player
        g.act(seat, (cards or {}).get(seat, "success"))


def test_team_sizes_follow_2_3_2_3_3():
    g = game()
    sizes = []
    for team in ("0,1", "0,1,3", "0,1", "0,1,3", "0,1,2"):
        sizes.append(g.team_size)
        valid = g.valid_actions(g.leader)
        assert len(valid) == 10  # C(5,2) = C(5,3) = 10 teams
        assert all(len(a.split()[1].split(",")) == g.team_size for a in valid)
        play_quest(g, "propose " + team, {3: "fail"})
    assert sizes == [2, 3, 2, 3, 3]
    assert [q.fails for q in g.quests] == [0, 1, 0, 1, 0]
    assert g.phase == "assassination"  # third success on quest 5


@pytest.mark.parametrize(("approvals", "approved"), [({0, 1}, False), ({0, 1, 2}, True)])
def test_team_needs_a_strict_majority(approvals, approved):
    g = game()
    g.act(0, "propose 0,1")
    vote_all(g, approvals)
    assert g.vote_history[-1].approved is approved
    assert g.phase == ("quest" if approved else "proposal")
    assert g.rejections == (0 if approved else 1)


def test_leader_passes_clockwise_after_every_proposal():
    g = game(leader=3)
    leaders = [g.leader]
    g.act(3, "propose 0,1")
    vote_all(g, set())  # rejected
    leaders.append(g.leader)
    play_quest(g, "propose 1,2")  # approved and played
    leaders.append(g.leader)
    assert leaders == [3, 4, 0]
    assert [r.leader for r in g.vote_history] == [3, 4]


def test_five_rejections_in_a_row_win_for_evil():
    g = game()
    for attempt in range(1, 6):
        assert g.attempt == attempt and not g.is_over
        g.act(g.leader, "propose 0,1")
        vote_all(g, {0, 1})
    assert g.winner == "evil" and g.reason == "five team proposals rejected in a row"
    assert g.phase == "game_over" and g.current_player is None


def test_rejection_track_resets_after_a_quest():
    g = game(rejections=4)
    play_quest(g, "propose 1,2")
    assert g.rejections == 0 and not g.is_over and g.quest == 1


def test_good_player_cannot_fail():
    g = game()
    g.act(0, "propose 1,2")
    vote_all(g, set(range(5)))
    outcome = g.act(1, "fail")
    assert outcome.canonical == "success"
    assert outcome.illegal_reason == "good players can only play Success; played success"
    assert g.valid_actions(2) == ["success"]
    g.act(2, "I will sabotage this")
    assert g.quests[-1].fails == 0 and g.quests[-1].success


def test_one_fail_sinks_a_quest_and_only_the_count_is_shown():
    g = game()
    play_quest(g, "propose 2,3", {3: "fail"})
    assert g.quests[-1].fails == 1 and not g.quests[-1].success
    assert g.failures == 1 and g.successes == 0
    text = views.render_text(g, 1)
    assert "quest 1: FAIL (team 2,3, 1 fail cards)" in text
    assert "player_3 played" not in text


def test_evil_can_choose_either_card():
    g = game()
    g.act(0, "propose 3,4")
    vote_all(g, set(range(5)))
    assert g.valid_actions(3) == ["success", "fail"]
    g.act(3, "success")
    g.act(4, "success")
    assert g.quests[-1].success


def test_three_failed_quests_win_for_evil():
    g = game(fails=[1, 1])
    play_quest(g, "propose 3,4", {4: "fail"})
    assert g.winner == "evil" and g.reason == "three quests failed"


def three_successes(rounds: int = 0) -> AvalonGame:
    g = game(rounds=rounds, fails=[0, 0])
    while g.phase != "proposal":
        g.act(g.current_player, "pass")
    play_quest(g, "propose 0,1")
    return g


def test_three_successes_lead_to_evil_talk_then_assassination():
    g = three_successes(rounds=1)
    assert g.phase == "evil_discussion" and not g.is_over
    assert g.current_player == 3  # the Minion first, then the Assassin
    g.act(3, "say player 0 rejected every dirty team")
    assert g.current_player == 4 and g.phase == "evil_discussion"
    g.act(4, "say agreed")
    assert g.phase == "assassination" and g.current_player == 4
    assert g.valid_actions(4) == ["assassinate 0", "assassinate 1", "assassinate 2"]
    assert [m.quest for m in g.messages[-2:]] == [-1, -1]


def test_assassinating_merlin_wins_for_evil():
    g = three_successes()
    assert g.phase == "assassination"
    g.act(4, "I assassinate player 0")
    assert (g.winner, g.reason, g.assassination_target) == ("evil", "the Assassin named Merlin", 0)


def test_missing_merlin_wins_for_good():
    g = three_successes()
    g.act(4, "assassinate 2")
    assert g.winner == "good" and g.assassination_target == 2


def test_assassinating_an_evil_player_is_refused():
    g = three_successes()
    first = g.act(4, "assassinate 3")
    assert first.canonical == "refused"
    assert "player 3 is evil" in first.illegal_reason
    assert g.phase == "assassination" and not g.is_over
    second = g.act(4, "nobody")
    assert second.canonical == "refused" and "could not read a seat" in second.illegal_reason
    third = g.act(4, "assassinate 4")  # himself: third refusal, default lowest good seat
    assert third.canonical == "assassinate 0" and "default" in third.illegal_reason
    assert g.winner == "evil"


def test_knowledge_per_role():
    g = game()
    assert g.known_evil(0) == (3, 4)  # Merlin
    assert g.known_evil(1) == g.known_evil(2) == ()  # Servants
    assert g.known_evil(3) == g.known_evil(4) == (3, 4)  # evil see each other
    servant = views.render_text(g, 1)
    assert "Minion" not in servant.split("Rules:")[0] and "You know no one" in servant
    assert "You see the evil players: player_3, player_4" in views.render_text(g, 0)
    assert "Your fellow evil player: player_4 (Assassin)" in views.render_text(g, 3)


def test_seed_deals_every_role_and_leader_to_every_seat():
    seen_roles, seen_leaders = set(), set()
    rng = np.random.default_rng(0)
    for _ in range(300):
        g = AvalonGame.random(rng)
        assert sorted(g.roles) == sorted(DEFAULT_ROLES)
        seen_roles |= {(seat, role) for seat, role in enumerate(g.roles)}
        seen_leaders.add(g.leader)
    assert len(seen_roles) == 20 and seen_leaders == {0, 1, 2, 3, 4}


@pytest.mark.parametrize("rounds", [1, 2])
def test_discussion_each_player_speaks_once_per_round_from_the_leader(rounds):
    g = game(leader=2, rounds=rounds)
    speakers = []
    while g.phase == "discussion":
        speakers.append(g.current_player)
        g.act(g.current_player, f"say hello from {g.current_player}")
    assert speakers == [2, 3, 4, 0, 1] * rounds
    assert g.phase == "proposal" and g.messages[0].text == "hello from 2"


def test_rounds_zero_turns_discussion_off():
    g = game(rounds=0)
    assert g.phase == "proposal" and g.current_player == 0


def test_votes_are_secret_until_everyone_voted():
    g = game()
    g.act(0, "propose 0,1")
    g.act(0, "approve")
    g.act(1, "reject")
    assert g.pending_vote(0) is True and g.votes_cast == 2 and g.vote_history == []
    assert "You voted approve" in views.render_text(g, 0)
    other = views.render_text(g, 2)
    assert "Votes cast: 2 of 5" in other and "You voted" not in other
    assert views.encode(g, 2)[-7] == 0  # own_vote of a player who has not voted
    for seat in (2, 3, 4):
        g.act(seat, "approve")
    assert g.vote_history[-1].votes == (True, False, True, True, True)


def test_unreadable_actions_get_documented_defaults():
    g = game(leader=3)
    proposal = g.act(3, "I pick the best team")
    assert proposal.canonical == "propose 3,4" and "default" in proposal.illegal_reason
    vote = g.act(3, "hmm")
    assert vote.canonical == "reject" and "default: reject" in vote.illegal_reason
    for seat in (4, 0, 1, 2):
        g.act(seat, "yes")
    card = g.act(3, "???")
    assert card.canonical == "success" and "default: success" in card.illegal_reason


def test_acting_out_of_turn_is_a_caller_error():
    g = game()
    with pytest.raises(ValueError, match="turn"):
        g.act(1, "propose 0,1")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("approve", True),
        ("I approve.", True),
        ("Yes!", True),
        ("I do not approve", False),
        ("I don't approve of this team", False),
        ("reject", False),
        ("No.", False),
        ("No, I do not approve", False),
        ("I disapprove", False),
        ("I won't reject it", True),
        ("whatever", None),
        ("", None),
    ],
)
def test_parse_vote(text, expected):
    assert actions.parse_vote(text) is expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("success", True),
        ("I will not fail", True),
        ("Fail.", False),
        ("sabotage", False),
        ("pass", True),
        ("dunno", None),
    ],
)
def test_parse_quest_card(text, expected):
    assert actions.parse_quest_card(text) is expected


@pytest.mark.parametrize(
    ("text", "size", "expected"),
    [
        ("propose 0,2,3", 3, (0, 2, 3)),
        ("Team: [1, 3]", 2, (1, 3)),
        ("Team for quest 2: [3, 1]", 2, (1, 3)),
        ("player_4 and player_0", 2, (0, 4)),
        ("propose 1,1,2", 2, (1, 2)),
        ("propose 1,2,3", 2, None),
        ("propose 0,7", 2, None),
        ("nobody", 2, None),
    ],
)
def test_parse_team(text, size, expected):
    assert actions.parse_team(text, size, 5) == expected


def test_parse_target_and_message():
    assert actions.parse_target("assassinate player_4", 5) == 4
    assert actions.parse_target("assassinate 9", 5) is None
    assert actions.parse_message("say:   I   trust player 2 ") == "I trust player 2"
    assert actions.parse_message("pass") == "" and actions.parse_message("say pass.") == ""
    assert len(actions.parse_message("x" * 1000)) == actions.MESSAGE_MAX_LENGTH


def test_numeric_observation_stays_in_bounds_and_encodes_private_state():
    g = game()
    merlin, servant = views.encode(g, 0), views.encode(g, 1)
    assert merlin.shape == OBS_HIGH.shape == (84,)
    assert merlin.dtype == np.int8 and (merlin <= OBS_HIGH).all()
    assert list(merlin[9:14]) == [0, 0, 0, 1, 1] and list(servant[9:14]) == [0] * 5
    play_quest(g, "propose 2,3", {3: "fail"})
    assert views.encode(g, 1)[14] == 2  # quest 1: 1 + one Fail card


def test_predicates_describe_the_players_view():
    g = game()
    g.act(0, "propose 0,3")
    merlin, servant = views.predicates(g, 0), views.predicates(g, 1)
    assert merlin["team_known_evil"] == 1 and servant["team_known_evil"] == 0
    assert merlin["on_team"] and not servant["on_team"]
    assert merlin["is_leader"] and merlin["phase"] == "vote" and merlin["side"] == "good"
    assert servant["rejections_in_a_row"] == 0 and servant["quests_won"] == 0


def test_invalid_construction_is_rejected():
    with pytest.raises(ValueError, match="roles"):
        AvalonGame(["Merlin"] * 5, 0)
    with pytest.raises(ValueError, match="leader"):
        AvalonGame(ROLES, 5)
    with pytest.raises(ValueError, match="decided"):
        AvalonGame(ROLES, 0, fails=[0, 0, 0])
    with pytest.raises(ValueError, match="fails"):
        AvalonGame(ROLES, 0, fails=[3])


def blocks(vector: np.ndarray) -> dict[str, list[int]]:
    """Split a numeric observation into its named ``OBS_LAYOUT`` blocks."""
    out, start = {}, 0
    for name, size, _ in OBS_LAYOUT:
        out[name] = vector[start : start + size].tolist()
        start += size
    assert start == vector.shape[0]
    return out


def test_numeric_observation_blocks_hold_public_and_private_state():
    g = game(leader=1)
    play_quest(g, "propose 2,3", {3: "fail"})  # quest 1 fails; the leader passes to seat 2
    g.act(2, "propose 0,1,4")
    g.act(2, "approve")
    g.act(3, "reject")
    servant, minion = blocks(views.encode(g, 2)), blocks(views.encode(g, 3))
    public = {
        "quest_result": [2, 0, 0, 0, 0],
        "quest_teams": [0, 0, 1, 1, 0] + [0] * 20,
        "quest": [0, 1, 0, 0, 0],
        "leader": [0, 0, 1, 0, 0],
        "rejections": [0],
        "phase": [0, 0, 1, 0, 0, 0, 0],
        "proposal": [1, 1, 0, 0, 1],
        "last_vote": [1, 1, 1, 1, 1],  # the revealed unanimous vote on quest 1
        "turn": [0, 0, 0, 0, 1],
        "winner": [0],
        "assassination_target": [0] * 5,
    }
    assert {k: servant[k] for k in public} == public == {k: minion[k] for k in public}
    # Private state: seat, role, knowledge and one's own still-secret vote.
    assert (servant["seat"], servant["role"], servant["known_evil"], servant["own_vote"]) == (
        [0, 0, 1, 0, 0],
        [0, 1, 0, 0],
        [0, 0, 0, 0, 0],
        [1],
    )
    assert (minion["seat"], minion["role"], minion["known_evil"], minion["own_vote"]) == (
        [0, 0, 0, 1, 0],
        [0, 0, 1, 0],
        [0, 0, 0, 1, 1],
        [2],
    )


def test_predicates_per_player_exact():
    g = game(rejections=2, fails=[1])
    g.act(0, "propose 0,3,4")
    assert views.predicates(g, 0) == {
        "phase": "vote",
        "role": "Merlin",
        "side": "good",
        "quest": 2,
        "team_size": 3,
        "quests_won": 0,
        "quests_lost": 1,
        "rejections_in_a_row": 2,
        "is_leader": True,
        "my_turn": True,
        "team_proposed": True,
        "on_team": True,
        "team_known_evil": 2,
        "known_evil_count": 2,
        "last_quest_failed": True,
        "game_over": False,
        "won": False,
    }
    servant = views.predicates(g, 1)
    assert (servant["is_leader"], servant["my_turn"], servant["on_team"]) == (False, False, False)
    assert (servant["team_known_evil"], servant["known_evil_count"], servant["side"]) == (
        0,
        0,
        "good",
    )
    assert views.predicates(g, 4)["team_known_evil"] == 2 and views.predicates(g, 4)["on_team"]
