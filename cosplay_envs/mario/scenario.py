"""Mario scenarios and snapshots: where an episode of :mod:`cosplay_envs.mario.env` starts from.

Why a module of its own: Mario has two ways to set up a situation, and both are data with
their own validation, apart from driving the emulator. The portable form is a replay,
``{"start_noops": n, "actions": [ids]}``, checked here field by field so a malformed one raises
``ScenarioError`` naming the field; the exact form is a :class:`MarioSnapshot`, nes-py's
in-process emulator state plus the env's episode counters (which start from
:func:`start_counters`). The adapter re-exports :class:`MarioSnapshot`, so
``from cosplay_envs.mario.env import MarioSnapshot`` keeps working.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cosplay_envs import core
from cosplay_envs.mario.ram import RamView
from cosplay_envs.scenario import check_fields, scenario_int, shown

__all__ = [
    "MAX_REPLAY_ACTIONS",
    "MAX_START_NOOPS",
    "MarioSnapshot",
    "parse_replay",
    "start_counters",
]

#: Most no-op frames a start may take (scenario ``start_noops``, ``max_start_noops``): about
#: 17 s of game time, far past the paper's 0-30 and well before the level timer (400 game
#: seconds) would end the episode inside the emulator.
MAX_START_NOOPS = 1000
#: Most actions a scenario replay may hold: more than the level timer lets Mario take.
MAX_REPLAY_ACTIONS = 5000


@dataclass(frozen=True)
class MarioSnapshot:
    """An emulator snapshot plus the env's episode counters, from :meth:`SuperMarioEnv.snapshot`.

    The emulator part is nes-py's opaque in-process state, so a snapshot restores exactly but
    cannot be pickled or sent to another process; for a portable scenario use the replay form
    ``{"start_noops": n, "actions": [...]}`` (see the env card). Besides the emulator and the
    counters it keeps what :meth:`SuperMarioEnv.restore` needs to hand back the step's own
    ``(observation, info)``: whether the episode had ended, the last step's reward parts, and
    the generator's state (:func:`~cosplay_envs.core.rng_state`; it draws the start no-ops).
    """

    emulator: Any
    world: int
    stage: int
    counters: dict[str, int | bool] = field(default_factory=dict)
    package: dict[str, Any] = field(default_factory=dict)
    frame_skip: int | None = None
    done: bool = False
    reward_parts: dict[str, float] = field(default_factory=dict)
    package_parts: dict[str, float] = field(default_factory=dict)
    rng: dict[str, Any] | None = None
    rng_seed: int | None = None

    @property
    def config(self) -> tuple[tuple[str, Any], ...]:
        """The constructor arguments the env it is restored into must share."""
        return (("world", self.world), ("stage", self.stage), ("frame_skip", self.frame_skip))


def parse_replay(state: Any, n_actions: int) -> tuple[int | None, list[int]]:
    """Validate the portable scenario form ``{"start_noops": n, "actions": [ids]}``.

    Returns ``(start no-ops, action ids)``; ``(None, [])`` for no state at all (the env then
    draws the no-ops from its generator).
    """
    if state is None:
        return None, []
    if not isinstance(state, dict):
        raise core.ScenarioError(
            "field 'state' must be a MarioSnapshot from env.snapshot() or a dict "
            f"{{'start_noops': int, 'actions': [int]}}, got {type(state).__name__}"
        )
    check_fields(state, ("start_noops", "actions"))
    noops = core.require_field(state, "start_noops", "a non-negative integer")
    noops = scenario_int(noops, "start_noops", 0, MAX_START_NOOPS)
    actions = state.get("actions", [])
    if not isinstance(actions, list | tuple) or len(actions) > MAX_REPLAY_ACTIONS:
        raise core.ScenarioError(
            f"field 'actions' must be a list of at most {MAX_REPLAY_ACTIONS} action ids, "
            f"got {shown(actions)}"
        )
    try:
        ids = [core.action_index(a, n_actions) for a in actions]
    except ValueError as exc:
        raise core.ScenarioError(f"field 'actions': {exc}") from exc
    return noops, ids


def start_counters(view: RamView, noops: int) -> dict[str, int | bool]:
    """The episode counters at the start, after ``noops`` no-op frames, from the RAM ``view``.

    :func:`cosplay_envs.mario.features.reward_parts` updates them after every step; a
    :class:`MarioSnapshot` carries them.
    """
    x = view.mario.x
    return {
        "steps": 0,
        "start_noops": noops,
        "x_start": x,
        "x_max": x,
        "coins": view.coins,
        "time": view.time,
        "flag": False,
    }
