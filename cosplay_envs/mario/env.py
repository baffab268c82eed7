"""Gymnasium adapter for Super Mario Bros on the real NES game, with a symbolic text view.

The emulator (nes-py) and the game (gym-super-mario-bros, which ships the ROM under its own
licence) come from the optional ``mario`` extra and are imported only when the env is built.
What the agent sees is decoded from RAM by :mod:`cosplay_envs.mario.ram` and
:mod:`cosplay_envs.mario.features`; scenarios (the replay form) and snapshots are
:mod:`cosplay_envs.mario.scenario`; this file only drives the emulator, keeps episode counters
and assembles the observation, reward and info.
"""

from __future__ import annotations

import sys
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import DependencyNotInstalled

from cosplay_envs import core
from cosplay_envs.illegal import IllegalActionRule
from cosplay_envs.mario import features as mario_features
from cosplay_envs.mario import ram as mario_ram
from cosplay_envs.mario.package import read_trackers, write_trackers
from cosplay_envs.mario.scenario import (
    MAX_START_NOOPS,
    MarioSnapshot,
    parse_replay,
    start_counters,
)
from cosplay_envs.render import check_render_mode
from cosplay_envs.scenario import shown

__all__ = ["ACTIONS", "BUTTONS", "MarioSnapshot", "SuperMarioEnv"]

#: The paper's seven actions, in action-id order.
ACTIONS: tuple[str, ...] = ("noop", "right", "right+A", "A", "left", "left+A", "down")
#: NES controller byte of each action (bit 7 right, 6 left, 5 down, 0 A).
BUTTONS: tuple[int, ...] = (0x00, 0x80, 0x81, 0x01, 0x40, 0x41, 0x20)

_INSTALL_HINT = (
    'Super Mario Bros needs the "mario" extra: pip install "cosplay[mario]" '
    "(gym-super-mario-bros>=9.1 and nes-py>=9, which require Python >= 3.13)"
)
_PACKAGE_PARTS = ("progress", "time", "score", "coins", "powerup", "completion", "death")


def _load_backend() -> type:
    """Import the game package, or raise an error that says exactly what to install."""
    if sys.version_info < (3, 13):
        version = f"{sys.version_info.major}.{sys.version_info.minor}"
        raise DependencyNotInstalled(f"{_INSTALL_HINT}; this is Python {version}")
    try:
        from gym_super_mario_bros import SuperMarioBrosEnv  # the optional `mario` extra
    except ImportError as exc:
        raise DependencyNotInstalled(f"{_INSTALL_HINT}; import failed: {exc}") from exc
    return SuperMarioBrosEnv


class SuperMarioEnv(gym.Env):
    """Super Mario Bros (NES) with a symbolic text view decoded from the emulator's RAM.

    ## Description
    The real game (gym-super-mario-bros >= 9.1 on nes-py >= 9; extra ``mario``, Python >= 3.13),
    one stage (default 1-1). The text and the numeric grid are read from RAM (Mario, five enemy
    slots, the game's own collision block buffer), never from pixels. Building the env without
    the extra raises ``DependencyNotInstalled`` naming ``pip install "cosplay[mario]"``.

    ## Observation
    ``Dict(observation=Box(0, 8, (13, 16), int8), text=Text, action_mask=Box(0, 1, (7,), int8))``.
    ``observation`` is the tile grid around Mario: the 13 block-buffer rows (row 0 top, ground
    on rows 11-12 in 1-1) by 16 columns, Mario's column at index 4. Codes: 0 empty (or not
    loaded), 1 solid, 2 brick, 3 question block, 4 pipe, 5 coin, 6 flagpole/vine, 7 enemy,
    8 Mario. ``action_mask`` is all ones: every action is always legal.

    ## Actions
    ``Discrete(7)``: 0 ``noop``, 1 ``right``, 2 ``right+A``, 3 ``A``, 4 ``left``, 5 ``left+A``,
    6 ``down``, each held ``frame_skip`` frames (default 4). A jump starts on the press of A and
    grows while A is held, so jumping again needs a step without A. Ids outside 0..6 raise
    ``ValueError``.

    ## Rewards
    Per step: ``progress`` (pixels of new maximum x; jumps over 8 px/frame, such as pipe warps,
    earn 0) + ``coins`` (5 per coin) + ``time`` (change of the in-game clock, <= 0) + ``flag``
    (50 once on reaching the flag). The parts are in ``info["reward_parts"]``; the package's
    own per-frame terms, summed over the step, are in ``info["package_reward_parts"]`` (progress,
    time, score, coins, powerup, completion, death) and ``info["package_reward"]``.

    ## Episode end
    Terminates when Mario loses a life (dying animation or pit) or reaches the flag. Truncates
    at 200 agent steps (``max_episode_steps`` in the registration). Stepping after termination
    raises ``RuntimeError``.

    ## Info
    ``valid_actions``, ``predicates``, ``score`` (in-game score), ``x_pos``, ``y_pos``, ``x_max``,
    ``distance`` (x_max minus the start x), ``coins``, ``time``, ``lives``, ``world``, ``stage``,
    ``power``, ``flag_get``, ``steps``, ``start_noops``, ``frames`` (emulated this step),
    ``reward_parts``, ``package_reward_parts``, ``package_reward``.

    ## Predicates
    ``on_ground``, ``airborne``, ``moving_right``, ``power`` (small/big/fire), ``powered_up``,
    ``enemy_ahead``, ``enemy_close_ahead`` (hostile <= 48 px ahead, within 24 px of height),
    ``enemy_ahead_px`` / ``enemy_ahead_dy`` (nearest hostile ahead; -1 / 0 if none),
    ``enemy_close_behind``, ``gap_ahead`` / ``pipe_ahead`` / ``wall_ahead`` (within 4 tiles),
    ``gap_distance_px``, ``gap_width``, ``pipe_distance_px``, ``pipe_height``,
    ``wall_distance_px``, ``wall_height`` (pixels from Mario's right edge, 0 when reached, -1 if
    none; sizes in tiles), ``question_block_above``, ``flagpole_visible``, ``progress_bucket``
    (x // 256, the level screen), ``time_low`` (clock < 100).

    ## Text format
    Header, Mario (level x, screen y, size/power, on ground or airborne (rising/falling),
    horizontal speed), status (score, coins, time, lives), every object on screen with its type
    name and dx/dy from Mario, the terrain ahead (gaps and pits with distance and
    width, pipes with height, walls/stairs, bricks, question blocks, coins, flagpole), an ASCII
    map of the numeric grid, progress and the actions. Example (1-1 after 30 ``right`` steps)::

        Super Mario Bros 1-1
        Mario: x=226 (level px), y=176 (screen px), small, on ground, speed +28, facing right
        Status: score 0, coins 0, time 394, lives 2
        Enemies on screen (dx ahead, dy above Mario, in px):
          goomba: dx=+102 (6.4 tiles), dy=-8
        Terrain ahead:
          question blocks 2 tiles ahead (14 px), 4 tiles up
          bricks 6 tiles ahead (78 px), 4 tiles up
          question blocks 7 tiles ahead (94 px), 4 tiles up
          bricks 8 tiles ahead (110 px), 4 tiles up
          question blocks 8 tiles ahead (110 px), 8 tiles up
          question blocks 9 tiles ahead (126 px), 4 tiles up
          bricks 10 tiles ahead (142 px), 4 tiles up
          pipe 14 tiles ahead (206 px), 2 tiles tall
        Map (M Mario, E enemy, # solid, B brick, ? question, P pipe, o coin, | pole):
          ................
          ................
          ................
          ............?...
          ................
          ................
          ................
          ......?...B?B?B.
          ................
          ................
          ....M......E....
          ################
          ################
        Progress: distance 186 px, best x 226, step 30
        Actions (each held 4 frames): noop, right, right+A, A, left, left+A, down

    ## Scenario format
    ``reset(options={"state": s})`` with either a :class:`MarioSnapshot` from
    :meth:`snapshot` (exact, in-process only) or the portable replay form
    ``{"start_noops": n, "actions": [ids]}``: n no-op frames, then the actions replayed as
    steps (the episode must still be running). Malformed states raise ``ScenarioError``.
    Without a state the start is preceded by ``np_random.integers(0, max_start_noops + 1)``
    no-op frames, so seeds give different starts and the same seed the same episode.

    ## Snapshots
    ``restore(snap)`` puts the env back in a :class:`MarioSnapshot`'s state (emulator,
    counters, the generator) and returns the ``(observation, info)`` it had then, reward
    parts included; one snapshot restores any number of times. ``reset(options={"state":
    snap})`` loads the same game state as an episode start (zero reward parts, the generator
    left as ``reset`` leaves it). A snapshot of another stage or ``frame_skip`` raises
    ``ScenarioError``. Through ``gym.make`` use ``cosplay_envs.core.snapshot_env`` /
    ``restore_env``, which also restore the ``TimeLimit`` step count.

    ## Arguments
    ``gym.make("cosplay/SuperMario-v0", render_mode=None, world=1, stage=1, frame_skip=4,
    max_start_noops=30, illegal_action="noop", illegal_penalty=-1.0)``; every Mario action is
    legal, so the last two (accepted for one config across the single-player games) never fire.

    ## Version history
    * v0: initial release.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 15}

    def __init__(
        self,
        render_mode: str | None = None,
        world: int = 1,
        stage: int = 1,
        frame_skip: int = 4,
        max_start_noops: int = 30,
        illegal_action: str = "noop",
        illegal_penalty: float = -1.0,
    ) -> None:
        check_render_mode(render_mode, self.metadata["render_modes"])
        if not (isinstance(world, int) and 1 <= world <= 8):
            raise ValueError(f"world must be an integer in 1..8, got {world!r}")
        if not (isinstance(stage, int) and 1 <= stage <= 4):
            raise ValueError(f"stage must be an integer in 1..4, got {stage!r}")
        if not (isinstance(frame_skip, int) and frame_skip >= 1):
            raise ValueError(f"frame_skip must be a positive integer, got {frame_skip!r}")
        if (
            isinstance(max_start_noops, bool)
            or not isinstance(max_start_noops, int)
            or not 0 <= max_start_noops <= MAX_START_NOOPS
        ):
            raise ValueError(
                f"max_start_noops must be an integer from 0 to {MAX_START_NOOPS}, "
                f"got {shown(max_start_noops)}"
            )
        # Every Mario action is legal: the rule is validated (one suite can pass the same
        # keywords to all four single-player games) and never fires.
        self.illegal_rule = IllegalActionRule(illegal_action, illegal_penalty)
        backend = _load_backend()
        self.render_mode = render_mode
        self.world, self.stage = world, stage
        self.frame_skip = frame_skip
        self.max_start_noops = max_start_noops
        self._nes: Any = backend(target=(world, stage))
        self.action_space = spaces.Discrete(len(ACTIONS))
        grid = spaces.Box(0, max(mario_ram.GRID_CODES), (mario_ram.ROWS, 16), np.int8)
        self.observation_space = core.discrete_observation_space(grid, len(ACTIONS))
        self._mask = np.ones(len(ACTIONS), dtype=np.int8)
        self._counters: dict[str, int | bool] = {}
        #: (reward parts, package reward parts) of the last step, as its info reported them.
        self._last_parts: tuple[dict[str, float], dict[str, float]] = ({}, {})
        self._text = ""
        self._done = True

    # ----------------------------------------------------------------------------- episodes
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Restart the stage after a seeded number of no-op frames, or load a scenario."""
        super().reset(seed=seed)
        state = (options or {}).get("state")
        self._nes.reset()
        if isinstance(state, MarioSnapshot):
            self._load_snapshot(state)
        else:
            replay = parse_replay(state, len(ACTIONS))
            noops = replay[0]
            if noops is None:
                noops = int(self.np_random.integers(0, self.max_start_noops + 1))
            for _ in range(noops):
                self._nes.step(0)
            self._counters = start_counters(mario_ram.decode(self._nes.ram), noops)
            self._done = False
            for position, action in enumerate(replay[1]):
                package_parts, terminated = self._advance(action)
                self._account(mario_ram.decode(self._nes.ram), bool(package_parts["flag_get"]))
                if terminated:
                    raise core.ScenarioError(
                        f"field 'actions' ends the episode at action {position}; "
                        "a scenario must leave the episode running"
                    )
        self._done = False
        view = mario_ram.decode(self._nes.ram)
        self._last_parts = (
            {"progress": 0.0, "coins": 0.0, "time": 0.0, "flag": 0.0},
            {p: 0.0 for p in _PACKAGE_PARTS},
        )
        return self._observe_last(view)

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Hold one of the seven actions for ``frame_skip`` frames (fewer if the episode ends)."""
        index = core.action_index(action, len(ACTIONS))
        if self._done:
            raise RuntimeError("the episode has ended: call reset() before step()")
        package_parts, terminated = self._advance(index)
        view = mario_ram.decode(self._nes.ram)
        parts = self._account(view, bool(package_parts.pop("flag_get")))
        self._last_parts = (parts, package_parts)
        observation, info = self._observe_last(view)
        self._done = terminated
        return observation, float(sum(parts.values())), terminated, False, info

    def _account(self, view: mario_ram.RamView, flag_now: bool) -> dict[str, float]:
        """Update the episode counters after a step and return this step's reward parts."""
        return mario_features.reward_parts(
            self._counters, view.mario.x, view.coins, view.time, flag_now, self.frame_skip
        )

    def _advance(self, action: int) -> tuple[dict[str, Any], bool]:
        """Emulate one agent step; return the package's summed reward parts and termination."""
        totals = {part: 0.0 for part in _PACKAGE_PARTS}
        byte = BUTTONS[action]
        terminated, frames, flag = False, 0, False
        for _ in range(self.frame_skip):
            _, _, terminated, _, package_info = self._nes.step(byte)
            frames += 1
            for part, value in package_info["reward_components"].items():
                totals[part] = totals.get(part, 0.0) + float(value)
            flag = flag or bool(package_info["flag_get"])
            if terminated:
                break
        self._counters["steps"] = int(self._counters["steps"]) + 1
        self._counters["frames"] = frames
        return {**totals, "flag_get": flag}, bool(terminated)

    # ---------------------------------------------------------------------------- snapshots
    def snapshot(self) -> MarioSnapshot:
        """Capture the current emulator state and counters, for ``reset(options={"state": s})``."""
        if self._done and not self._counters:
            raise RuntimeError("call reset() before snapshot()")
        package = read_trackers(self._nes)
        rng = self._np_random
        return MarioSnapshot(
            self._nes.dump_state(),
            self.world,
            self.stage,
            dict(self._counters),
            package,
            frame_skip=self.frame_skip,
            done=self._done,
            reward_parts=dict(self._last_parts[0]),
            package_parts=dict(self._last_parts[1]),
            rng=None if rng is None else core.rng_state(rng),
            rng_seed=self._np_random_seed,
        )

    def restore(self, snapshot: MarioSnapshot) -> tuple[dict[str, Any], dict[str, Any]]:
        """Go back to ``snapshot``; returns the ``(observation, info)`` the env had then."""
        core.check_snapshot(snapshot, MarioSnapshot, self, self._config())
        self._load_snapshot(snapshot)
        if snapshot.rng is not None:
            core.set_np_random(self, snapshot.rng, snapshot.rng_seed)
        self._done = snapshot.done
        self._last_parts = (dict(snapshot.reward_parts), dict(snapshot.package_parts))
        return self._observe_last(mario_ram.decode(self._nes.ram))

    def _config(self) -> dict[str, Any]:
        """The constructor arguments a snapshot must share with the env it is restored into."""
        return {"world": self.world, "stage": self.stage, "frame_skip": self.frame_skip}

    def _load_snapshot(self, snap: MarioSnapshot) -> None:
        if (snap.world, snap.stage) != (self.world, self.stage):
            raise core.ScenarioError(
                f"field 'state' is a snapshot of {snap.world}-{snap.stage}, "
                f"but this env plays {self.world}-{self.stage}"
            )
        self._nes.load_state(snap.emulator)
        write_trackers(self._nes, snap.package)
        self._counters = dict(snap.counters)

    # --------------------------------------------------------------------------- observing
    def _observe_last(self, view: mario_ram.RamView) -> tuple[dict[str, Any], dict[str, Any]]:
        """Observation and info now, with the last step's reward parts (copied: infos leave)."""
        parts, package_parts = self._last_parts
        observation, info = self._observe(view, package_parts)
        info["reward_parts"] = dict(parts)
        return observation, info

    def _observe(
        self, view: mario_ram.RamView, package_parts: dict[str, float]
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        features = mario_features.scan(view)
        grid = view.grid()
        counters = self._counters
        distance = int(counters["x_max"]) - int(counters["x_start"])
        text = mario_features.describe(view, features, grid.tolist())
        text += (
            f"\nProgress: distance {distance} px, best x {counters['x_max']}, "
            f"step {counters['steps']}\nActions (each held {self.frame_skip} frames): "
            + ", ".join(ACTIONS)
        )
        self._text = core.printable(text)
        observation = {"observation": grid, "text": self._text, "action_mask": self._mask.copy()}
        mario = view.mario
        info: dict[str, Any] = {
            "valid_actions": list(ACTIONS),
            "predicates": mario_features.predicates(view, features),
            "score": view.score,
            "x_pos": mario.x,
            "y_pos": mario.y,
            "x_max": int(counters["x_max"]),
            "distance": distance,
            "coins": view.coins,
            "time": view.time,
            "lives": view.lives,
            "world": view.world,
            "stage": view.stage,
            "power": mario.power,
            "flag_get": bool(counters["flag"]),
            "steps": int(counters["steps"]),
            "start_noops": int(counters["start_noops"]),
            "frames": int(counters.get("frames", 0)),
            "package_reward_parts": {k: float(v) for k, v in package_parts.items()},
            "package_reward": float(sum(package_parts.values())),
        }
        return observation, info

    def render(self) -> str | np.ndarray | None:
        """The text view (``"ansi"``), the NES screen (``"rgb_array"``), or ``None``.

        The screen is nes-py's public ``screen`` buffer, ``(240, 256, 3)`` ``uint8``, copied:
        the emulator overwrites it in place on the next frame.
        """
        if self.render_mode == "ansi":
            return self._text
        if self.render_mode == "rgb_array":
            return np.array(self._nes.screen, dtype=np.uint8, copy=True)
        return None

    def close(self) -> None:
        """Release the emulator (safe to call twice)."""
        if getattr(self, "_nes", None) is not None:
            self._nes.close()
            self._nes = None
