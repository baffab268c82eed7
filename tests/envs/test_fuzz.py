"""Fuzz and fault tests of the envs, kept in the suite: seeded, bounded, a few seconds each.

Counts at these sizes, and at the larger sizes of ``docs/reliability.md``, are the
reliability figures; any failure here prints the inputs that caused it.
"""

from __future__ import annotations

import importlib.util
import time
import warnings

import gymnasium as gym
import pytest
from action_fuzz import run as fuzz_actions
from scenario_fuzz import BASES
from scenario_fuzz import run as fuzz_scenarios

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_envs import avalon_v0
from cosplay_envs.core import ScenarioError

HAS_DIPLOMACY = importlib.util.find_spec("diplomacy") is not None
HAS_MARIO = importlib.util.find_spec("nes_py") is not None
needs_diplomacy = pytest.mark.skipif(not HAS_DIPLOMACY, reason="needs the diplomacy extra")
needs_mario = pytest.mark.skipif(not HAS_MARIO, reason="needs the mario extra")

GYM_IDS = {
    "2048": "cosplay/2048-v0",
    "tetris": "cosplay/Tetris-v0",
    "candy": "cosplay/Candy-v0",
    "mario": "cosplay/SuperMario-v0",
}


def _diplomacy():
    from cosplay_envs import diplomacy_v0

    return diplomacy_v0.env()


def _resetter(game: str):
    """``reset(state)`` of a fresh env of ``game``, then one step (a loaded state must play)."""
    if game in GYM_IDS:
        env = gym.make(GYM_IDS[game], disable_env_checker=True).unwrapped

        def reset(state):
            obs, _ = env.reset(seed=0, options={"state": state})
            mask = obs.get("action_mask") if isinstance(obs, dict) else None
            env.step(int(mask.argmax()) if mask is not None and mask.any() else 0)

        return reset
    env = avalon_v0.env() if game == "avalon" else _diplomacy()

    def reset_aec(state):
        env.reset(seed=0, options={"state": state})
        env.observe(env.agent_selection)

    return reset_aec


GAMES = [
    "2048",
    "tetris",
    "candy",
    pytest.param("mario", marks=needs_mario),
    "avalon",
    pytest.param("diplomacy", marks=needs_diplomacy),
]


@pytest.mark.parametrize("game", GAMES)
def test_scenario_mutations_load_or_are_refused(game):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # env warnings are not what this test is about
        counts = fuzz_scenarios(game, _resetter(game), tries=300, seed=0)
    assert counts["failures"] == [], "\n".join(counts["failures"][:5])
    assert counts["tries"] == 300 and counts["refused"] > 0
    assert counts["loaded"] + counts["refused"] == 300


@pytest.mark.parametrize(
    "make_env",
    [
        pytest.param(avalon_v0.env, id="avalon"),
        pytest.param(_diplomacy, id="diplomacy", marks=needs_diplomacy),
    ],
)
def test_hostile_action_strings_never_raise(make_env):
    counts = fuzz_actions(make_env, tries=1500, seed=0)
    assert counts["failures"] == [], "\n".join(counts["failures"][:5])
    assert counts["tries"] == 1500


def test_avalon_long_number_is_no_seat():
    env = avalon_v0.env()
    env.reset(seed=0)
    env.step("propose " + "9" * 5000)  # read as no team: the documented default, no raise
    assert env.agents


@pytest.mark.parametrize(
    ("game", "state", "message"),
    [
        ("avalon", {**BASES["avalon"], "bogus": 1}, "unknown scenario field(s) 'bogus'"),
        pytest.param(
            "diplomacy",
            {**BASES["diplomacy"], "phase_procesed": 1},
            "unknown scenario field(s) 'phase_procesed'",
            marks=needs_diplomacy,
        ),
        pytest.param(
            "diplomacy",
            {**BASES["diplomacy"], "units": {"FRANCE": ["A PAR"], "france": ["A MAR"]}},
            "field 'units' names 'FRANCE' twice (keys differ only in case)",
            marks=needs_diplomacy,
        ),
        ("2048", {**BASES["2048"], "score": 10**5000}, "an integer too long to print"),
        ("tetris", {**BASES["tetris"], "lines": -1}, "field 'lines' must be an integer from 0"),
        ("tetris", {**BASES["tetris"], "queue": [10**5000]}, "field 'queue' must be a list"),
        ("candy", {**BASES["candy"], "Score": 1}, "unknown scenario field(s) 'Score'"),
        pytest.param(
            "mario",
            {"start_noops": 12000},
            "field 'start_noops' must be an integer from 0 to 1000, got 12000",
            marks=needs_mario,
        ),
    ],
)
def test_scenario_errors_are_the_same_kind_in_every_game(game, state, message):
    reset = _resetter(game)
    started = time.perf_counter()
    with pytest.raises(ScenarioError) as info:
        reset(state)
    assert message in str(info.value), str(info.value)
    assert time.perf_counter() - started < 5  # refused up front, not after emulating
