"""Seconds per phase: the cosplay Diplomacy env against the raw ``diplomacy`` engine.

Both sides play exactly the same games. A first, untimed pass plays each seeded game through
the env with uniformly random legal orders (one ``rng.choice`` per orderable unit) and records
every power's orders of every phase. The timed passes then replay those order scripts: the
raw side does only the engine work a caller of the engine needs (``get_all_possible_orders``,
``get_orderable_locations``, ``set_orders``, ``process``); the env side runs the full AEC loop
with press off (``negotiation_rounds=0``) with a replaying agent: observations, text views,
infos, predicates and order validation included. Replaying keeps the boards, and so the
engine's own cost, identical on both sides, and keeps agent cost (choosing and writing
orders) out of both, so the ratio is the wrapper's overhead alone: before timing, each
script becomes the text actions the env takes and, for the raw side, new strings split from
those texts (what an agent hands the engine is a new string each game; the recorded ones
already had their hashes computed, which made the engine ~2% faster). Rounds alternate
(ours, raw, ours, raw, ...) so that machine noise hits both sides alike; the figure reported
is the median over rounds of the per-round ratio of seconds per phase. Both wall-clock and CPU
(``process_time``) seconds are reported. Target: the env adds at most 20% (median <= 1.20).

Run: ``python benchmarks/diplomacy_speed.py --games 40 --burst 3 --phases 20``.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time

import numpy as np

from cosplay_envs import diplomacy_v0
from cosplay_envs.diplomacy.rules import validate_orders

#: One game's orders: engine phase name (``"S1901M"``) -> power -> order lines, in order.
Script = dict[str, dict[str, list[str]]]


def record_script(env: object, seed: int) -> Script:
    """Play one env game with random legal orders and return every phase's orders (untimed)."""
    rng = np.random.default_rng(seed)
    script: Script = {}
    env.reset(seed=seed)
    for _agent in env.agent_iter():
        _, _, term, trunc, info = env.last()
        if term or trunc:
            env.step(None)
            continue
        picks = "\n".join(str(rng.choice(o)) for o in info["legal_orders"].values())
        raw = env.unwrapped
        # Record what the env will accept (e.g. no builds beyond the allowed count), so the
        # bare engine is given exactly the orders the env passes on and both boards agree.
        accepted, _ = validate_orders(raw._game, raw._snapshot, info["power"], picks)
        script.setdefault(raw._game.get_current_phase(), {})[info["power"]] = accepted
        env.step(picks)
    return script


def raw_game(engine: object, script: Script, phases: int) -> tuple[float, float, int]:
    """Replay ``script`` for ``phases`` phases on the bare engine (a phase the script lacks
    is one the env asked nobody about: processed with no orders, as the env does).

    Returns (wall seconds, CPU seconds, phases).
    """
    start, cpu = time.perf_counter(), time.process_time()
    game = engine.Game()
    done = 0
    while not game.is_game_done and done < phases:
        orders = script.get(game.get_current_phase(), {})
        game.get_all_possible_orders()
        for power in game.powers:
            game.get_orderable_locations(power)
            if power in orders:
                game.set_orders(power, orders[power])
        game.process()
        done += 1
    return time.perf_counter() - start, time.process_time() - cpu, done


def action_texts(script: Script) -> dict[str, dict[str, str]]:
    """The script as the text actions the env takes (joined before timing: choosing and
    writing orders is the agent's work, kept out of both sides like the choice itself)."""
    return {phase: {p: "\n".join(o) for p, o in orders.items()} for phase, orders in script.items()}


def env_game(env: object, seed: int, texts: dict[str, dict[str, str]]) -> tuple[float, float, int]:
    """Replay :func:`action_texts` through the env's AEC loop; returns (wall s, CPU s, phases).

    The agent reads the phase from its ``info``, as a real agent would.
    """
    start, cpu = time.perf_counter(), time.process_time()
    env.reset(seed=seed)
    for _agent in env.agent_iter():
        _, _, term, trunc, info = env.last()
        if term or trunc:
            action = None
        else:
            action = texts.get(info["phase"], {}).get(info["power"], "")
        env.step(action)
    return time.perf_counter() - start, time.process_time() - cpu, env.unwrapped.phases_processed


def main() -> None:
    """Run alternating rounds and print per-phase times and the median per-round ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", type=int, default=40, help="rounds")
    parser.add_argument("--burst", type=int, default=3, help="games per side in a round")
    parser.add_argument("--phases", type=int, default=20)
    args = parser.parse_args()
    env = diplomacy_v0.env(max_phases=args.phases, negotiation_rounds=0)
    engine = env.unwrapped._engine
    total = args.games * args.burst
    scripts = {seed: record_script(env, seed) for seed in range(total + 1)}
    texts = {seed: action_texts(script) for seed, script in scripts.items()}
    # The raw side gets the same orders as new strings split from those texts, like the
    # env's: the recorded ones already had their hashes computed during recording.
    fresh = {
        seed: {ph: {p: t.split("\n") if t else [] for p, t in by.items()} for ph, by in tx.items()}
        for seed, tx in texts.items()
    }
    raw_game(engine, scripts[total], args.phases)  # warm both: map load, convoy cache
    env_game(env, total, texts[total])
    # side -> (wall, cpu) -> seconds per phase of each round
    times: dict[str, tuple[list[float], list[float]]] = {"env": ([], []), "raw": ([], [])}
    phases = {"env": 0, "raw": 0}
    gc.collect()
    for round_index in range(args.games):
        seeds = range(round_index * args.burst, (round_index + 1) * args.burst)
        for side in ("env", "raw"):  # ours, raw, ours, raw, ...
            if side == "env":
                runs = [env_game(env, seed, texts[seed]) for seed in seeds]
            else:
                runs = [raw_game(engine, fresh[seed], args.phases) for seed in seeds]
            count = sum(n for _, _, n in runs)
            phases[side] += count
            times[side][0].append(sum(w for w, _, _ in runs) / count)
            times[side][1].append(sum(c for _, c, _ in runs) / count)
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
