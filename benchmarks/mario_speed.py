"""Speed of cosplay/SuperMario-v0 against raw nes-py stepping the same frames, in one run.

Three ways through the same NES frames (the scripted policy's 1-1 actions, each held
``frame_skip`` frames, with each episode's seeded start no-ops):

* ``nes-py frame_advance``: the bare emulator (nes-py's ``NESEnv._frame_advance``), the peer
  the issue names;
* ``gym-super-mario-bros step``: the package's ``SuperMarioBrosEnv.step`` per frame (what its
  users run: emulator plus the package's per-frame reward, info and RAM hacks);
* ``cosplay SuperMario-v0``: our env (the package step per frame, plus RAM decoding, terrain
  scan, grid, text and info once per agent step).

A shared machine's load drifts, so a ratio of two separately timed best runs can be biased
either way. The script therefore runs the three in *rounds*, interleaved (each round rotates
which runs first), computes the ratios within each round, and reports their medians. It also
times building the view on its own (RAM decode, scan, grid, text, predicates, from the RAM
recorded after every agent step) in the same rounds: the cost our text view adds, as a share
of the bare emulator's time for a step's frames in that round.
Target: the text view costs at most 10% of the raw emulator speed.

    python benchmarks/mario_speed.py [--steps 600] [--rounds 7]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from cosplay_agents.baselines.mario import ScriptedMarioPolicy
from cosplay_envs.mario import features as mario_features
from cosplay_envs.mario import ram as mario_ram
from cosplay_envs.mario.env import BUTTONS, SuperMarioEnv

Episodes = list[tuple[int, list[int]]]


def record_episodes(steps: int) -> tuple[Episodes, list[np.ndarray]]:
    """Scripted-policy action lists (with their start no-ops), and the RAM after every step."""
    env, policy, episodes, total, seed = SuperMarioEnv(), ScriptedMarioPolicy(), [], 0, 0
    rams: list[np.ndarray] = []
    while total < steps:
        policy.reset(seed=seed)
        obs, info = env.reset(seed=seed)
        actions: list[int] = []
        done = False
        while not done and len(actions) < 200 and total < steps:
            action = policy.act(obs, info)
            obs, _, terminated, truncated, info = env.step(action)
            actions.append(action)
            rams.append(env._nes.ram.copy())
            total += 1
            done = terminated or truncated
        episodes.append((info["start_noops"], actions))
        seed += 1
    env.close()
    return episodes, rams


def ours(env: SuperMarioEnv, episodes: Episodes) -> int:
    """Play the episodes through our env; return the frames emulated."""
    frames = 0
    for noops, actions in episodes:
        env.reset(options={"state": {"start_noops": noops}})
        frames += noops
        for action in actions:
            _, _, terminated, _, info = env.step(action)
            frames += info["frames"]
            if terminated:
                break
    return frames


def raw(nes, episodes: Episodes, frame_skip: int, bare: bool) -> int:
    """Play the same frames on the package env, bare (``_frame_advance``) or via ``step``."""
    frames = 0
    for noops, actions in episodes:
        nes.reset()
        sequence = [0] * noops + [BUTTONS[a] for a in actions for _ in range(frame_skip)]
        for byte in sequence:
            frames += 1
            if bare:
                nes._frame_advance(byte)
            elif nes.step(byte)[2]:
                break
    return frames


def build_views(rams: list[np.ndarray]) -> int:
    """Build the whole view (decode, scan, grid, text, predicates) from each recorded RAM."""
    for ram in rams:
        view = mario_ram.decode(ram)
        features = mario_features.scan(view)
        grid = view.grid()
        mario_features.describe(view, features, grid.tolist())
        mario_features.predicates(view, features)
    return len(rams)


def main() -> None:
    """Run the interleaved rounds and print frame rates, median ratios and the view's cost."""
    from gym_super_mario_bros import SuperMarioBrosEnv

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="agent steps per round")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds")
    parser.add_argument("--frame-skip", type=int, default=4)
    args = parser.parse_args()
    episodes, rams = record_episodes(args.steps)
    env = SuperMarioEnv(frame_skip=args.frame_skip)
    nes = SuperMarioBrosEnv(target=(1, 1))
    runners: dict[str, Callable[[], int]] = {
        "nes-py frame_advance": lambda: raw(nes, episodes, args.frame_skip, bare=True),
        "gym-super-mario-bros step": lambda: raw(nes, episodes, args.frame_skip, bare=False),
        "cosplay SuperMario-v0": lambda: ours(env, episodes),
    }
    names = list(runners)
    fps: dict[str, list[float]] = {name: [] for name in names}
    view_share: list[float] = []  # per round: view time per step / bare time for its frames
    for round_index in range(args.rounds):
        shift = round_index % len(names)
        for name in names[shift:] + names[:shift]:
            start = time.perf_counter()
            frames = runners[name]()
            fps[name].append(frames / (time.perf_counter() - start))
        start = time.perf_counter()
        built = build_views(rams)
        view_s = (time.perf_counter() - start) / built
        bare_step_s = args.frame_skip / fps["nes-py frame_advance"][-1]
        view_share.append(view_s / bare_step_s)
    env.close()
    nes.close()
    ours_fps = fps["cosplay SuperMario-v0"]
    print(
        f"{args.rounds} interleaved rounds of {args.steps} agent steps x {args.frame_skip} "
        "frames (medians over rounds)"
    )
    for name in names:
        ratios = [o / r for o, r in zip(ours_fps, fps[name], strict=True)]
        print(
            f"  {name:28s} {statistics.median(fps[name]):8.0f} frames/s   "
            f"cosplay / this: median {statistics.median(ratios):5.3f} "
            f"(rounds {min(ratios):.3f}-{max(ratios):.3f})"
        )
    bare_ratio = statistics.median(
        o / r for o, r in zip(ours_fps, fps["nes-py frame_advance"], strict=True)
    )
    package_ratio = statistics.median(
        o / r for o, r in zip(ours_fps, fps["gym-super-mario-bros step"], strict=True)
    )
    print(f"end to end: cosplay runs at {100 * bare_ratio:.1f}% of raw nes-py frame_advance")
    print(f"            and {100 * package_ratio:.1f}% of the package's own step")
    step_us = 1e6 * args.frame_skip / statistics.median(fps["nes-py frame_advance"])
    print(
        f"text view alone: median {100 * statistics.median(view_share):.1f}% of the time raw "
        f"nes-py takes for a step's {args.frame_skip} frames (~{step_us:.0f} us; rounds "
        f"{100 * min(view_share):.1f}-{100 * max(view_share):.1f}%; target <= 10%)"
    )


if __name__ == "__main__":
    main()
