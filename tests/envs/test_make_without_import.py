"""``gym.make("cosplay_envs:<id>")`` works in a fresh interpreter that never imported us.

Gymnasium 1.x has no plugin entry points (``load_plugin_envs`` left in 1.0), so a
``gymnasium.envs`` entry point in pyproject would be dead config; the ``module:`` prefix is the
documented way (env cards, README). The test checks both halves of that claim.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import gymnasium as gym
import gymnasium.envs.registration as registration

SCRIPT = textwrap.dedent(
    """
    import sys
    import gymnasium as gym
    assert "cosplay_envs" not in sys.modules
    for env_id in ("cosplay/2048-v0", "cosplay/Candy-v0", "cosplay/Tetris-v0"):
        env = gym.make("cosplay_envs:" + env_id)
        obs, info = env.reset(seed=0)
        assert obs["text"] and env.spec.id == env_id, env_id
        env.close()
    vec = gym.make_vec("cosplay_envs:cosplay/2048-v0", 2)
    vec.reset(seed=0)
    vec.close()
    print("ok", "cosplay_envs" in sys.modules)
    """
)


def test_module_prefix_in_fresh_interpreter() -> None:
    """The prefixed ids build, reset and vectorise without ``import cosplay_envs``."""
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok True"


def test_gymnasium_has_no_plugin_loader() -> None:
    """Why pyproject registers no ``gymnasium.envs`` entry point: nothing would read it."""
    assert not hasattr(registration, "load_plugin_envs")
    assert not hasattr(gym.envs, "load_plugin_envs")
