"""Explorer on a large run: a synthetic 1,000-episode run folder, its site, and how fast the
index opens in headless Chromium (target: under 2 s).

The run is written directly (records and MCAP files with decision records and prompts of a
realistic size: 2048, Tetris and Candy Crush for four agents, Avalon seats), so the benchmark
measures the explorer, not the games. The index holds the tables and one row per episode;
episodes load lazily (one script file each), so opening the index should not grow with the
run's steps, only (mildly) with its episode count. Each open is a fresh browser context;
the time runs from navigation to the overview having drawn (``body[data-ready]``).

    python benchmarks/explorer_index.py [--episodes 1000] [--steps 30] [--opens 5] [--keep DIR]
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from cosplay_agents.core.records import CallRecord, DecisionRecord
from cosplay_agents.core.trajectory import Step, Trajectory, write_mcap
from cosplay_agents.explorer import build_site
from cosplay_agents.harness.run.records import record_path, trajectory_path, write_json_atomic

AGENTS = ("random", "scripted", "cosplay (model A)", "cosplay (model B)")
SINGLE = ("2048", "tetris", "candy")
SEATS = tuple(f"player_{i}" for i in range(5))
VIEW = "\n".join(
    f"row {r}: " + " ".join(f"{(r * 7 + c * 3) % 64:>4}" for c in range(8)) for r in range(12)
)


def _episode(run: Path, agent: str, game: str, seat: str, seed: int, steps: int) -> None:
    episode_id = (
        f"big--{agent.replace(' ', '_').replace('(', '').replace(')', '')}--{game}--{seat}--s{seed}"
    )
    llm = agent.startswith("cosplay")
    out, rewards = [], []
    for t in range(steps):
        reward = float((seed * 31 + t * 17) % 9)
        extras = {}
        if llm:
            prompt = [
                {"role": "system", "content": f"You are an expert player of {game}."},
                {
                    "role": "user",
                    "content": f"State: step {t}\n\nGame view:\n{VIEW}\n\nYour answer:",
                },
            ]
            call = CallRecord(
                "action", prompt, f"INTENTION: [MERGE] step {t}\nACTION: 1", None, "m"
            )
            record = DecisionRecord(
                agent,
                game,
                t,
                intention="[MERGE] keep going",
                prompt=prompt,
                completion=call.completion,
                fallback=t % 11 == 0,
                calls=[call],
            )
            extras = record.as_dict()
        out.append(Step(t, seat, VIEW, t % 4, f"a{t % 4}", reward, {"max_tile": t}, extras=extras))
        rewards.append(reward)
    write_mcap(
        trajectory_path(run, episode_id), Trajectory(episode_id, game, seed, {seat: agent}, out)
    )
    outcome = {"role": "merlin", "side": "good", "won": seed % 2 == 0} if game == "avalon" else {}
    usage = {
        seat: {
            "calls": steps,
            "counts": {"decisions": steps, "fallbacks": len(range(0, steps, 11))},
        }
    }
    write_json_atomic(
        record_path(run, episode_id),
        {
            "version": 1,
            "episode_id": episode_id,
            "fingerprint": "f",
            "agent": agent,
            "agent_name": agent.split(" ")[0],
            "game": game,
            "seat": seat,
            "seed": seed,
            "status": "ok",
            "return": sum(rewards),
            "score": sum(rewards),
            "length": steps,
            "rewards": rewards,
            "outcome": outcome,
            "suite": "big",
            "max_steps": steps,
            "usage": usage if llm else {},
        },
    )


def make_run(run: Path, episodes: int, steps: int) -> int:
    """Write exactly ``episodes`` episodes (every agent on every game, Avalon in every seat)."""
    specs: list[tuple[str, str, str, int]] = []
    seed = 0
    while len(specs) < episodes:
        for agent in AGENTS:
            specs += [(agent, game, "player", seed) for game in SINGLE]
            if seed % 2 == 0:
                specs += [(agent, "avalon", seat, seed // 2) for seat in SEATS]
        seed += 1
    for agent, game, seat, seed in specs[:episodes]:
        _episode(run, agent, game, seat, seed, steps)
    return min(len(specs), episodes)


def open_times(site: Path, opens: int, route: str, view: str) -> list[float]:
    """Seconds from navigation to ``view`` having drawn, one fresh context per open."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        sys.exit("explorer_index: no system chromium (apt-get install chromium)")
    times = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        for _ in range(opens):
            context = browser.new_context()
            page = context.new_page()
            start = time.perf_counter()
            page.goto(f"{site.as_uri()}/index.html#{route}")
            page.wait_for_function(f"document.body.dataset.ready === {view!r}", timeout=60_000)
            times.append(time.perf_counter() - start)
            context.close()
        browser.close()
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=30, help="steps per episode")
    parser.add_argument("--opens", type=int, default=5)
    parser.add_argument("--keep", type=Path, help="keep the run and site here")
    args = parser.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="explorer-index-"))
    try:
        start = time.perf_counter()
        n = make_run(root / "run", args.episodes, args.steps)
        made = time.perf_counter() - start
        start = time.perf_counter()
        result = build_site(root / "run", root / "site", frames=False)
        built = time.perf_counter() - start
        index_kib = (root / "site" / "data" / "index.js").stat().st_size / 1024
        site_mib = sum(p.stat().st_size for p in (root / "site").rglob("*") if p.is_file()) / 2**20
        print(f"run: {n} episodes x {args.steps} steps written in {made:.1f} s")
        print(
            f"site: built in {built:.1f} s, {result.episodes} episode files, "
            f"index.js {index_kib:.0f} KiB, site {site_mib:.0f} MiB"
        )
        overview = open_times(root / "site", args.opens, "/", "overview")
        listing = open_times(root / "site", args.opens, "/episodes", "episodes")
        episode = open_times(root / "site", args.opens, "/episode/r0-0", "episode")
        for name, times in (
            ("index (overview)", overview),
            ("episode list", listing),
            ("one episode", episode),
        ):
            print(
                f"open {name}: median {statistics.median(times):.2f} s, "
                f"max {max(times):.2f} s over {len(times)} fresh opens"
            )
        ok = statistics.median(overview) < 2.0
        print("PASS: the index opens in under 2 s" if ok else "FAIL: the index took 2 s or more")
        return 0 if ok else 1
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
