"""Speed of cosplay/SuperMario-v0 against raw nes-py stepping the same frames, in one run.

Three ways through the same NES frames (the scripted policy's 1-1 actions, each held
``frame_skip`` frames): bare ``NESEnv._frame_advance`` (the emulator alone), the package's
``SuperMarioBrosEnv.step`` per frame (what gym-super-mario-bros users run), and our env
(the package step per frame plus RAM decoding, terrain scan, text and info once per agent step).
Prints frames per second and the cost of our view relative to the package. Target: <= 10%.

    python benchmarks/mario_speed.py [--steps 2000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

from cosplay_agents.baselines.mario import ScriptedMarioPolicy
from cosplay_envs.mario_env import BUTTONS, SuperMarioEnv


def record_episodes(steps: int) -> list[tuple[int, list[int]]]:
    """Scripted-policy action lists (with their start no-ops), episodes back to back."""
    env, policy, episodes, total, seed = SuperMarioEnv(), ScriptedMarioPolicy(), [], 0, 0
    while total < steps:
        policy.reset(seed=seed)
        obs, info = env.reset(seed=seed)
        actions: list[int] = []
        done = False
        while not done and len(actions) < 200 and total < steps:
            action = policy.act(obs, info)
            obs, _, terminated, truncated, info = env.step(action)
            actions.append(action)
            total += 1
            done = terminated or truncated
        episodes.append((info["start_noops"], actions))
        seed += 1
    env.close()
    return episodes


def run_ours(episodes, frame_skip: int) -> tuple[int, float]:
    env = SuperMarioEnv(frame_skip=frame_skip)
    frames, start = 0, time.perf_counter()
    for noops, actions in episodes:
        env.reset(options={"state": {"start_noops": noops}})
        frames += noops
        for action in actions:
            _, _, terminated, _, info = env.step(action)
            frames += info["frames"]
            if terminated:
                break
    elapsed = time.perf_counter() - start
    env.close()
    return frames, elapsed


def run_raw(episodes, frame_skip: int, bare: bool) -> tuple[int, float]:
    from gym_super_mario_bros import SuperMarioBrosEnv

    nes = SuperMarioBrosEnv(target=(1, 1))
    frames, start = 0, time.perf_counter()
    for noops, actions in episodes:
        nes.reset()
        sequence = [0] * noops + [BUTTONS[a] for a in actions for _ in range(frame_skip)]
        for byte in sequence:
            if bare:
                nes._frame_advance(byte)
            else:
                terminated = nes.step(byte)[2]
                if terminated:
                    frames += 1
                    break
            frames += 1
    elapsed = time.perf_counter() - start
    nes.close()
    return frames, elapsed


def view_cost_us(episodes, repeats: int = 300) -> float:
    """Microseconds to decode RAM and build grid, text and predicates once (one agent step)."""
    from cosplay_envs.games import mario_features, mario_ram

    env = SuperMarioEnv()
    noops, actions = episodes[0]
    env.reset(options={"state": {"start_noops": noops, "actions": actions[:120]}})
    ram = env.unwrapped._nes.ram.copy()
    env.close()
    start = time.perf_counter()
    for _ in range(repeats):
        view = mario_ram.decode(ram)
        features = mario_features.scan(view)
        grid = view.grid()
        mario_features.describe(view, features, grid.tolist())
        mario_features.predicates(view, features)
    return 1e6 * (time.perf_counter() - start) / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="agent steps per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs")
    parser.add_argument("--frame-skip", type=int, default=4)
    args = parser.parse_args()
    episodes = record_episodes(args.steps)
    best: dict[str, float] = {}
    for _ in range(args.repeats):
        for name, runner in (
            ("nes-py frame_advance", lambda: run_raw(episodes, args.frame_skip, bare=True)),
            ("gym-super-mario-bros step", lambda: run_raw(episodes, args.frame_skip, bare=False)),
            ("cosplay SuperMario-v0", lambda: run_ours(episodes, args.frame_skip)),
        ):
            frames, elapsed = runner()
            best[name] = max(best.get(name, 0.0), frames / elapsed)
    package = best["gym-super-mario-bros step"]
    print(f"{args.steps} agent steps x {args.frame_skip} frames, best of {args.repeats}")
    for name, fps in best.items():
        print(f"  {name:28s} {fps:8.0f} frames/s   ratio to package step {fps / package:5.3f}")
    cost = 1 - best["cosplay SuperMario-v0"] / package
    print(f"text view cost vs the package's own step: {100 * cost:.1f}% (target <= 10%)")
    view_us = view_cost_us(episodes)
    step_us = 1e6 * args.frame_skip / package
    print(
        f"building the view: {view_us:.0f} us per agent step = {100 * view_us / step_us:.1f}% "
        f"of the {step_us:.0f} us the package spends on its {args.frame_skip} frames"
    )


if __name__ == "__main__":
    main()
