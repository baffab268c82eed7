"""Scaling and overhead: episodes/s on local and Ray, LLM and harness decisions/s against C / L.

Four measurements: parts 1 to 3 in one run, part 4 in a run of its own (``--overhead``).

1. **Episodes/s** of the smoke suite's ``random`` and ``scripted`` agents (CPU-bound games)
   with the local executor (one process) and with Ray at 1 and 2 workers. Ideal for Ray at 2
   workers: 2x one worker (target >= 1.6x).
2. **Ray's per-episode overhead** on Diplomacy (the default suite's entry, 6 phases against
   scripted opponents; the smoke entry with ``--quick``; one episode in flight): how much
   longer an episode takes end to end under Ray than locally (:func:`measure_diplomacy`),
   as a share of a local episode (target <= 10%).
3. **Decisions/s of the LLM agent** (``cosplay`` on 2048, constrained choice) against the
   fake OpenAI-compatible server with a fixed injected latency L, at C episodes in flight,
   through both executors (Ray at 2 workers). Ideal: C / (L x calls per decision).
4. **The harness's own overhead** (``--overhead``): a policy that awaits a fixed latency L
   per decision (standing in for an LLM call; no server) plays cosplay/2048-v0 with C
   episodes in flight, through the real runner (records and MCAP trajectories written).
   Ideal: C / L decisions per second; the ratio shows what the harness, the env and the disk
   cost. Targets: >= 90% of ideal at C = 32 and at C = 128.

Parts 1 and 2 are read off the times at which records reached the driver in one run
(after its first record, so process and worker start-up, imports and first-use costs, paid
once per run rather than per episode, do not count; Ray's worker start is timed apart and
printed). Part 3 is the steady rate the server saw (the middle 80% of the run's requests,
see :func:`steady_rate`) over two rounds of C episodes (``--rounds``). The fake server runs
in its own process (``--serve``), so its CPU is not the driver's; what it used is printed
beside each row, because on a small machine it competes for the same cores. ``--quick``
checks the pipeline in seconds; its figures mean little.

Part 4 prints the whole run's ratio and the steady one (the middle 80% of the decisions, as
part 3 reads the server's requests). Everything but the wait runs on the one event loop, so
the ratio falls once C / L times the CPU a decision costs nears a whole core: the ``cpu/dec``
column (process CPU per decision, episode start and end included) and ``loop busy`` (CPU
seconds over wall seconds) say how near, and ``loop busy`` well below 100% with a low ratio
means the process was not given the core (a shared machine), not that the harness was slow.

    python benchmarks/scaling.py [--quick] [--executors local,ray] [--latency 0.05]
        [--concurrency 1 8 32 128 512] [--rounds 2] [--out scaling.json]
    python benchmarks/scaling.py --overhead [--latency 0.05] [--steps 20] [--rounds 2]
        [--concurrency 1 8 32 128]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

import numpy as np

from cosplay_agents.core.policy import legal_action_ids
from cosplay_agents.harness.agents import register_agent
from cosplay_agents.harness.run.progress import NullProgress
from cosplay_agents.harness.run.records import iter_records
from cosplay_agents.harness.run.runner import arun_suite, run_suite
from cosplay_agents.harness.suite.load import Suite, load_suite, parse_suite

#: What the fake model answers: action 1, and the intention the agent keeps (one call each).
SCRIPT = "ACTION: 1\nINTENTION: [EXECUTE] follow the plan"
#: Episodes per game (throughput), Diplomacy seeds, LLM steps per episode, rounds of C
#: episodes and C values.
FULL = {"episodes": 16, "diplomacy": 24, "diplomacy_suite": "default", "steps": 10,
        "rounds": 2, "concurrency": [1, 8, 32, 128, 512]}  # fmt: skip
#: Seconds each Ray run took to start its workers (reported, not counted in any rate).
WORKER_STARTS: list[float] = []
#: Seconds, to check the pipeline (the figures mean little at this size).
QUICK = {"episodes": 2, "diplomacy": 2, "diplomacy_suite": "smoke", "steps": 4, "rounds": 2,
         "concurrency": [1, 8], "games": ["2048", "candy"]}  # fmt: skip
#: ``--overhead``: the step cap per episode, episodes per slot and C values.
OVERHEAD = {"steps": 20, "rounds": 2, "concurrency": [1, 8, 32, 128]}


# ---------------------------------------------------------------------------- the fake server


def serve(latency_s: float) -> None:
    """``--serve``: run the fake server until stdin closes; each line in asks for its stats.

    Two things differ from the in-process test server: it counts the connections it
    accepted (a client that reconnects per request shows up there), and it notes when each
    chat request arrived, for :func:`steady_rate`.
    """
    from cosplay_agents.llm.fake_server import FakeChatServer

    class Server(FakeChatServer):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self.connections, self.arrivals, self.count_lock = 0, [], threading.Lock()
            super().__init__(*args, **kwargs)

        def _handler_class(self):  # noqa: ANN202 (the stdlib handler type)
            owner, base = self, super()._handler_class()

            class Handler(base):  # type: ignore[misc, valid-type]
                def setup(self) -> None:
                    super().setup()
                    with owner.count_lock:  # one thread per connection
                        owner.connections += 1

                def do_POST(self) -> None:  # noqa: N802
                    if self.path.endswith("/chat/completions"):
                        owner.arrivals.append(time.perf_counter())  # list.append is atomic
                    super().do_POST()

            return Handler

    with Server(SCRIPT, latency_s=latency_s) as server:
        print(server.base_url, flush=True)
        for _command in sys.stdin:
            server.reset_log()  # the log holds every prompt: keep it from growing
            arrivals, server.arrivals = server.arrivals, []
            # process_time, not os.times: clock ticks (10 ms) read a short run's CPU as 0
            print(json.dumps({"cpu_s": time.process_time(), "arrivals": arrivals,
                              "connections": server.connections}), flush=True)  # fmt: skip


def steady_rate(arrivals: list[float]) -> float:
    """Requests per second between the 10th and the 90th percentile of their arrivals.

    A run's first and last requests come while episodes start and finish (worker start,
    first connections, the last trajectories written), so the middle 80% is what the
    executor sustains; with two rounds of episodes it includes one episode boundary per slot.
    """
    times = sorted(arrivals)
    first, last = len(times) // 10, (9 * len(times)) // 10
    if last <= first or times[last] <= times[first]:
        raise RuntimeError(f"too few requests ({len(times)}) for a steady rate")
    return (last - first) / (times[last] - times[first])


class ServerProcess:
    """The fake server in a child process (see :func:`serve`); it starts while the caller works."""

    def __init__(self, latency_s: float) -> None:
        self._proc = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), "--serve", str(latency_s)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        self._url: str | None = None
        self._lock = threading.Lock()

    @property
    def url(self) -> str:
        """The server's base URL (waits for the process to be up)."""
        if self._url is None:
            line = self._proc.stdout.readline() if self._proc.stdout else ""
            if not line.startswith("http://"):
                raise RuntimeError("the fake server process did not start")
            self._url = line.strip()
        return self._url

    def stats(self) -> dict[str, Any]:
        """CPU seconds and connections so far, and chat request arrivals since the last call."""
        assert self._proc.stdin and self._proc.stdout
        with self._lock:
            self._proc.stdin.write("stats\n")
            self._proc.stdin.flush()
            return json.loads(self._proc.stdout.readline())

    def close(self) -> None:
        if self._proc.stdin:
            self._proc.stdin.close()
        self._proc.wait(timeout=30)


# ------------------------------------------------------------------------------- the runs


def executors(names: list[str], workers: tuple[int, ...] = (1, 2)) -> list[tuple[str, Any]]:
    """``(label, executor)`` for each name: ``local``, and Ray at each of ``workers``."""
    out: list[tuple[str, Any]] = []
    for name in names:
        if name == "local":
            out.append(("local", "local"))
        elif name == "ray":
            from cosplay_agents.harness.run.ray_executor import RayExecutor

            out += [(f"ray x{w}", RayExecutor(workers=w)) for w in workers]
        else:
            raise SystemExit(f"unknown executor {name!r}; accepted: local, ray")
    return out


def run(suite: Suite, executor: Any, progress: Any = None) -> list[dict[str, Any]]:
    """Run ``suite`` into a fresh folder and return its records (every one must be ``ok``).

    A Ray run's worker start (``RayExecutor.last_timings``) goes to :data:`WORKER_STARTS`;
    each worker builds its first env of each game during it.
    """
    with tempfile.TemporaryDirectory() as run_dir:
        summary = run_suite(suite, run_dir, executor=executor, notify=lambda line: None,
                            progress=progress)  # fmt: skip
        records = list(iter_records(run_dir))
    timings = getattr(executor, "last_timings", None)
    if timings:
        WORKER_STARTS.append(timings["workers_start_s"])
    if summary.failed:
        errors = sorted({str(r.get("error")) for r in records if r["status"] == "failed"})
        raise RuntimeError(f"{summary.failed} benchmark episode(s) failed: {errors[:3]}")
    return records


class Stamps(NullProgress):
    """A progress sink that notes when each episode's record reached the driver."""

    def __init__(self) -> None:
        self.finished: list[tuple[float, dict[str, Any]]] = []

    def advance(self, record: dict[str, Any]) -> None:
        self.finished.append((time.perf_counter(), record))


def measure_episodes(cfg: dict[str, Any], names: list[str]) -> list[dict[str, Any]]:
    """Episodes/s from the first record that reached the driver to the last, in one run.

    Start-up (this process's first-use costs, paid in a warm-up run; a Ray worker's, paid
    before its first episode) falls before the first record, so it does not count.
    """
    suite = load_suite("smoke").override(
        agents=["random", "scripted"], games=cfg.get("games"), episodes=cfg["episodes"]
    )
    run(suite.override(episodes=1), "local")  # warm-up: this process's first-use costs
    rows = []
    for label, executor in executors(names):
        stamps = Stamps()
        run(suite, executor, progress=stamps)
        seconds = stamps.finished[-1][0] - stamps.finished[0][0]
        count = len(stamps.finished) - 1
        rows.append({"executor": label, "episodes": count, "seconds": seconds,
                     "episodes_per_s": count / seconds})  # fmt: skip
    one = next((r["episodes_per_s"] for r in rows if r["executor"] == "ray x1"), None)
    for row in rows:
        if row["executor"] == "ray x2" and one:
            row["vs_one_worker"] = row["episodes_per_s"] / one
    return rows


def measure_diplomacy(cfg: dict[str, Any], names: list[str]) -> list[dict[str, Any]]:
    """Seconds per Diplomacy episode, one in flight, and what Ray adds to each.

    With one episode in flight, the time between two records reaching the driver is one
    episode's whole cost, end to end: play, MCAP encoding, the file writes and, under Ray,
    the dispatch, the transfers and the worker's own pace. Ray's overhead is its median
    gap less the local executor's, over the same episodes (medians over the run's episodes
    after the first, so neither start-up nor a busy spell on a shared machine counts).
    ``played`` (the median ``wall_seconds``: play and encoding where they ran) is beside it.
    """
    suite = load_suite(cfg["diplomacy_suite"]).override(
        agents=["random"], games=["diplomacy"], concurrency=1, episodes=cfg["diplomacy"]
    )
    rows = []
    for label, executor in executors(names, workers=(1,)):
        stamps = Stamps()
        run(suite, executor, progress=stamps)
        pairs = zip(stamps.finished, stamps.finished[1:], strict=False)
        gaps = [t1 - t0 for (t0, _), (t1, _) in pairs]
        rows.append({"executor": label, "episodes": len(gaps),
                     "seconds_per_episode": statistics.median(gaps),
                     "played_s": statistics.median(r["wall_seconds"]
                                                   for _, r in stamps.finished[1:])})  # fmt: skip
    local = next((r for r in rows if r["executor"] == "local"), None)
    for row in rows:
        if local and row is not local:
            row["overhead_s"] = row["seconds_per_episode"] - local["seconds_per_episode"]
            row["overhead_share"] = row["overhead_s"] / local["seconds_per_episode"]
    return rows


def llm_suite(url: str, concurrency: int, rounds: int, steps: int) -> Suite:
    options = {"llm": "openai:fake-model", "base_url": url, "constrained": True,
               "backend_options": {"max_concurrency": concurrency}}  # fmt: skip
    return parse_suite(
        {
            "name": f"scaling-c{concurrency}",
            "agents": [{"name": "cosplay", "options": options}],
            "concurrency": concurrency,
            "games": {"2048": {"episodes": rounds * concurrency, "max_steps": steps}},
        }
    )


def measure_llm(
    cfg: dict[str, Any], names: list[str], server: ServerProcess, latency: float
) -> list[dict[str, Any]]:
    """Each executor's steady decisions/s at each C: rounds (two) of C episodes, one run."""
    rows = []
    run(llm_suite(server.url, 1, 1, 2), "local")  # warm-up
    for c in cfg["concurrency"]:
        for label, executor in executors(names, workers=(2,)):
            before = server.stats()
            records = run(llm_suite(server.url, c, cfg["rounds"], cfg["steps"]), executor)
            after = server.stats()
            decisions = sum(r["length"] for r in records)
            calls = sum(r["usage"][r["seat"]]["calls"] for r in records)
            rate = steady_rate(after["arrivals"]) * decisions / calls
            ideal = c / (latency * calls / decisions)
            rows.append({"executor": label, "concurrency": c, "decisions": decisions,
                         "calls_per_decision": calls / decisions, "decisions_per_s": rate,
                         "ideal": ideal, "ratio": rate / ideal,
                         "server_cpu_s": after["cpu_s"] - before["cpu_s"],
                         "connections": after["connections"] - before["connections"]})  # fmt: skip
    return rows


# ------------------------------------------------------------- the harness overhead (--overhead)

#: When each decision's wait ended, in the overhead run being measured (for the steady rate).
DECISION_TIMES: list[float] = []


class LatencyPolicy:
    """Waits ``latency`` seconds (asynchronously), then plays a random legal move."""

    def __init__(self, seed: int | None = None, latency: float = 0.05) -> None:
        self.latency = latency
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, observation: Any, info: dict[str, Any]) -> int:
        # rng.integers, not rng.choice: this stands in for a remote call, so its own CPU
        # (choice costs ~20 us, a sizeable part of a decision here) should not be measured.
        legal = legal_action_ids(observation)
        return int(legal[int(self.rng.integers(len(legal)))])

    async def aact(self, observation: Any, info: dict[str, Any]) -> int:
        await asyncio.sleep(self.latency)
        DECISION_TIMES.append(time.perf_counter())
        return self.act(observation, info)


def measure_overhead(
    concurrency: int, latency: float, steps: int, rounds: int
) -> tuple[float, float, float, float, float]:
    """Return decisions/s (whole run), ideal decisions/s, CPU s per decision, CPU s / wall s,
    and the steady decisions/s (middle 80% of the decisions, :func:`steady_rate`)."""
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
        decisions = sum(r["length"] for r in iter_records(run_dir))
    # Episodes can end early (a full board); the ideal counts the same decisions at C / L.
    steady = steady_rate(DECISION_TIMES)
    return decisions / wall, concurrency / latency, cpu / decisions, cpu / wall, steady


def run_overhead(latency: float, steps: int, rounds: int, concurrency: list[int]) -> None:
    """``--overhead``: print one row per C of the latency policy's decisions/s against C / L."""
    register_agent("latency", lambda game, seed=None, **kw: LatencyPolicy(seed, **kw))
    # Warm-up: first-use costs (imports, env registration, codec setup) are paid once per
    # process, not per decision, so they are kept out of the measured runs.
    measure_overhead(1, 0.001, 2, 1)
    print(f"latency L = {latency * 1000:.0f} ms, {steps} steps/episode, 2048 env")
    header = f"{'C':>5} {'achieved/s':>12} {'ideal C/L':>10} {'ratio':>7}"
    print(f"{header} {'cpu/dec':>9} {'loop busy':>10} {'steady ratio':>13}")
    for c in concurrency:
        achieved, ideal, cpu, busy, steady = measure_overhead(c, latency, steps, rounds)
        print(f"{c:>5} {achieved:>12.1f} {ideal:>10.1f} {achieved / ideal:>7.1%} "
              f"{cpu * 1e3:>7.3f}ms {busy:>10.0%} {steady / ideal:>13.1%}")  # fmt: skip


# ------------------------------------------------------------------------------ the report


def report(results: dict[str, Any]) -> str:
    lines = [f"machine: {results['cpus']} CPUs, load average {results['load']} at start"]
    lines += [
        "",
        "episodes/s, smoke suite (random + scripted), first to last record of one run",
        f"{'executor':<10}{'episodes':>9}{'seconds':>9}{'episodes/s':>12}{'vs 1 worker':>13}",
    ]
    for r in results["episodes"]:
        vs = f"{r['vs_one_worker']:.2f}x" if "vs_one_worker" in r else ""
        lines.append(
            f"{r['executor']:<10}{r['episodes']:>9}{r['seconds']:>9.2f}"
            f"{r['episodes_per_s']:>12.2f}{vs:>13}"
        )
    lines += [
        "",
        f"Diplomacy ({results['diplomacy_suite']} suite's entry, random agent), "
        "one episode in flight",
        f"{'executor':<10}{'episodes':>9}{'s/episode':>11}{'played':>9}{'overhead':>10}"
        f"{'share':>8}",
    ]
    for r in results["diplomacy"]:
        over = f"{r['overhead_s'] * 1e3:.1f}ms" if "overhead_s" in r else ""
        share = f"{r['overhead_share']:.1%}" if "overhead_share" in r else ""
        lines.append(
            f"{r['executor']:<10}{r['episodes']:>9}{r['seconds_per_episode']:>11.3f}"
            f"{r['played_s']:>9.3f}{over:>10}{share:>8}"
        )
    if results["worker_starts"]:
        starts = results["worker_starts"]
        lines.append(f"Ray worker start per run (not counted above): {min(starts):.2f}-"
                     f"{max(starts):.2f} s over {len(starts)} runs")  # fmt: skip
    lat = results["latency"]
    lines += [
        "",
        f"LLM agent on 2048 vs fake server, L = {lat * 1e3:.0f} ms, ideal C/(L*calls)",
        f"{'executor':<10}{'C':>5}{'decisions':>10}{'calls/dec':>10}{'dec/s':>9}"
        f"{'ideal':>9}{'ratio':>8}{'server cpu':>11}{'conns':>7}",
    ]
    for r in results["llm"]:
        lines.append(f"{r['executor']:<10}{r['concurrency']:>5}{r['decisions']:>10}"
                     f"{r['calls_per_decision']:>10.2f}{r['decisions_per_s']:>9.1f}"
                     f"{r['ideal']:>9.1f}{r['ratio']:>8.1%}{r['server_cpu_s']:>10.2f}s"
                     f"{r['connections']:>7}")  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="seconds: three games, C in 1, 8")
    parser.add_argument(
        "--overhead", action="store_true", help="measure the harness overhead instead (part 4)"
    )
    parser.add_argument("--executors", default="local,ray", help="comma list of local, ray")
    parser.add_argument(
        "--latency", type=float, default=0.05, help="seconds per reply (fake server or policy)"
    )
    parser.add_argument("--concurrency", type=int, nargs="+", help="C values (LLM, overhead)")
    parser.add_argument("--steps", type=int, help="decisions per LLM / overhead episode")
    parser.add_argument("--rounds", type=int, help="episodes per slot (LLM, overhead; 2)")
    parser.add_argument("--out", help="write the results as JSON here")
    parser.add_argument("--serve", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.serve is not None:
        serve(args.serve)
        return
    cfg = dict(OVERHEAD if args.overhead else QUICK if args.quick else FULL)
    cfg["concurrency"] = args.concurrency or cfg["concurrency"]
    cfg["steps"] = args.steps or cfg["steps"]
    cfg["rounds"] = args.rounds or cfg["rounds"]
    if args.overhead:
        if args.quick or args.out:
            parser.error("--overhead is a run of its own: --quick and --out are for parts 1-3")
        run_overhead(args.latency, cfg["steps"], cfg["rounds"], cfg["concurrency"])
        return
    names = [n.strip() for n in args.executors.split(",") if n.strip()]
    ray = None
    if "ray" in names:
        from cosplay_agents.harness.run.ray_executor import import_ray

        ray = import_ray()  # one local cluster for every Ray run (its start is not measured)
        ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    server = ServerProcess(args.latency)  # starts while the episode runs are measured
    try:
        results = {"cpus": os.cpu_count(), "load": " ".join(f"{x:.2f}" for x in os.getloadavg()),
                   "latency": args.latency, "quick": args.quick,
                   "diplomacy_suite": cfg["diplomacy_suite"],
                   "episodes": measure_episodes(cfg, names),
                   "diplomacy": measure_diplomacy(cfg, names),
                   "llm": measure_llm(cfg, names, server, args.latency),
                   "worker_starts": WORKER_STARTS}  # fmt: skip
    finally:
        server.close()
        if ray is not None:
            ray.shutdown()
    print(report(results))
    if args.out:
        with open(args.out, "w", encoding="utf-8") as stream:
            json.dump(results, stream, indent=1)


if __name__ == "__main__":
    main()
