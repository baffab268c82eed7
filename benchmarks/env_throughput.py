"""Env throughput: cosplay's single-player envs against their PyPI peers, in one process.

Measures environment steps per second under a uniformly random legal policy (the same
policy code for every env, so only the envs differ), through ``gymnasium.make`` for every
env, with cosplay's text observations on and off:

- 2048: ``cosplay/2048-v0`` against ``gymnasium_2048/TwentyFortyEight-v0`` (gymnasium-2048);
  target: ours with text on >= 3x the peer.
- Tetris: ``cosplay/Tetris-v0`` placements against Tetris-Gymnasium's
  ``GroupedActionsObservations`` placements; target: >= 2x the peer.
- Candy Crush has no maintained PyPI peer (lmgame-bench vendors its own engine); its
  throughput is printed for reference.

Run: ``python benchmarks/env_throughput.py [--seconds 3]`` (needs the ``bench`` extra).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import cosplay_envs  # noqa: F401  (registers the ids)


def _legal(mask: np.ndarray) -> np.ndarray:
    legal = np.flatnonzero(mask)
    return legal if legal.size else np.arange(len(mask))


def measure(
    make: Callable[[], gym.Env], mask_of: Callable[[object, dict], np.ndarray], seconds: float
) -> float:
    """Steps per second of a random legal policy for about ``seconds`` of wall time."""
    env = make()
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=0)
    steps = 0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(100):
            action = int(rng.choice(_legal(mask_of(obs, info))))
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            if terminated or truncated:
                obs, info = env.reset()
        if time.perf_counter() >= deadline:
            break
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def _cosplay_mask(obs: object, info: dict) -> np.ndarray:
    return obs["action_mask"]  # type: ignore[index]


def main() -> None:
    """Print steps per second and our/peer ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    args = parser.parse_args()

    import gymnasium_2048  # noqa: F401  (registers the peer)
    from tetris_gymnasium.wrappers.grouped import GroupedActionsObservations

    rows: list[tuple[str, float, float | None, str]] = []

    peer_2048 = measure(
        lambda: gym.make("gymnasium_2048/TwentyFortyEight-v0"),
        lambda obs, info: np.ones(4, dtype=np.int8),
        args.seconds,
    )
    for text in (True, False):
        ours = measure(
            lambda t=text: gym.make("cosplay/2048-v0", text=t), _cosplay_mask, args.seconds
        )
        rows.append((f"2048 text={'on' if text else 'off'}", ours, peer_2048, "gymnasium-2048"))

    peer_tetris = measure(
        lambda: GroupedActionsObservations(gym.make("tetris_gymnasium/Tetris")),
        lambda obs, info: info["action_mask"],
        args.seconds,
    )
    for text in (True, False):
        ours = measure(
            lambda t=text: gym.make("cosplay/Tetris-v0", text=t), _cosplay_mask, args.seconds
        )
        rows.append(
            (
                f"Tetris text={'on' if text else 'off'}",
                ours,
                peer_tetris,
                "Tetris-Gymnasium grouped",
            )
        )

    for text in (True, False):
        ours = measure(
            lambda t=text: gym.make("cosplay/Candy-v0", text=t), _cosplay_mask, args.seconds
        )
        rows.append((f"Candy text={'on' if text else 'off'}", ours, None, "(no PyPI peer)"))

    print(f"{'env':<18} {'ours steps/s':>13} {'peer steps/s':>13} {'ratio':>7}  peer")
    for name, ours, peer, peer_name in rows:
        peer_cell = f"{peer:13.0f}" if peer else f"{'-':>13}"
        ratio = f"{ours / peer:7.2f}" if peer else f"{'-':>7}"
        print(f"{name:<18} {ours:13.0f} {peer_cell} {ratio}  {peer_name}")


if __name__ == "__main__":
    main()
