"""Seconds per phase: the cosplay Diplomacy env against the raw ``diplomacy`` engine.

Both sides play the same number of seeded games of ``--phases`` processed phases with
uniformly random legal orders for all seven powers, picked the same way on both sides: one
``rng.choice`` per orderable unit (``--agent random`` uses ``RandomPolicy`` on the env side
instead, which re-sorts the already sorted lists it is given). The raw side does only the
engine work (``get_all_possible_orders``, ``get_orderable_locations``, ``set_orders``,
``process``); the env side runs the full AEC loop with press off (``negotiation_rounds=0``):
observations, text views, infos, predicates and order validation included. The run is a
series of rounds, each ``--burst`` env games then the same seeds on the raw engine (ours,
raw, ours, raw, ...), so that machine noise hits both sides alike; the figure reported is the
median over rounds of the per-round ratio of seconds per phase, which a burst of noise in a
few rounds cannot move. The two sides draw their orders from different generators, so their
games differ; a burst of several games per round evens out how busy a game's board is. Both
wall-clock and CPU (``process_time``) seconds are reported; on a shared machine the CPU
figure is the one other processes disturb least. Target: the env adds at most 20% (median
ratio <= 1.20).

Run: ``python benchmarks/diplomacy_speed.py --games 20 --burst 3 --phases 20``.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time

import numpy as np

from cosplay_agents.policy import RandomPolicy
from cosplay_envs import diplomacy_v0


def raw_game(engine: object, seed: int, phases: int) -> tuple[float, float, int]:
    """One raw-engine game; returns (wall seconds, CPU seconds, phases processed)."""
    rng = np.random.default_rng(seed)
    start, cpu = time.perf_counter(), time.process_time()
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
    return time.perf_counter() - start, time.process_time() - cpu, done


def same_work_orders(rng: np.random.Generator, info: dict) -> str:
    """The raw side's agent on the env's interface: one uniform pick per unit, no re-sorting.

    The env already hands over each unit's legal orders sorted, so this does exactly the
    raw loop's ``rng.choice`` per orderable location, plus joining the picks into the text
    action the env takes.
    """
    return "\n".join(str(rng.choice(orders)) for orders in info["legal_orders"].values())


def env_game(env: object, seed: int, agent_kind: str = "same") -> tuple[float, float, int]:
    """One env game with random agents; returns (wall seconds, CPU seconds, phases).

    ``agent_kind="same"`` uses :func:`same_work_orders`; ``"random"`` the project's
    :class:`~cosplay_agents.policy.RandomPolicy` (which re-sorts what it is given).
    """
    policies = {a: RandomPolicy(seed * 7 + i) for i, a in enumerate(env.possible_agents)}
    start, cpu = time.perf_counter(), time.process_time()
    env.reset(seed=seed)
    for agent in env.agent_iter():
        obs, _, term, trunc, info = env.last()
        if term or trunc:
            action = None
        elif agent_kind == "same":
            action = same_work_orders(policies[agent].rng, info)
        else:
            action = policies[agent].act(obs, info)
        env.step(action)
    return time.perf_counter() - start, time.process_time() - cpu, env.unwrapped.phases_processed


def main() -> None:
    """Run alternating rounds and print per-phase times and the median per-round ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", type=int, default=20, help="rounds")
    parser.add_argument("--burst", type=int, default=3, help="games per side in a round")
    parser.add_argument("--phases", type=int, default=20)
    parser.add_argument(
        "--agent",
        choices=("same", "random"),
        default="same",
        help="env-side agent: the raw loop's picks ('same') or RandomPolicy ('random')",
    )
    args = parser.parse_args()
    env = diplomacy_v0.env(max_phases=args.phases, negotiation_rounds=0)
    engine = env.unwrapped._engine
    raw_game(engine, 0, 2)  # warm both: map load, convoy cache
    env_game(env, 0, args.agent)
    # side -> (wall, cpu) -> seconds per phase of each round
    times: dict[str, tuple[list[float], list[float]]] = {"env": ([], []), "raw": ([], [])}
    phases = {"env": 0, "raw": 0}
    gc.collect()
    for round_index in range(args.games):
        seeds = range(round_index * args.burst, (round_index + 1) * args.burst)
        for side in ("env", "raw"):  # ours, raw, ours, raw, ...
            if side == "env":
                runs = [env_game(env, seed, args.agent) for seed in seeds]
            else:
                runs = [raw_game(engine, seed, args.phases) for seed in seeds]
            count = sum(n for _, _, n in runs)
            phases[side] += count
            times[side][0].append(sum(w for w, _, _ in runs) / count)
            times[side][1].append(sum(c for _, c, _ in runs) / count)
    print(f"env-side agent: {args.agent}")
    print(
        f"{args.games} rounds x {args.burst} games per side x up to {args.phases} phases "
        f"(env {phases['env']}, raw {phases['raw']} phases)"
    )
    for name, side in (("cosplay env", "env"), ("raw engine ", "raw")):
        wall, cpu = (statistics.median(t) * 1e3 for t in times[side])
        print(f"{name}: median {wall:7.3f} ms/phase wall, {cpu:7.3f} ms/phase CPU")
    for clock, k in (("wall", 0), ("CPU ", 1)):
        ratios = [e / r for e, r in zip(times["env"][k], times["raw"][k], strict=True)]
        quartiles = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else ratios * 3
        print(
            f"ratio env/raw ({clock}): median {statistics.median(ratios):.3f} over "
            f"{len(ratios)} rounds (quartiles {quartiles[0]:.3f}..{quartiles[2]:.3f}); "
            "target <= 1.20"
        )


if __name__ == "__main__":
    main()
