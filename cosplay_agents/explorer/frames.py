"""The picture a seat saw at each step, for games that can draw one (``rgb_array``).

Runs do not store frames (an MCAP of Super Mario frames would dwarf its text), and old runs
must stay explorable, so frames are made afresh: the episode is replayed from its seed with
the recorded actions, and every observation text is checked against the recorded one before
its frame is kept. The envs are deterministic given their seed, so a replay that matches is
the episode; where it stops matching (another env version, settings the record does not
carry), the frames stop too, and the episode view says at which step.

A game draws frames when its env declares ``rgb_array`` in ``metadata["render_modes"]``.
Until the Super Mario env declares it, its emulator's screen is read directly (the NES
frame the text view is decoded from). Multi-player text games have no frames.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from cosplay_agents.core.trajectory import Trajectory
from cosplay_agents.harness.games import GAMES, availability
from cosplay_agents.harness.run.episode import make_env

__all__ = ["Frames", "png_bytes", "replay_frames"]

#: ``(frames by step index, note)``: PNG bytes of what the acting seat saw before each step,
#: and why the frames stop early (``""`` when every step has one).
Frames = tuple[dict[int, bytes], str]


def png_bytes(rgb: np.ndarray) -> bytes:
    """Encode an ``(H, W, 3)`` or ``(H, W, 4)`` uint8 image as PNG (no imaging library needed)."""
    image = np.ascontiguousarray(rgb, dtype=np.uint8)
    if image.ndim != 3 or image.shape[2] not in (3, 4):
        raise ValueError(f"expected an (H, W, 3|4) image, got shape {image.shape}")
    height, width, channels = image.shape
    rows = np.zeros((height, width * channels + 1), dtype=np.uint8)  # filter byte 0 per row
    rows[:, 1:] = image.reshape(height, -1)

    def chunk(tag: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(tag + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", crc)

    header = struct.pack(">IIBBBBB", width, height, 8, 2 if channels == 3 else 6, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6))
        + chunk(b"IEND", b"")
    )


def _emulator_screen(env: Any) -> np.ndarray | None:
    """The NES screen of the Super Mario env (until it declares ``rgb_array`` itself)."""
    screen = getattr(getattr(env.unwrapped, "_nes", None), "screen", None)
    return np.asarray(screen) if isinstance(screen, np.ndarray) else None


def _framed_env(game: str, env_kwargs: Mapping[str, Any]) -> tuple[Any, Callable[[Any], Any]]:
    """An env of ``game`` that draws, and how to get its frame; ``(None, ...)`` if it cannot."""
    spec = GAMES[game]
    probe = make_env(spec, None, env_kwargs)
    if "rgb_array" in probe.metadata.get("render_modes", ()):
        probe.close()
        return make_env(spec, None, {**env_kwargs, "render_mode": "rgb_array"}), _render
    if _emulator_screen(probe) is not None:
        return probe, _emulator_screen
    probe.close()
    return None, _render


def _render(env: Any) -> Any:
    return env.render()


def replay_frames(
    trajectory: Trajectory,
    env_kwargs: Mapping[str, Any] | None = None,
    make: Callable[[str, Mapping[str, Any]], tuple[Any, Callable[[Any], Any]]] | None = None,
) -> Frames:
    """Replay a single-player episode and return its frames (see the module docstring).

    ``make(game, env_kwargs)`` builds the drawing env and its frame getter (default: the
    game's registered env); it returns ``(None, _)`` for a game that cannot draw, and then
    no frames are returned and the note is empty.
    """
    spec = GAMES.get(trajectory.game)
    if spec is None or spec.kind != "gym" or not trajectory.steps:
        return {}, ""
    if make is None and availability(spec) is not None:
        return {}, f"no frames: {spec.key} cannot run here ({availability(spec)})"
    env, grab = (make or _framed_env)(trajectory.game, dict(env_kwargs or {}))
    if env is None:
        return {}, ""
    frames: dict[int, bytes] = {}
    try:
        observation, _info = env.reset(seed=trajectory.seed)
        for step in trajectory.steps:
            text = observation.get("text") if isinstance(observation, Mapping) else None
            if text != step.text:
                return frames, (
                    f"frames stop at step {step.t}: the replay no longer shows the recorded "
                    "observation (another env version or settings)"
                )
            image = grab(env)
            if image is not None:
                frames[step.t] = png_bytes(np.asarray(image))
            observation, *_ = env.step(step.action)
    except Exception as exc:  # any env failure ends the replay; the text view is unaffected
        return frames, f"frames stop after {len(frames)} steps: replay failed ({exc})"[:300]
    finally:
        env.close()
    return frames, ""
