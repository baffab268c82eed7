"""Env throughput: cosplay's single-player envs against their PyPI peers, in one process.

Measures environment steps per second under a uniformly random legal policy (the same
cheap policy code for every env, so only the envs differ), through ``gymnasium.make`` for
every env, with cosplay's text observations on and off. Ours and the peer run in alternating
short bursts and the reported ratio is the median of the per-burst ratios, so a noisy shared
machine does not favour whichever env happened to run while it was quiet.

- 2048: ``cosplay/2048-v0`` against ``gymnasium_2048/TwentyFortyEight-v0`` (gymnasium-2048);
  target: ours with text on >= 3x the peer. Missed since each slide's effect also reports the
  shape of the board it leaves (corner, ordered lines, pairs: ~4 us a step; measured in one
  run under load: 1.85x against 2.89x before; docs/envs/2048.md).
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


class _RandomLegal:
    """A random legal policy cheap enough not to dominate a fast env's step time."""

    def __init__(self) -> None:
        self._draws = np.random.default_rng(0).integers(0, 1 << 30, size=1 << 16).tolist()
        self._i = 0

    def __call__(self, mask: np.ndarray) -> int:
        legal = np.flatnonzero(mask)
        self._i = (self._i + 1) & 0xFFFF
        draw = self._draws[self._i]
        return int(legal[draw % legal.size]) if legal.size else draw % len(mask)


class _Runner:
    """One live env stepped by the random legal policy in timed bursts."""

    def __init__(
        self, make: Callable[[], gym.Env], mask_of: Callable[[object, dict], np.ndarray]
    ) -> None:
        self.env = make()
        self.mask_of = mask_of
        self.policy = _RandomLegal()
        self.obs, self.info = self.env.reset(seed=0)

    def burst(self, seconds: float) -> float:
        """Steps per second over a burst of about ``seconds``."""
        env, mask_of, policy = self.env, self.mask_of, self.policy
        obs, info = self.obs, self.info
        steps = 0
        start = time.perf_counter()
        deadline = start + seconds
        while True:
            for _ in range(50):
                obs, _, terminated, truncated, info = env.step(policy(mask_of(obs, info)))
                steps += 1
                if terminated or truncated:
                    obs, info = env.reset()
            if time.perf_counter() >= deadline:
                break
        self.obs, self.info = obs, info
        return steps / (time.perf_counter() - start)


def compare(
    ours: _Runner, peer: _Runner | None, seconds: float, rounds: int = 6
) -> tuple[float, float | None, float | None]:
    """Median steps/s of ours and the peer, and the median of per-round ratios.

    Bursts alternate between the two envs so that a shared, noisy machine slows both alike;
    the per-round ratio is what the targets are about.
    """
    ours_rates, peer_rates, ratios = [], [], []
    for _ in range(rounds):
        ours_rates.append(ours.burst(seconds / rounds))
        if peer is not None:
            peer_rates.append(peer.burst(seconds / rounds))
            ratios.append(ours_rates[-1] / peer_rates[-1])
    if peer is None:
        return float(np.median(ours_rates)), None, None
    return float(np.median(ours_rates)), float(np.median(peer_rates)), float(np.median(ratios))


def _cosplay_mask(obs: object, info: dict) -> np.ndarray:
    return obs["action_mask"]  # type: ignore[index]


def main() -> None:
    """Print steps per second and our/peer ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per env pair")
    args = parser.parse_args()

    import gymnasium_2048  # noqa: F401  (registers the peer)
    from tetris_gymnasium.wrappers.grouped import GroupedActionsObservations

    all_legal = np.ones(4, dtype=np.int8)
    peer_2048 = _Runner(
        lambda: gym.make("gymnasium_2048/TwentyFortyEight-v0"), lambda o, i: all_legal
    )
    peer_tetris = _Runner(
        lambda: GroupedActionsObservations(gym.make("tetris_gymnasium/Tetris")),
        lambda o, i: i["action_mask"],
    )
    cases = [
        ("2048", "cosplay/2048-v0", peer_2048, "gymnasium-2048"),
        ("Tetris", "cosplay/Tetris-v0", peer_tetris, "Tetris-Gymnasium grouped"),
        ("Candy", "cosplay/Candy-v0", None, "(no PyPI peer)"),
    ]
    rows: list[tuple[str, float, float | None, float | None, str]] = []
    for label, env_id, peer, peer_name in cases:
        for text in (True, False):
            ours = _Runner(lambda e=env_id, t=text: gym.make(e, text=t), _cosplay_mask)
            rate, peer_rate, ratio = compare(ours, peer, args.seconds)
            rows.append(
                (f"{label} text={'on' if text else 'off'}", rate, peer_rate, ratio, peer_name)
            )

    print(f"{'env':<18} {'ours steps/s':>13} {'peer steps/s':>13} {'ratio':>7}  peer")
    for name, ours, peer, ratio, peer_name in rows:
        peer_cell = f"{peer:13.0f}" if peer else f"{'-':>13}"
        ratio_cell = f"{ratio:7.2f}" if ratio else f"{'-':>7}"
        print(f"{name:<18} {ours:13.0f} {peer_cell} {ratio_cell}  {peer_name}")


if __name__ == "__main__":
    main()
