"""Keyboard play (``gymnasium.utils.play``) and ``RecordVideo`` on the single-player games.

``play`` runs headless under SDL's dummy video driver: a callback, which ``play`` calls after
every frame's step, posts the next scripted key events, so the real loop (event handling,
key combinations, our layouts and :class:`OneMovePerKeyPress`) is what moves; each run is
then replayed by stepping a fresh env with the same actions, and must end in the same state.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_envs import play as cp


@pytest.fixture(scope="module")
def pygame() -> Any:
    os.environ["SDL_VIDEODRIVER"] = "dummy"
    return pytest.importorskip("pygame")


class Script:
    """``play``'s callback: posts one scripted batch of key events per frame, then QUIT."""

    def __init__(self, pygame: Any, batches: list[list[tuple[int, str | int]]]) -> None:
        self.pygame = pygame
        self.batches = [*batches, [(pygame.QUIT, 0)]]
        self.actions: list[Any] = []
        self.rewards: list[float] = []
        self.last: tuple[Any, dict[str, Any]] | None = None

    @classmethod
    def presses(cls, pygame: Any, combos: list[tuple[str | int, ...]]) -> Script:
        """Press each key combination together, release it, then the next."""
        batches = []
        for combo in combos:
            batches.append([(pygame.KEYDOWN, k) for k in combo])
            batches.append([(pygame.KEYUP, k) for k in combo])
        return cls(pygame, batches)

    def __call__(self, obs_t, obs_tp1, action, reward, terminated, truncated, info) -> None:
        self.actions.append(action)
        self.rewards.append(float(reward))
        self.last = (obs_tp1, info)
        for kind, key in self.batches.pop(0) if self.batches else []:
            code = ord(key) if isinstance(key, str) else key
            fields = {"key": code} if key else {}
            self.pygame.event.post(self.pygame.event.Event(kind, **fields))


def _replay(env_id: str, actions: list[int], seed: int) -> tuple[Any, float]:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    total = 0.0
    for action in actions:
        obs, reward, *_ = env.step(action)
        total += float(reward)
    return obs, total


def _keys_for(env_id: str, action: int) -> tuple[str | int, ...]:
    return next(k for k, a in cp.KEYS_TO_ACTION[env_id].items() if a == action)


def _legal(env_id: str, seed: int) -> list[int]:
    obs, _ = gym.make(env_id).reset(seed=seed)
    return [int(a) for a in np.flatnonzero(obs["action_mask"])]


def test_layouts_cover_every_action_once() -> None:
    """Candy's 112 swaps and Tetris's 40 placements each have exactly one key combination."""
    for env_id, n in (("cosplay/Candy-v0", 112), ("cosplay/Tetris-v0", 40)):
        assert sorted(cp.KEYS_TO_ACTION[env_id].values()) == list(range(n))
    assert sorted(set(cp.KEYS_TO_ACTION["cosplay/2048-v0"].values())) == [0, 1, 2, 3]
    assert sorted(set(cp.KEYS_TO_ACTION["cosplay/SuperMario-v0"].values())) == [1, 2, 3, 4, 5, 6]
    candy = cp.KEYS_TO_ACTION["cosplay/Candy-v0"]
    assert candy[("1", "q")] == 56 and candy[("1", "a")] == 0 and candy[("8", "u")] == 111
    assert candy[("7", "k")] == 55
    assert cp.KEYS_TO_ACTION["cosplay/Tetris-v0"][("e",)] == 12
    assert cp.KEYS_TO_ACTION["cosplay/Tetris-v0"][("/",)] == 39
    with pytest.raises(ValueError, match="no keyboard layout for 'cosplay/Avalon-v0'"):
        cp.keys_to_action("cosplay/Avalon-v0")


def test_arrow_key_codes_are_pygames(pygame: Any) -> None:
    assert (cp.K_UP, cp.K_DOWN, cp.K_LEFT, cp.K_RIGHT) == (
        pygame.K_UP,
        pygame.K_DOWN,
        pygame.K_LEFT,
        pygame.K_RIGHT,
    )


def test_one_move_per_key_press() -> None:
    """Held keys (the same action again) and no key (``None``) do not step the env."""
    env = cp.OneMovePerKeyPress(gym.make("cosplay/2048-v0"))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    obs, _ = env.reset(seed=0)
    for action in (None, 3, 3, 3, None, 3, 0, 0):
        env.step(action)
    assert env.moves == 3  # 3 (held twice more), 3 again after a release, then 0
    expected, _ = _replay("cosplay/2048-v0", [3, 3, 0], seed=0)
    assert np.array_equal(env.step(None)[0]["observation"], expected["observation"])


@pytest.mark.parametrize(
    ("env_id", "seed"),
    [("cosplay/2048-v0", 0), ("cosplay/Candy-v0", 1), ("cosplay/Tetris-v0", 2)],
)
def test_play_turn_based_games_by_scripted_keys(pygame: Any, env_id: str, seed: int) -> None:
    """Each key press is one move, played through Gymnasium's real ``play`` loop."""
    if env_id == "cosplay/2048-v0":
        combos = [("a",), (cp.K_UP,), ("d",), ("s",)]
        moves = [3, 0, 1, 2]
    else:
        moves = _legal(env_id, seed)[:1] + _legal(env_id, seed)[-1:]
        combos = [_keys_for(env_id, a) for a in moves]
    script = Script.presses(pygame, combos)
    zoom = None if env_id == "cosplay/2048-v0" else 1  # None: sized from the first frame
    cp.play(env_id, seed=seed, zoom=zoom, fps=1000, callback=script)
    assert [a for a in script.actions if a is not None] == moves
    assert script.actions[0] is None and script.actions[-1] is None  # frames with no key
    assert script.last is not None
    expected_obs, expected_total = _replay(env_id, moves, seed)
    assert np.array_equal(script.last[0]["observation"], expected_obs["observation"])
    assert sum(script.rewards) == expected_total
    if env_id == "cosplay/Candy-v0":
        assert expected_total > 0  # the first swap matched (it was in the mask)


@pytest.mark.mario
def test_play_mario_in_real_time(pygame: Any) -> None:
    """Mario steps every frame: held ``d`` walks right, no key is ``noop`` (0)."""
    pytest.importorskip("nes_py")
    batches: list[list[tuple[int, str | int]]] = [[(pygame.KEYDOWN, "d")]]
    batches += [[] for _ in range(12)] + [[(pygame.KEYUP, "d")], []]
    script = Script(pygame, batches)
    cp.play("cosplay/SuperMario-v0", seed=0, zoom=1, fps=1000, callback=script)
    assert script.actions[0] == 0 and script.actions[1:14] == [1] * 13
    assert set(script.actions[14:]) == {0}
    expected_obs, _ = _replay("cosplay/SuperMario-v0", script.actions, seed=0)
    assert script.last is not None
    assert np.array_equal(script.last[0]["observation"], expected_obs["observation"])
    assert script.last[1]["x_pos"] > 40  # walked right from the start (x = 40)


def test_play_leaves_matplotlib_usable() -> None:
    """Gymnasium's play module switches matplotlib to TkAgg on import, after which a
    headless process cannot import pyplot; our loader keeps the backend (a fresh process,
    since this one may have imported the module already)."""
    pytest.importorskip("pygame")
    code = (
        "import matplotlib; from cosplay_envs.play import _load_play; _load_play(); "
        "import matplotlib.pyplot as plt; plt.close(plt.figure()); print(matplotlib.get_backend())"
    )
    env = {**os.environ, "MPLBACKEND": "Agg", "SDL_VIDEODRIVER": "dummy"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[-1].lower() == "agg"


def test_cli_help_and_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert cp.main(["help"]) == 0
    assert "Tetris: the keyboard's four rows" in capsys.readouterr().out
    assert cp.main(["cosplay/Avalon-v0"]) == 2
    assert "ENV_ID is one of cosplay/2048-v0" in capsys.readouterr().out
    assert cp.main(["cosplay/2048-v0", "seven"]) == 2
    assert "SEED must be a non-negative integer, got 'seven'" in capsys.readouterr().out


@pytest.mark.parametrize("env_id", ["cosplay/2048-v0", "cosplay/Tetris-v0"])
def test_record_video_writes_every_frame(tmp_path: Path, env_id: str) -> None:
    """``RecordVideo`` (moviepy, ffmpeg from imageio-ffmpeg) writes the reset frame + one per
    step; read back, the mp4 has that many frames, of our size, close to our pixels."""
    pytest.importorskip("moviepy")
    imageio = pytest.importorskip("imageio.v2")
    env = gym.wrappers.RecordVideo(
        gym.make(env_id, render_mode="rgb_array"),
        str(tmp_path / "videos"),
        episode_trigger=lambda episode: True,
        disable_logger=True,
    )
    obs, _ = env.reset(seed=0)
    frames = [env.render()]
    for t in range(5):
        legal = np.flatnonzero(obs["action_mask"])
        obs, *_ = env.step(int(legal[t % len(legal)]))
        frames.append(env.render())
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    reader = imageio.get_reader(video, format="FFMPEG")
    decoded = list(reader.iter_data())
    assert reader.get_meta_data()["fps"] == env.metadata["render_fps"]
    reader.close()
    assert len(decoded) == len(frames) == 6
    for got, want in zip(decoded, frames, strict=True):
        assert got.shape == want.shape
        assert np.abs(got.astype(int) - want.astype(int)).mean() < 8  # lossy h264
