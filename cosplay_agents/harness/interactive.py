"""``cosplay play`` and ``cosplay replay``: a person at the terminal, seeing what agents see.

``play`` writes to ``out`` exactly the text observation the acting seat receives and nothing
else; prompts, rewards and rejection notes go to ``err``. So ``cosplay play 2048 < moves.txt``
prints the same bytes an agent would read, which is how prompts and text views get checked by
eye (and by the tests). At the prompt, ``help`` lists the legal actions and these commands
(on ``err``, so ``out`` stays the agent's view) and ``q`` / ``quit`` / ``exit`` / ``:q`` stop the
game with status 0; ``play`` writes no record, so quitting loses nothing. The other seats of
Avalon and Diplomacy are filled by bots: any agent, with options (an
:class:`~cosplay_agents.harness.opponents.OpponentSpec`), as in a suite.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

from cosplay_agents.core.loops import run_owning_loop
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.core.trajectory import read_mcap
from cosplay_agents.harness.agents import make_agent
from cosplay_agents.harness.games import GameSpec
from cosplay_agents.harness.opponents import OpponentSpec
from cosplay_agents.harness.run.episode import decide, make_env

__all__ = ["help_text", "parse_discrete", "play", "replay"]

#: Typed at the prompt, these stop the game (status 0). They are not action names of any game,
#: so they cannot shadow a move.
_QUIT = {"q", "quit", "exit", ":q"}
#: Typed at the prompt, these print :func:`help_text` instead of acting.
_HELP = {"help", "?"}
_COMMANDS = "commands: help (this list), q / quit / exit / :q (stop here)\n"


def parse_discrete(line: str, observation: Mapping[str, Any], info: Mapping[str, Any]) -> int:
    """Turn a typed line into an action id: a number, or a name from ``valid_actions``.

    Names are matched case-insensitively against ``info["valid_actions"]``, which lists the
    legal actions in id order, so the k-th name is the k-th legal id of the mask.

    Raises:
        ValueError: the line is neither an id nor a legal action's name.
    """
    text = line.strip()
    if text.lstrip("-").isdigit():
        return int(text)
    valid = [str(v) for v in info.get("valid_actions", [])]
    mask = observation.get("action_mask")
    legal = [i for i, m in enumerate(mask) if m] if mask is not None else []
    lowered = [v.lower() for v in valid]
    if text.lower() in lowered and len(legal) == len(valid):
        return legal[lowered.index(text.lower())]
    raise ValueError(f"not an action id or legal action name: {text!r} (legal: {', '.join(valid)})")


def help_text(observation: Mapping[str, Any], info: Mapping[str, Any]) -> str:
    """What ``help`` prints: the legal actions now, then the prompt's commands.

    A game with an ``action_mask`` lists ``id name`` pairs, since either may be typed; a text
    game (Avalon, Diplomacy) lists its ``valid_actions`` and any ``action_templates`` (such as
    ``say <message>``), which stand for the free-text moves no list can enumerate.
    """
    valid = [str(v) for v in info.get("valid_actions", [])]
    mask = observation.get("action_mask")
    lines = []
    if mask is not None:
        legal = [i for i, m in enumerate(mask) if m]
        names = valid if len(valid) == len(legal) else [""] * len(legal)
        lines.append("legal actions (name or id):\n")
        lines += [f"  {i} {name}".rstrip() + "\n" for i, name in zip(legal, names, strict=True)]
    else:
        lines.append("legal actions:\n")
        lines += [f"  {v}\n" for v in valid]
        lines += [f"  {t}\n" for t in info.get("action_templates", [])]
    return "".join(lines) + _COMMANDS


def _read(
    inp: IO[str], err: IO[str], prompt: str, observation: Mapping[str, Any], info: Mapping[str, Any]
) -> str | None:
    """The next action line; ``None`` on EOF or a quit command. ``help`` is answered here."""
    while True:
        err.write(prompt)
        err.flush()
        line = inp.readline()
        command = line.strip().lower()
        if not line or command in _QUIT:
            return None
        if command in _HELP:
            err.write(help_text(observation, info))
            continue
        return line.rstrip("\n")


def play(
    spec: GameSpec,
    *,
    seed: int = 0,
    seat: str | None = None,
    opponents: str | OpponentSpec = "scripted",
    inp: IO[str],
    out: IO[str],
    err: IO[str],
) -> int:
    """Play one episode from ``inp``; returns 0 at the end of the game or on EOF / ``q``.

    ``opponents`` is an agent name or an :class:`OpponentSpec` (an agent with options, e.g.
    the decision agent on a served model).
    """
    env = make_env(spec, None, {})
    try:
        if spec.kind == "gym":
            return _play_gym(env, seed, inp, out, err)
        return run_owning_loop(
            _play_aec(
                env, spec, seed, seat or spec.seats[0], OpponentSpec.of(opponents), inp, out, err
            )
        )
    finally:
        env.close()


def _play_gym(env: Any, seed: int, inp: IO[str], out: IO[str], err: IO[str]) -> int:
    observation, info = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        out.write(observation["text"] + "\n")
        out.flush()
        while True:
            line = _read(inp, err, "action (name or id)> ", observation, info)
            if line is None:
                err.write("bye\n")
                return 0
            try:
                action = parse_discrete(line, observation, info)
                observation, reward, terminated, truncated, info = env.step(action)
            except ValueError as exc:
                err.write(f"{exc}\n")
                continue
            break
        total += float(reward)
        done = terminated or truncated
        note = f"  ({info['illegal_reason']})" if "illegal_reason" in info else ""
        err.write(f"reward {float(reward):g}, return {total:g}{note}\n")
    err.write(f"episode over: return {total:g}, score {info.get('score')}\n")
    return 0


async def _play_aec(
    env: Any,
    spec: GameSpec,
    seed: int,
    seat: str,
    opponents: OpponentSpec,
    inp: IO[str],
    out: IO[str],
    err: IO[str],
) -> int:
    if seat not in spec.seats:
        raise ValueError(f"unknown seat {seat!r} for {spec.key}; accepted: {', '.join(spec.seats)}")
    bots = {
        s: make_agent(opponents.name, spec.key, derive_seed(seed, s), opponents.options)
        for s in spec.seats
        if s != seat
    }
    env.reset(seed=seed)
    total = 0.0
    for agent in env.agent_iter():
        observation, reward, terminated, truncated, info = env.last()
        if agent == seat:
            total += float(reward)
        if terminated or truncated:
            env.step(None)
            continue
        if agent != seat:
            env.step(await decide(bots[agent], observation, info))
            continue
        out.write(observation["text"] + "\n")
        out.flush()
        line = _read(inp, err, f"{seat}> ", observation, info)
        if line is None:
            err.write("bye\n")
            return 0
        env.step(line)
        note = env.infos.get(seat, {}).get("illegal_reason")
        if note:
            err.write(f"note: {note}\n")
    err.write(f"game over: return {total:g}\n")
    return 0


def replay(path: str | Path, out: IO[str], *, seat: str | None = None, text: bool = True) -> int:
    """Print an episode from its MCAP file step by step: text view, action, reward."""
    trajectory = read_mcap(path)
    seats = ", ".join(f"{s}={a}" for s, a in trajectory.agents.items())
    out.write(f"episode {trajectory.episode_id}  game {trajectory.game}  seed {trajectory.seed}\n")
    out.write(f"seats: {seats}\n")
    for step in trajectory.steps:
        if seat is not None and step.agent != seat:
            continue
        out.write(f"\n--- t={step.t} {step.agent} ---\n")
        if text:
            out.write(step.text.rstrip("\n") + "\n")
        end = " [terminated]" if step.terminated else " [truncated]" if step.truncated else ""
        out.write(f">>> action: {step.action_name}  reward: {step.reward:g}{end}\n")
        for key, value in sorted(step.extras.items()):
            out.write(f"    {key}: {value}\n")
    meta = trajectory.meta
    out.write(f"\nstatus {meta.get('status')}  return {meta.get('return')}\n")
    return 0
