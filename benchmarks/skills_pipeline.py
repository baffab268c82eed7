"""Speed of the skill-bank agent against bank size.

Times, in one run, (a) decoding one 200-step trajectory (boundary proposal + segmentation)
and (b) one full bank update over 8 such trajectories (all four stages), for banks of 10, 100
and 1000 skills. The banks are synthetic: each skill has a 2-3 literal contract over a
vocabulary that grows with the bank (as a real bank's predicates do), 8 instances, and the
trajectories exercise a few dozen of those skills. Prints milliseconds and the ratio to the
10-skill bank; target: <= 20 ms per trajectory at 100 skills, near-linear growth.

Usage: python benchmarks/skills_pipeline.py [--repeats N]
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np

from cosplay_agents.core.trajectory import Step, Trajectory
from cosplay_agents.skills import EffectContract, Instance, Skill, SkillBank, SkillBankAgent
from cosplay_agents.skills.effects import sequences


def make_bank(n_skills: int, rng: np.random.Generator) -> tuple[SkillBank, list[list[str]]]:
    keys = [f"k{i}" for i in range(max(12, n_skills // 2))]
    bank = SkillBank(game="bench", updates=1)
    specs = []
    for _ in range(n_skills):
        chosen = rng.choice(len(keys), size=int(rng.integers(2, 4)), replace=False)
        ks = [keys[i] for i in chosen]
        add = tuple(sorted(f"{k}:up" for k in ks))
        insts = [Instance(f"old{j}", 0, 10, 0.0, add, (), (), {"a": 10}, "", 1) for j in range(8)]
        sid = bank.new_skill_id()
        bank.skills[sid] = Skill(
            sid,
            sid,
            "bench",
            contract=EffectContract(add, (), 8, 1.0),
            instances=insts,
            last_used=1,
        )
        specs.append(ks)
    return bank, specs


def make_trajectory(specs: list[list[str]], seed: int, length: int = 200) -> Trajectory:
    rng = np.random.default_rng(seed)
    used = rng.choice(len(specs), size=min(30, len(specs)), replace=False)
    state: dict[str, bool | int | str] = {k: 0 for i in used for k in specs[i]}
    state["tick"] = False
    steps = []
    t = 0
    while t < length:
        ks = specs[int(rng.choice(used))]
        dur = int(rng.integers(5, 13))
        for i in range(dur):
            if t >= length:
                break
            steps.append(Step(t, "player", "", 0, "a", 0.0, dict(state)))
            state["tick"] = not state["tick"]
            if i == dur - 1:
                for k in ks:
                    state[k] = int(state[k]) + 1
            t += 1
    return Trajectory(f"bench-{seed}", "bench", seed, {"player": "bench"}, steps)


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rows = []
    for n in (10, 100, 1000):
        rng = np.random.default_rng(n)
        bank, specs = make_bank(n, rng)
        trajs = [make_trajectory(specs, seed) for seed in range(8)]
        seqs = sequences(trajs)
        agent = SkillBankAgent(bank)

        def decode_all(agent=agent, seqs=seqs) -> None:
            for seq in seqs:
                agent.decode(seq)

        per_traj = best_of(decode_all, args.repeats) / len(seqs)

        def one_update(bank=bank, trajs=trajs) -> None:
            SkillBankAgent(copy.deepcopy(bank)).update(trajs)

        copy_time = best_of(lambda bank=bank: copy.deepcopy(bank), args.repeats)
        per_update = best_of(one_update, args.repeats) - copy_time
        rows.append((n, per_traj * 1e3, per_update * 1e3))
    base_t, base_u = rows[0][1], rows[0][2]
    print("| bank size | ms / 200-step trajectory | x vs 10 | ms / update (8 traj.) | x vs 10 |")
    print("|---|---|---|---|---|")
    for n, t_ms, u_ms in rows:
        print(f"| {n} | {t_ms:.2f} | {t_ms / base_t:.2f} | {u_ms:.1f} | {u_ms / base_u:.2f} |")


if __name__ == "__main__":
    main()
