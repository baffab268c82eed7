"""Vector envs: async (shared memory, the default) and sync agree on every single-player game.

Gymnasium's ``AsyncVectorEnv`` decodes a plain ``Text`` buffer once, at construction, and used
to return 16,384 ``"0"`` characters for ``obs["text"]`` ever after; our text space carries its
own shared-memory hooks (:mod:`cosplay_envs.text_memory`). These tests step both kinds of vector
env with the same seeds and actions and compare every observation part exactly.
"""

from __future__ import annotations

import copy
import multiprocessing as mp

import gymnasium as gym
import numpy as np
import pytest

import cosplay_envs
from cosplay_envs.core import text_space
from cosplay_envs.text_memory import PromptText, SharedTexts

SEEDS = [3, 11]
STEPS = 6


def _rollout(env_id: str, mode: str) -> list[dict[str, object]]:
    """Reset with ``SEEDS`` and step a fixed action sequence; every observation, copied."""
    vec = gym.make_vec(env_id, len(SEEDS), vectorization_mode=mode)
    try:
        n = int(vec.single_action_space.n)
        obs, _ = vec.reset(seed=SEEDS)
        seen = [copy.deepcopy(obs)]
        for t in range(STEPS):
            actions = np.array([(t + i) % n for i in range(len(SEEDS))])
            obs, *_ = vec.step(actions)
            seen.append(copy.deepcopy(obs))
        return seen
    finally:
        vec.close()


@pytest.mark.parametrize("env_id", cosplay_envs.SINGLE_PLAYER_IDS)
def test_async_equals_sync(env_id: str) -> None:
    """Same seeds and actions: identical numeric parts, masks and texts, in both modes."""
    if "SuperMario" in env_id:
        pytest.importorskip("nes_py")
    sync, async_ = _rollout(env_id, "sync"), _rollout(env_id, "async")
    assert len(sync) == len(async_) == STEPS + 1
    for a, s in zip(async_, sync, strict=True):
        assert a.keys() == s.keys()
        assert isinstance(a["text"], tuple) and a["text"] == s["text"]
        assert all(t and not set(t) <= {"0"} for t in a["text"])  # real text, not the zeros
        for key in ("observation", "action_mask"):
            np.testing.assert_array_equal(a[key], s[key])


def test_shared_texts_round_trip() -> None:
    """The buffer encodes NUL-padded ASCII; the live view follows writes, deepcopy freezes it."""
    space = text_space(max_length=8)
    assert isinstance(space, PromptText) and isinstance(space, gym.spaces.Text)
    memory = gym.vector.utils.create_shared_memory(space, n=2, ctx=mp)
    view = gym.vector.utils.read_from_shared_memory(space, memory, n=2)
    assert isinstance(view, SharedTexts) and view == ("", "")
    gym.vector.utils.write_to_shared_memory(space, 1, "a b\n", memory)
    assert bytes(memory.get_obj()) == b"\0" * 8 + b"a b\n\0\0\0\0"
    assert view[1] == "a b\n" and view == ("", "a b\n")
    frozen = copy.deepcopy(view)
    gym.vector.utils.write_to_shared_memory(space, 1, "xy", memory)
    assert frozen == ("", "a b\n") and type(frozen) is tuple
    assert list(view) == ["", "xy"] and view[0:2] == ("", "xy")
    with pytest.raises(ValueError, match="exceeds the space's max_length 8"):
        gym.vector.utils.write_to_shared_memory(space, 0, "123456789", memory)


def test_prompt_text_refuses_non_ascii_charset() -> None:
    """A charset the one-byte buffer cannot hold is refused when the space is built."""
    with pytest.raises(ValueError, match="ASCII charset without NUL"):
        PromptText(4, charset="abé")
