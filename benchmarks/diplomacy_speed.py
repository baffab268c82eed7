"""Seconds per phase: the cosplay Diplomacy env against the raw ``diplomacy`` engine.

Both sides play the same number of seeded games of ``--phases`` processed phases with
uniformly random legal orders for all seven powers. The raw side does only the engine work
(``get_all_possible_orders``, ``get_orderable_locations``, ``set_orders``, ``process``); the
env side runs the full AEC loop with press off (``negotiation_rounds=0``): observations,
text views, infos, predicates and order validation included. Games alternate between the two
sides so that machine noise hits both alike. Target: the env adds at most 20%.

Run: ``python benchmarks/diplomacy_speed.py --games 20 --phases 20``.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time

import numpy as np

from cosplay_agents.policy import RandomPolicy
from cosplay_envs import diplomacy_v0


def raw_game(engine: object, seed: int, phases: int) -> tuple[float, int]:
    """One raw-engine game; returns (seconds, phases processed)."""
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    game = engine.Game()
    done = 0
    while not game.is_game_done and done < phases:
        possible = game.get_all_possible_orders()
        for power in game.powers:
            orders = [
                str(rng.choice(possible[loc]))
                for loc in game.get_orderable_locations(power)
                if possible[loc]
            ]
            game.set_orders(power, orders)
        game.process()
        done += 1
    return time.perf_counter() - start, done


def env_game(env: object, seed: int) -> tuple[float, int]:
    """One env game with random policies; returns (seconds, phases processed)."""
    policies = {a: RandomPolicy(seed * 7 + i) for i, a in enumerate(env.possible_agents)}
    start = time.perf_counter()
    env.reset(seed=seed)
    for agent in env.agent_iter():
        obs, _, term, trunc, info = env.last()
        env.step(None if term or trunc else policies[agent].act(obs, info))
    return time.perf_counter() - start, env.unwrapped.phases_processed


def main() -> None:
    """Run both sides and print per-phase times and their ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", type=int, default=20)
    parser.add_argument("--phases", type=int, default=20)
    args = parser.parse_args()
    env = diplomacy_v0.env(max_phases=args.phases, negotiation_rounds=0)
    engine = env.unwrapped._engine
    raw_game(engine, 0, 2)  # warm both: map load, convoy cache
    env_game(env, 0)
    raw_times, env_times, raw_phases, env_phases = [], [], 0, 0
    gc.collect()
    for seed in range(args.games):
        seconds, phases = raw_game(engine, seed, args.phases)
        raw_times.append(seconds / phases)
        raw_phases += phases
        seconds, phases = env_game(env, seed)
        env_times.append(seconds / phases)
        env_phases += phases
    raw_mean, env_mean = statistics.fmean(raw_times), statistics.fmean(env_times)
    print(f"games {args.games} x up to {args.phases} phases (raw {raw_phases}, env {env_phases})")
    for name, times in (("raw engine ", raw_times), ("cosplay env", env_times)):
        mean, median = statistics.fmean(times) * 1e3, statistics.median(times) * 1e3
        print(f"{name}  : {mean:7.3f} ms/phase (median {median:.3f})")
    print(f"ratio env/raw: {env_mean / raw_mean:.3f} (target <= 1.20)")


if __name__ == "__main__":
    main()
