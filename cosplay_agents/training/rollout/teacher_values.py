"""Teacher labels for constrained-choice training: every legal action valued by the rules.

A model that picks among lettered options learns fastest from a dense, exact target: the
value of *every* option, not one sampled reward. For Tetris and 2048 the scripted baselines
already compute such values while they play, so labelling a state costs one baseline
decision and no LLM call:

- Tetris: the El-Tetris-weighted Dellacherie total of the board after each placement
  (:meth:`~cosplay_agents.baselines.tetris.DellacheriePolicy.placement_values`);
- 2048: the expectimax value of each legal slide at the baseline's default depth
  (:meth:`~cosplay_agents.baselines.twenty48.ExpectimaxPolicy.move_values`).

Either way the best-valued action is exactly the one the scripted policy plays, so a model
trained towards these labels is trained towards the baseline. The states come from real
episodes (:func:`collect_states`) of any :class:`~cosplay_agents.core.policy.Policy`:
random, scripted, or later the model itself, so the labels cover the states that policy
actually reaches. They are stored as JSON Lines (:func:`write_states`, :func:`read_states`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import gymnasium as gym

from cosplay_agents.baselines.tetris import DellacheriePolicy
from cosplay_agents.baselines.twenty48 import ExpectimaxPolicy
from cosplay_agents.core.atomic import write_text_atomic
from cosplay_agents.core.policy import Policy, legal_action_ids
from cosplay_envs.catalog import resolve_game
from cosplay_envs.core import json_safe
from cosplay_envs.tetris import rules as tetris_rules
from cosplay_envs.twenty48 import rules as twenty48_rules

__all__ = [
    "TEACHER_GAMES",
    "LabelledState",
    "action_values",
    "collect_states",
    "read_states",
    "write_states",
]

#: The games whose every legal action has an exact rules-based value.
TEACHER_GAMES = ("tetris", "2048")


@cache
def _tetris_teacher() -> DellacheriePolicy:
    """The scripted Tetris policy with its default (El-Tetris) weights; it keeps no state."""
    return DellacheriePolicy()


@cache
def _twenty48_teacher() -> ExpectimaxPolicy:
    """The scripted 2048 policy at its default depth; its cache is reset per search."""
    return ExpectimaxPolicy()


def _teacher_game(game: str) -> str:
    """The catalog key of ``game``; a ``ValueError`` if no teacher values it."""
    key = resolve_game(game).key
    if key not in TEACHER_GAMES:
        raise ValueError(
            f"no teacher values for game {key!r}; supported: {', '.join(TEACHER_GAMES)}"
        )
    return key


def action_values(game: str, env: Any) -> dict[str, float]:
    """The value of every legal action of ``env``'s current state, by action name.

    The keys are ``info["valid_actions"]`` of that state, in the same order (empty once the
    game is over); higher is better. The state is read through the env's public
    ``snapshot()`` (``env`` may be wrapped), so nothing private of the env is relied on.

    Raises:
        ValueError: ``game`` is not one of :data:`TEACHER_GAMES`.
    """
    key = _teacher_game(game)
    snapshot = env.unwrapped.snapshot()
    if key == "tetris":
        board, piece = snapshot.game.board, snapshot.game.current
        if not tetris_rules.spawn_fits(board, piece):  # game over: the env shows no action
            return {}
        heights = tetris_rules.column_heights(board)
        legal = tetris_rules.legal_mask(heights, piece).nonzero()[0]
        values = _tetris_teacher().placement_values(board, piece, legal)
        return {tetris_rules.ACTION_NAMES[a]: v for a, v in values.items()}
    moves = _twenty48_teacher().move_values(snapshot.board)
    return {twenty48_rules.DIRECTIONS[a]: v for a, v in moves.items()}


@dataclass(frozen=True)
class LabelledState:
    """One decision of a real episode with the teacher's value of each legal action.

    Attributes:
        game: the catalog key (``"tetris"``, ``"2048"``).
        seed: the episode's reset seed.
        step: actions taken in the episode before this state (0 after ``reset``).
        source: the name of the policy whose play reached this state.
        text: the observation's text view, what a model is shown.
        valid_actions: the legal action names, in the env's order.
        action_effects: the env's ``info["action_effects"]`` (name -> small ints), or
            ``None`` where the env gives none.
        values: the teacher's value of each action, aligned with ``valid_actions``.
        teacher: index of the best-valued action (the first of equal ones).
        action_ids: the env action of each of ``valid_actions`` (the legal ids of the mask).
        predicates: the env's ``info["predicates"]``, what the agent's state summary reads.
        score: the env's ``info["score"]`` (None where it has none).

    With ``action_ids``, ``predicates`` and ``score`` a state holds everything the decision
    agent's option prompt is built from (:func:`cosplay_agents.decision.options.option_prompt`),
    so training examples show exactly what the agent reads at that state.
    """

    game: str
    seed: int
    step: int
    source: str
    text: str
    valid_actions: tuple[str, ...]
    action_effects: dict[str, dict[str, int]] | None
    values: tuple[float, ...]
    teacher: int
    action_ids: tuple[int, ...] = ()
    predicates: dict[str, Any] | None = None
    score: float | None = None

    def __post_init__(self) -> None:
        if not self.valid_actions:
            raise ValueError("a labelled state needs at least one valid action")
        if len(self.values) != len(self.valid_actions):
            raise ValueError(
                f"{len(self.values)} values for {len(self.valid_actions)} valid actions"
            )
        if not 0 <= self.teacher < len(self.valid_actions):
            raise ValueError(
                f"teacher index {self.teacher} outside 0..{len(self.valid_actions) - 1}"
            )

    @property
    def teacher_action(self) -> str:
        """The name of the best-valued action."""
        return self.valid_actions[self.teacher]

    def to_json(self) -> str:
        """One line of JSON (floats written exactly, no NaN or infinity)."""
        return json.dumps(
            {
                "game": self.game,
                "seed": self.seed,
                "step": self.step,
                "source": self.source,
                "text": self.text,
                "valid_actions": list(self.valid_actions),
                "action_effects": self.action_effects,
                "values": list(self.values),
                "teacher": self.teacher,
                "action_ids": list(self.action_ids),
                "predicates": self.predicates,
                "score": self.score,
            },
            allow_nan=False,
        )

    @classmethod
    def from_json(cls, text: str) -> LabelledState:
        """The state :meth:`to_json` wrote; a ``ValueError`` says what is missing or wrong."""
        data = json.loads(text)
        if not isinstance(data, dict):
            raise ValueError(f"a labelled state is a JSON object, got {type(data).__name__}")
        missing = [name for name in _FIELDS if name not in data]
        extra = sorted(set(data) - set(_FIELDS))
        if missing or extra:
            raise ValueError(f"labelled state fields: missing {missing}, unknown {extra}")
        effects = data["action_effects"]
        if effects is not None and not (
            isinstance(effects, dict)
            and all(isinstance(e, dict) and all(map(_is_int, e.values())) for e in effects.values())
        ):
            raise ValueError(
                f"field 'action_effects' must map names to dicts of ints: {effects!r:.80}"
            )
        valid = _typed(data, "valid_actions", list)
        values = _typed(data, "values", list)
        if not all(isinstance(name, str) for name in valid):
            raise ValueError(f"field 'valid_actions' must hold strings, got {valid!r:.80}")
        if not all(isinstance(v, float) or _is_int(v) for v in values):
            raise ValueError(f"field 'values' must hold numbers, got {values!r:.80}")
        return cls(
            game=_typed(data, "game", str),
            seed=_typed(data, "seed", int),
            step=_typed(data, "step", int),
            source=_typed(data, "source", str),
            text=_typed(data, "text", str),
            valid_actions=tuple(valid),
            action_effects=effects,
            values=tuple(float(v) for v in values),
            teacher=_typed(data, "teacher", int),
            action_ids=tuple(int(a) for a in _typed(data, "action_ids", list)),
            predicates=data["predicates"],
            score=None if data["score"] is None else float(data["score"]),
        )


_FIELDS = tuple(LabelledState.__dataclass_fields__)


def _is_int(value: Any) -> bool:
    """Whether ``value`` is an int proper (JSON's ``true`` loads as a bool, which is one too)."""
    return isinstance(value, int) and not isinstance(value, bool)


def _typed(data: Mapping[str, Any], name: str, kind: type) -> Any:
    """``data[name]`` if it is a ``kind`` (a bool is not taken for an int)."""
    value = data[name]
    if not isinstance(value, kind) or (kind is int and not _is_int(value)):
        raise ValueError(f"field {name!r} must be {kind.__name__}, got {value!r:.60}")
    return value


def _labelled(
    key: str,
    env: Any,
    observation: Mapping[str, Any],
    info: Mapping[str, Any],
    seed: int,
    step: int,
    source: str,
) -> LabelledState | None:
    """The current state of ``env`` with its labels; ``None`` when no action is legal."""
    valid = tuple(str(name) for name in info["valid_actions"])
    text = str(observation["text"])
    if not valid:
        return None
    values = action_values(key, env)
    if tuple(values) != valid:
        raise RuntimeError(
            f"{key} teacher valued {list(values)} but the env allows {list(valid)} "
            f"(seed {seed}, step {step})"
        )
    effects = info.get("action_effects")
    copied = (
        None
        if effects is None
        else {str(a): {str(k): int(v) for k, v in e.items()} for a, e in effects.items()}
    )
    ordered = tuple(values[name] for name in valid)
    best = max(range(len(ordered)), key=lambda i: (ordered[i], -i))
    ids = tuple(int(a) for a in legal_action_ids(observation))
    score = info.get("score")
    return LabelledState(
        key, seed, step, source, text, valid, copied, ordered, best,
        action_ids=ids,
        predicates=json_safe(dict(info.get("predicates") or {})),
        score=None if score is None else float(score),
    )  # fmt: skip


def collect_states(
    game: str,
    policies: Mapping[str, Policy],
    *,
    seeds: Iterable[int],
    max_steps: int,
    every: int = 1,
) -> list[LabelledState]:
    """Play one episode per (policy, seed) and label every ``every``-th state it reaches.

    Each episode is the registered env (``gymnasium.make`` of the catalog's id) reset with
    the seed, the policy reset with the same seed and acting on every state, for at most
    ``max_steps`` actions. States are recorded before the policy acts, at steps 0, ``every``,
    ``2 * every``, ...; terminal states (no legal action) are not. The result is ordered by
    policy (the mapping's order), then seed, then step, and is the same on every run.
    """
    if max_steps < 1 or every < 1:
        raise ValueError(f"max_steps and every must be at least 1, got {max_steps}, {every}")
    key = _teacher_game(game)
    seed_list = list(seeds)
    env = gym.make(resolve_game(key).env_id, disable_env_checker=True, max_episode_steps=max_steps)
    states: list[LabelledState] = []
    try:
        for source, policy in policies.items():
            for seed in seed_list:
                states.extend(_play(key, env, policy, source, seed, every))
    finally:
        env.close()
    return states


def _play(
    key: str, env: Any, policy: Policy, source: str, seed: int, every: int
) -> list[LabelledState]:
    """One episode of ``policy`` (the env's ``TimeLimit`` caps it), labelled."""
    policy.reset(seed=seed)
    observation, info = env.reset(seed=seed)
    states: list[LabelledState] = []
    step, done = 0, False
    while not done:
        if step % every == 0:
            state = _labelled(key, env, observation, info, seed, step, source)
            if state is not None:
                states.append(state)
        action = policy.act(observation, info)
        observation, reward, terminated, truncated, info = env.step(action)
        observe = getattr(policy, "observe", None)
        if observe is not None:  # learning policies follow their own episode
            observe(reward, terminated, truncated, info)
        step += 1
        done = terminated or truncated
    return states


def write_states(path: str | os.PathLike[str], states: Sequence[LabelledState]) -> Path:
    """Write ``states`` as JSON Lines, atomically: the file is whole or absent, never half."""
    return write_text_atomic(path, "".join(f"{state.to_json()}\n" for state in states))


def read_states(path: str | os.PathLike[str]) -> list[LabelledState]:
    """The states :func:`write_states` wrote.

    Raises:
        ValueError: a line is not a labelled state; the message names the file and line.
    """
    states: list[LabelledState] = []
    text = Path(path).read_text(encoding="utf-8")
    for number, line in enumerate(text.splitlines(), start=1):
        try:
            states.append(LabelledState.from_json(line))
        except ValueError as exc:  # json.JSONDecodeError is a ValueError too
            raise ValueError(f"{path}, line {number}: not a labelled state ({exc})") from None
    return states
