"""Private attributes of other packages, each behind one adapter; these fail when they move.

If a dependency release renames what an adapter reaches into, the test names the attribute
and the adapter, so the fix is one function, found at once.
"""

from __future__ import annotations

import importlib.util
import warnings

import pettingzoo
import pytest

from cosplay_envs import catalog
from cosplay_envs.mario.package import (
    PACKAGE_TRACKERS,
    PrivateAPIChanged,
    read_trackers,
    write_trackers,
)

needs_mario = pytest.mark.skipif(
    importlib.util.find_spec("gym_super_mario_bros") is None, reason="needs the mario extra"
)


@needs_mario
def test_mario_package_still_has_the_reward_trackers():
    from gym_super_mario_bros import SuperMarioBrosEnv

    nes = SuperMarioBrosEnv()
    try:
        nes.reset()
        missing = [name for name in PACKAGE_TRACKERS if not hasattr(nes, name)]
        assert not missing, f"gym-super-mario-bros moved {missing}: update mario_package.py"
        saved = read_trackers(nes)
        assert sorted(saved) == sorted(PACKAGE_TRACKERS)
        write_trackers(nes, saved)
    finally:
        nes.close()


def test_a_moved_tracker_is_one_clear_error():
    class Renamed:
        _time_last = 0

    with pytest.raises(PrivateAPIChanged, match=r"has no attribute '_x_position_max'"):
        read_trackers(Renamed())
    with pytest.raises(PrivateAPIChanged, match=r"has no attribute '_bogus'"):
        write_trackers(Renamed(), {"_bogus": 1})


def test_pettingzoo_still_has_register():
    assert callable(getattr(pettingzoo, "register", None)), (
        "pettingzoo.register moved: update cosplay_envs.catalog.register_aec"
    )


def test_without_pettingzoo_register_the_gym_games_still_register(monkeypatch):
    monkeypatch.delattr(pettingzoo, "register")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert catalog.register_aec("cosplay/Avalon-v0", "cosplay_envs.avalon_v0:env") is False
        catalog.register_games()
    messages = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert messages[0].startswith("pettingzoo ") and "has no register()" in messages[0]
    assert "cosplay_envs.avalon_v0.env()" in messages[0]
