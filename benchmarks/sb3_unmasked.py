"""Plain PPO without action masks, against a random policy, under each ``illegal_action`` rule.

Why: by default a masked (illegal) move in 2048, Candy and Tetris is the paper's silent no-op,
so a learner that cannot see the mask gets no signal against it. ``illegal_action="penalty"``
and ``"terminate"`` (:mod:`cosplay_envs.illegal`) exist to give it one. This benchmark measures
whether they do: stable-baselines3's ``PPO`` (no masks, ``MlpPolicy`` on the numeric board)
trains once under each rule, then every policy plays the *same* evaluation game, the registered
env with its default ``noop`` rule and step cap, on held-out seeds, scored by the game's native
``info["score"]``. Random policies are the yardstick: uniform over every action id (what an
unmasked policy could do with no learning at all) and uniform over the legal moves (what a mask
gives for free, for reference).

Each PPO policy is evaluated twice: greedy (``deterministic=True``, SB3's evaluation default) and
sampled from its action distribution. Under ``noop`` a greedy policy that picks an illegal move
sees the same board again and picks it again until the step cap, so the two can differ a lot.

The table gives mean +- 95% Student-t half-width over the evaluation episodes, the share of
illegal steps, and the difference to the all-actions random policy with Welch's 95% interval.
The intervals cover evaluation episodes of one trained policy per rule, not training seeds:
rerun with other ``--train-seed`` values to see how much a training run varies.

Run: ``python benchmarks/sb3_unmasked.py [--games 2048 tetris candy] [--rules noop penalty
terminate] [--steps 50000] [--episodes 30] [--penalty -1] [--train-seed 0]
[--out results.json]``; ``--quick`` runs a tiny version in seconds (CI runs it). Needs the
``sb3`` extra.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from scipy import stats
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from cosplay_envs.wrappers import NumericMaskedObservation

GAMES = {
    "2048": "cosplay_envs:cosplay/2048-v0",
    "tetris": "cosplay_envs:cosplay/Tetris-v0",
    "candy": "cosplay_envs:cosplay/Candy-v0",
}
RULES = ("noop", "penalty", "terminate")
#: Evaluation seeds start here; training envs are seeded from ``--train-seed`` (small numbers).
EVAL_SEED_BASE = 1_000_000
#: What ``--quick`` sets (a pipeline check for CI, not a measurement).
QUICK = {"games": ["2048"], "steps": 256, "episodes": 3, "n_steps": 32}

#: A policy for one evaluation episode: (numeric observation, legal mask) -> action id.
Act = Callable[[np.ndarray, np.ndarray], int]


@dataclass(frozen=True)
class Episodes:
    """What one policy scored on the evaluation seeds."""

    scores: list[float]
    steps: list[int]
    illegal: list[int]

    @property
    def illegal_share(self) -> float:
        """Illegal steps over all steps played."""
        return sum(self.illegal) / max(1, sum(self.steps))


def make_env(env_id: str, rule: str = "noop", penalty: float = -1.0) -> gym.Env:
    """The numeric, flattened view SB3's ``MlpPolicy`` trains on, under ``rule``."""
    env = gym.make(env_id, text=False, illegal_action=rule, illegal_penalty=penalty)
    return NumericMaskedObservation(env, flatten=True)


def evaluate(env_id: str, act_for: Callable[[int], Act], episodes: int) -> Episodes:
    """Play ``episodes`` games of the default (``noop``) env on held-out seeds.

    ``act_for(i)`` gives the policy for episode ``i`` (random policies draw from a generator
    seeded by ``i``, so every episode is reproducible on its own).
    """
    env = make_env(env_id)
    scores, steps, illegal = [], [], []
    for i in range(episodes):
        act = act_for(i)
        obs, info = env.reset(seed=EVAL_SEED_BASE + i)
        n = bad = 0
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(act(obs, env.action_masks()))
            n += 1
            bad += "illegal_reason" in info
            done = terminated or truncated
        scores.append(float(info["score"]))
        steps.append(n)
        illegal.append(bad)
    env.close()
    return Episodes(scores, steps, illegal)


def random_any(n_actions: int) -> Callable[[int], Act]:
    """Uniform over every action id, legal or not."""

    def act_for(i: int) -> Act:
        rng = np.random.default_rng(i)
        return lambda obs, mask: int(rng.integers(n_actions))

    return act_for


def random_legal() -> Callable[[int], Act]:
    """Uniform over the legal moves (the mask), for reference."""

    def act_for(i: int) -> Act:
        rng = np.random.default_rng(i)
        return lambda obs, mask: int(rng.choice(np.flatnonzero(mask)))

    return act_for


def ppo_policy(model: PPO, deterministic: bool) -> Callable[[int], Act]:
    """The trained PPO's action: the most probable one, or one drawn from its distribution.

    Draws come from a generator of the episode's own (not torch's global one), so a sampled
    episode is reproducible on its own; greedy is what ``model.predict(deterministic=True)``
    returns.
    """
    policy = model.policy

    def act_for(i: int) -> Act:
        rng = np.random.default_rng(i)

        def act(obs: np.ndarray, mask: np.ndarray) -> int:
            tensor, _ = policy.obs_to_tensor(obs)
            with torch.no_grad():
                probs = policy.get_distribution(tensor).distribution.probs[0]
            p = probs.numpy().astype(np.float64)
            if deterministic:
                return int(p.argmax())
            return int(rng.choice(p.size, p=p / p.sum()))

        return act

    return act_for


def train(env_id: str, rule: str, steps: int, n_steps: int, seed: int, penalty: float) -> PPO:
    """Plain PPO (no masks) on four copies of the env under ``rule``."""
    vec = make_vec_env(lambda: make_env(env_id, rule, penalty), n_envs=4, seed=seed)
    model = PPO("MlpPolicy", vec, n_steps=n_steps, batch_size=min(256, 4 * n_steps),
                seed=seed, device="cpu", verbose=0)  # fmt: skip
    model.learn(total_timesteps=steps)
    vec.close()
    return model


def run_game(game: str, args: argparse.Namespace) -> dict[str, Episodes]:
    """Every condition's evaluation episodes for one game."""
    env_id = GAMES[game]
    probe = gym.make(env_id, text=False)
    n_actions = int(probe.action_space.n)
    probe.close()
    results = {
        "random (all actions)": evaluate(env_id, random_any(n_actions), args.episodes),
        "random (legal moves only)": evaluate(env_id, random_legal(), args.episodes),
    }
    for rule in args.rules:
        start = time.perf_counter()
        model = train(env_id, rule, args.steps, args.n_steps, args.train_seed, args.penalty)
        took = time.perf_counter() - start
        print(f"  {game}: PPO trained under {rule!r}: {args.steps} steps in {took:.0f} s",
              file=sys.stderr, flush=True)  # fmt: skip
        for deterministic, how in ((True, "greedy"), (False, "sampled")):
            policy = ppo_policy(model, deterministic)
            results[f"PPO, {rule} ({how})"] = evaluate(env_id, policy, args.episodes)
    return results


def _interval(values: Sequence[float]) -> str:
    """``mean +- t half-width``; ``mean [low, high]`` where the interval is cut at 0 (scores)."""
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if x.size < 2 or x.std() == 0:
        return f"{mean:.1f}"
    half = float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    if mean - half < 0:
        return f"{mean:.1f} [0.0, {mean + half:.1f}]"
    return f"{mean:.1f} +- {half:.1f}"


def _difference(values: Sequence[float], baseline: Sequence[float]) -> str:
    """Mean difference with Welch's 95% interval (``n/a`` when both samples are constant)."""
    a, b = np.asarray(values, dtype=float), np.asarray(baseline, dtype=float)
    diff = float(a.mean() - b.mean())
    if a.size < 2 or b.size < 2 or (a.std() == 0 and b.std() == 0):
        return f"{diff:+.1f}"
    ci = stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
    return f"{diff:+.1f} [{ci.low:+.1f}, {ci.high:+.1f}]"


def table(game: str, results: dict[str, Episodes]) -> str:
    """One game's Markdown table."""
    base = results["random (all actions)"].scores
    lines = [
        f"### {game}",
        "",
        "| policy | n | score (mean +- 95% CI) | illegal steps | vs random (all actions) |",
        "|---|---|---|---|---|",
    ]
    for name, ep in results.items():
        versus = "" if name == "random (all actions)" else _difference(ep.scores, base)
        lines.append(f"| {name} | {len(ep.scores)} | {_interval(ep.scores)} | "
                     f"{100 * ep.illegal_share:.1f}% | {versus} |")  # fmt: skip
    return "\n".join(lines)


def parse(argv: Sequence[str] | None) -> argparse.Namespace:
    """Command-line options; ``--quick`` overrides the sizes with :data:`QUICK`."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--games", nargs="+", choices=sorted(GAMES), default=["2048", "tetris", "candy"])
    p.add_argument("--rules", nargs="+", choices=RULES, default=list(RULES),
                   help="illegal_action rules to train PPO under")  # fmt: skip
    p.add_argument("--steps", type=int, default=50_000, help="PPO training steps per rule")
    p.add_argument("--episodes", type=int, default=30, help="evaluation episodes per policy")
    p.add_argument("--n-steps", type=int, default=256, help="PPO rollout length per env")
    p.add_argument("--train-seed", type=int, default=0)
    p.add_argument("--penalty", type=float, default=-1.0, help="illegal_penalty when training")
    p.add_argument("--out", type=Path, help="write every episode's numbers here (JSON)")
    p.add_argument("--quick", action="store_true", help="a tiny run that checks the pipeline")
    args = p.parse_args(argv)
    if args.quick:
        for key, value in QUICK.items():
            setattr(args, key, value)
    if args.steps < 1 or args.episodes < 1 or args.n_steps < 2:
        p.error("--steps and --episodes must be >= 1 and --n-steps >= 2")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Train, evaluate and print one table per game."""
    args = parse(argv)
    torch.set_num_threads(1)  # a small MLP: more threads only contend on a shared machine
    print(f"PPO without masks: {args.steps} steps per rule, {args.episodes} evaluation "
          f"episodes (seeds {EVAL_SEED_BASE}+), train seed {args.train_seed}, "
          f"penalty {args.penalty}\n")  # fmt: skip
    everything: dict[str, Any] = {"args": {k: str(v) for k, v in vars(args).items()}, "games": {}}
    for game in args.games:
        results = run_game(game, args)
        print(table(game, results) + "\n", flush=True)
        everything["games"][game] = {
            name: {"scores": ep.scores, "steps": ep.steps, "illegal": ep.illegal}
            for name, ep in results.items()
        }
    if args.out is not None:
        args.out.write_text(json.dumps(everything, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
