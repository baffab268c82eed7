"""Harness overhead: decisions per second against the ideal C / L, in one run.

A policy that awaits a fixed latency L per decision (standing in for an LLM call) plays
cosplay/2048-v0 with C episodes in flight, through the real runner (records and MCAP
trajectories written). Ideal throughput is C / L decisions per second; the ratio shows what
the harness, the env and the disk cost. Targets: >= 90% of ideal at C = 32 and at C = 128.

Everything but the wait runs on the one event loop, so the ratio falls once C / L times the
CPU a decision costs nears a whole core: the ``cpu/dec`` column (process CPU per decision,
episode start and end included) and ``loop busy`` (CPU seconds over wall seconds) say how
near, and ``loop busy`` well below 100% with a low ratio means the process was not given the
core (a shared machine), not that the harness was slow.

    python benchmarks/harness_overhead.py [--latency 0.05] [--steps 20]
"""

from __future__ import annotations

import argparse
import asyncio
import tempfile
import time

import numpy as np
from scaling import steady_rate

from cosplay_agents.core.policy import legal_action_ids
from cosplay_agents.harness.agents import register_agent
from cosplay_agents.harness.run.runner import arun_suite
from cosplay_agents.harness.suite.load import parse_suite

#: When each decision's wait ended, in the run being measured (for the steady rate).
DECISION_TIMES: list[float] = []


class LatencyPolicy:
    """Waits ``latency`` seconds (asynchronously), then plays a random legal move."""

    def __init__(self, seed: int | None = None, latency: float = 0.05) -> None:
        self.latency = latency
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, observation, info):
        # rng.integers, not rng.choice: this stands in for a remote call, so its own CPU
        # (choice costs ~20 us, a sizeable part of a decision here) should not be measured.
        legal = legal_action_ids(observation)
        return int(legal[int(self.rng.integers(len(legal)))])

    async def aact(self, observation, info):
        await asyncio.sleep(self.latency)
        DECISION_TIMES.append(time.perf_counter())
        return self.act(observation, info)


def measure(
    concurrency: int, latency: float, steps: int, rounds: int
) -> tuple[float, float, float, float, float]:
    """Return decisions/s (whole run), ideal decisions/s, CPU s per decision, CPU s / wall s,
    and the steady decisions/s (middle 80% of the decisions, as ``scaling.py`` measures)."""
    DECISION_TIMES.clear()
    episodes = concurrency * rounds
    suite = parse_suite(
        {
            "name": f"overhead-c{concurrency}",
            "agents": [{"name": "latency", "options": {"latency": latency}}],
            "concurrency": concurrency,
            "games": {"2048": {"episodes": episodes, "max_steps": steps}},
        }
    )
    with tempfile.TemporaryDirectory() as run_dir:
        start, cpu_start = time.perf_counter(), time.process_time()
        summary = asyncio.run(arun_suite(suite, run_dir))
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        assert summary.failed == 0, "benchmark episodes failed"
        from cosplay_agents.harness.run.records import iter_records

        decisions = sum(r["length"] for r in iter_records(run_dir))
    # Episodes can end early (a full board); the ideal counts the same decisions at C / L.
    steady = steady_rate(DECISION_TIMES)
    return decisions / wall, concurrency / latency, cpu / decisions, cpu / wall, steady


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--latency", type=float, default=0.05, help="seconds per decision")
    parser.add_argument("--steps", type=int, default=20, help="step cap per episode")
    parser.add_argument("--rounds", type=int, default=2, help="episodes per slot")
    parser.add_argument("--concurrency", type=int, nargs="+", default=[1, 8, 32, 128])
    args = parser.parse_args()
    register_agent("latency", lambda game, seed=None, **kw: LatencyPolicy(seed, **kw))
    # Warm-up: first-use costs (imports, env registration, codec setup) are paid once per
    # process, not per decision, so they are kept out of the measured runs.
    measure(1, 0.001, 2, 1)
    print(f"latency L = {args.latency * 1000:.0f} ms, {args.steps} steps/episode, 2048 env")
    header = f"{'C':>5} {'achieved/s':>12} {'ideal C/L':>10} {'ratio':>7}"
    print(f"{header} {'cpu/dec':>9} {'loop busy':>10} {'steady ratio':>13}")
    for c in args.concurrency:
        achieved, ideal, cpu, busy, steady = measure(c, args.latency, args.steps, args.rounds)
        print(f"{c:>5} {achieved:>12.1f} {ideal:>10.1f} {achieved / ideal:>7.1%} "
              f"{cpu * 1e3:>7.3f}ms {busy:>10.0%} {steady / ideal:>13.1%}")  # fmt: skip


if __name__ == "__main__":
    main()
