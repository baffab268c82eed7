"""Super Mario Bros env on the real game: RAM decoding in known 1-1 situations, API, determinism."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import textwrap
import warnings

import gymnasium as gym
import numpy as np
import pytest

# The extra cannot be installed before Python 3.13; there (only) these tests are skipped. On
# 3.13+ a missing extra is a failure, not a skip: CI installs it and must run them.
if sys.version_info < (3, 13):
    pytest.skip(
        "the mario extra needs Python >= 3.13: pip install 'cosplay[mario]'",
        allow_module_level=True,
    )

import cosplay_envs  # noqa: E402,F401
from cosplay_envs.core import ScenarioError  # noqa: E402
from cosplay_envs.mario.env import ACTIONS, SuperMarioEnv  # noqa: E402

pytestmark = pytest.mark.mario

# A fixed 1-1 run from a zero-noop start (run-length: action id, steps) that ends on the ground
# 55 px before the first pit.
TO_FIRST_PIT = [
    (1, 37),
    (2, 4),
    (1, 18),
    (2, 6),
    (1, 4),
    (2, 6),
    (1, 9),
    (2, 8),
    (1, 7),
    (2, 4),
    (1, 6),
    (2, 7),
    (0, 1),
    (2, 10),
    (1, 12),
    (2, 9),
    (1, 1),
    (2, 10),
    (1, 7),
]


def expand(runs):
    return [action for action, count in runs for _ in range(count)]


@pytest.fixture(scope="module")
def env():
    environment = SuperMarioEnv(render_mode="ansi")
    yield environment
    environment.close()


def test_first_goomba_pipe_and_blocks_after_30_right_steps(env):
    obs, info = env.reset(options={"state": {"start_noops": 0, "actions": [1] * 30}})
    assert (info["x_pos"], info["y_pos"], info["steps"], info["distance"]) == (226, 176, 30, 186)
    text = obs["text"]
    assert "goomba: dx=+102 (6.4 tiles), dy=-8" in text
    assert "pipe 14 tiles ahead (206 px), 2 tiles tall" in text  # 1-1's first pipe, x=448
    assert "question blocks 2 tiles ahead (14 px), 4 tiles up" in text
    predicates = info["predicates"]
    assert predicates["enemy_ahead_px"] == 102 and not predicates["enemy_close_ahead"]
    assert (predicates["pipe_distance_px"], predicates["pipe_height"]) == (206, 2)
    assert predicates["on_ground"] and not predicates["gap_ahead"]
    assert obs["observation"][10, 4] == 8  # Mario in the grid


def test_first_pit_reported_with_distance_and_width(env):
    obs, info = env.reset(options={"state": {"start_noops": 0, "actions": expand(TO_FIRST_PIT)}})
    assert info["x_pos"] == 1033
    assert "gap/pit 4 tiles ahead (55 px), 2 tiles wide" in obs["text"]
    predicates = info["predicates"]
    assert predicates["gap_ahead"] and predicates["gap_distance_px"] == 55
    assert predicates["gap_width"] == 2
    assert list(obs["observation"][11, 8:10]) == [0, 0]  # the pit's two columns in the grid


def test_walking_into_the_goomba_terminates_on_death(env):
    env.reset(options={"state": {"start_noops": 0}})
    steps = 0
    terminated = truncated = False
    while not terminated and steps < 60:
        _, reward, terminated, truncated, info = env.step(1)
        steps += 1
    assert terminated and not truncated and steps == 40
    assert info["package_reward_parts"]["death"] == -25.0
    assert reward == sum(info["reward_parts"].values())
    with pytest.raises(RuntimeError, match="reset"):
        env.step(1)


def test_check_env_without_warnings():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        made = gym.make("cosplay/SuperMario-v0", render_mode="ansi")
        check_env(made.unwrapped)
        with pytest.warns(UserWarning, match="different from the unwrapped"):
            check_env(made)
        made.close()
    assert made.spec.max_episode_steps == 200


def test_spaces_actions_and_render(env):
    obs, info = env.reset(seed=5)
    assert env.action_space.n == 7 and info["valid_actions"] == list(ACTIONS)
    assert obs in env.observation_space
    assert obs["action_mask"].tolist() == [1] * 7
    assert env.render() == obs["text"]
    with pytest.raises(ValueError, match="outside the action space"):
        env.step(7)


def test_reward_is_progress_plus_clock_when_no_coins(env):
    _, info = env.reset(options={"state": {"start_noops": 0}})
    time0 = info["time"]
    total = 0.0
    for _ in range(20):
        _, reward, _, _, info = env.step(1)
        assert reward == sum(info["reward_parts"].values())
        total += reward
    assert info["coins"] == 0 and info["distance"] == info["x_max"] - 40 > 0
    assert total == info["distance"] + (info["time"] - time0)
    assert json.loads(json.dumps(info)) == info


def test_seeds_vary_starts_and_repeat_exactly(env):
    starts = {env.reset(seed=seed)[1]["start_noops"] for seed in range(8)}
    assert len(starts) > 1

    def run(seed):
        obs, info = env.reset(seed=seed)
        trace = [obs["text"]]
        for action in [1, 2, 2, 1, 0, 1, 5, 3]:
            obs, reward, *_, info = env.step(action)
            trace.append((obs["text"], reward, json.dumps(info, sort_keys=True)))
        return trace

    assert run(3) == run(3)


SCRIPT = """
import hashlib, json, sys
from cosplay_envs.mario.env import SuperMarioEnv
env = SuperMarioEnv()
obs, info = env.reset(seed=11)
digest = hashlib.sha256(obs["text"].encode())
for action in [1] * 10 + [2] * 6 + [1] * 10:
    obs, reward, term, trunc, info = env.step(action)
    digest.update(obs["text"].encode() + obs["observation"].tobytes())
    digest.update(json.dumps([reward, info], sort_keys=True).encode())
print(digest.hexdigest())
"""


def test_determinism_across_processes():
    outputs = {
        subprocess.run(
            [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True
        ).stdout.strip()
        for _ in range(2)
    }
    assert len(outputs) == 1 and len(outputs.pop()) == 64


def test_snapshot_round_trip(env):
    env.reset(seed=2)
    for _ in range(25):
        env.step(1)
    snap = env.snapshot()

    def continue_run():
        out = []
        for action in [2] * 6 + [1] * 6:
            obs, reward, _, _, info = env.step(action)
            out.append((obs["text"], obs["observation"].tobytes(), reward, info))
        return out

    first = continue_run()
    obs, info = env.reset(options={"state": snap})
    assert info["steps"] == 25
    assert continue_run() == first


@pytest.mark.parametrize(
    ("state", "field"),
    [
        ("level 1-1", "state"),
        ({"actions": [1]}, "start_noops"),
        ({"start_noops": -1}, "start_noops"),
        ({"start_noops": 0, "actions": [9]}, "actions"),
        ({"start_noops": 0, "actions": [1] * 60}, "actions"),
    ],
)
def test_malformed_scenarios_name_the_field(env, state, field):
    with pytest.raises(ScenarioError, match=f"'{field}'"):
        env.reset(options={"state": state})


def test_snapshot_of_another_stage_is_rejected(env):
    other = SuperMarioEnv(stage=2)
    other.reset(seed=0)
    snap = other.snapshot()
    other.close()
    other.close()  # closing twice is allowed
    with pytest.raises(ScenarioError, match="1-2"):
        env.reset(options={"state": snap})


def test_bad_keywords():
    with pytest.raises(ValueError, match="world"):
        SuperMarioEnv(world=9)
    with pytest.raises(ValueError, match="frame_skip"):
        SuperMarioEnv(frame_skip=0)


def test_grid_is_int8_and_within_codes(env):
    obs, _ = env.reset(seed=0)
    grid = obs["observation"]
    assert grid.dtype == np.int8 and grid.shape == (13, 16)
    assert int(grid.min()) >= 0 and int(grid.max()) <= 8
    assert hashlib.sha256(grid.tobytes()).hexdigest()  # stable bytes (used by recorders)


def test_first_question_block_pays_the_coin_term(env):
    env.reset(options={"state": {"start_noops": 0, "actions": [1] * 31}})
    parts = []
    for _ in range(3):  # jump straight up under 1-1's first question block (x=256)
        _, reward, terminated, _, info = env.step(3)
        parts.append(info["reward_parts"]["coins"])
    assert parts == [0.0, 0.0, 5.0] and not terminated
    assert info["coins"] == 1 and info["package_reward_parts"]["coins"] == 5.0
    assert reward == sum(info["reward_parts"].values())


def test_truncates_at_the_step_cap_not_before():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        made = gym.make("cosplay/SuperMario-v0", max_episode_steps=12)
    made.reset(seed=0)
    ends = [made.step(1)[2:4] for _ in range(12)]
    made.close()
    assert ends == [(False, False)] * 11 + [(False, True)]


def test_env_card_example_is_the_real_text(env):
    obs, _ = env.reset(options={"state": {"start_noops": 0, "actions": [1] * 30}})
    card = SuperMarioEnv.__doc__
    example = card[card.index("Example (1-1") : card.index("## Scenario format")].split("::")[1]
    assert textwrap.dedent(example).strip("\n") == obs["text"]
