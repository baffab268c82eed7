"""Full decision-agent speed with the embedded model: free generation against constrained choice.

The backend-level benchmark (``benchmarks/llm_decisions.py``) times one bare prompt. This one
times what an episode pays: the whole :class:`~cosplay_agents.decision.SkillAgent` (state
summary, switching, BM25 retrieval over a small Tetris bank, the skill-selection call at a
switch, the action prompt, parsing and fallback) playing real games with the embedded
SmolLM2-135M-Instruct. Each game is played twice from the same seed in one run: (a) free
generation, reply parsed; (b) constrained choice (``constrained=True``: the local backend
scores every legal action's log-likelihood). It prints decisions per second, prompt tokens
per decision, calls per decision and the fallback rate of each, and the ratio constrained /
free.

    python benchmarks/decision_agent.py [--steps 6] [--games 2048,tetris] [--max-tokens 32]
"""

from __future__ import annotations

import argparse
import time

from agent_episode import time_episode
from skill_banks import tetris_bank

from cosplay_agents.decision import SkillAgent
from cosplay_agents.llm import make_backend

ENV_IDS = {"2048": "cosplay/2048-v0", "tetris": "cosplay/Tetris-v0", "candy": "cosplay/Candy-v0"}


def run(backend, game: str, steps: int, constrained: bool, max_tokens: int) -> dict[str, float]:
    """Play ``steps`` decisions of ``game``; return the per-decision figures."""
    bank = tetris_bank() if game == "tetris" else None
    agent = SkillAgent(
        backend, game, bank=bank, seed=0, constrained=constrained, max_tokens=max_tokens
    )
    episode = time_episode(agent, ENV_IDS[game], steps)
    n = episode.decisions
    return {
        "decisions": n,
        "per_s": episode.per_second,
        "prompt_tokens": episode.per_decision("prompt_tokens"),
        "calls": episode.per_decision("calls"),
        "fallback_rate": episode.usage["counts"]["fallbacks"] / n,
        "illegal": episode.result.illegal["player"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6, help="decisions per game and mode")
    parser.add_argument("--games", default="2048,tetris", help="comma-separated games")
    parser.add_argument("--max-tokens", type=int, default=32, help="free-generation budget")
    args = parser.parse_args()
    start = time.perf_counter()
    backend = make_backend("smollm2")
    print(f"embedded model loaded in {time.perf_counter() - start:.1f} s")
    header = f"{'game':8} {'mode':12} {'dec/s':>7} {'prompt tok':>10} {'calls':>6} {'fallback':>9}"
    print(header)
    try:
        for game in args.games.split(","):
            rows = {}
            for mode, constrained in (("free", False), ("constrained", True)):
                r = run(backend, game, args.steps, constrained, args.max_tokens)
                rows[mode] = r
                print(
                    f"{game:8} {mode:12} {r['per_s']:7.3f} {r['prompt_tokens']:10.0f} "
                    f"{r['calls']:6.2f} {r['fallback_rate']:9.0%}"
                )
                assert r["illegal"] == 0, "the agent played an illegal action"
            ratio = rows["constrained"]["per_s"] / rows["free"]["per_s"]
            print(f"{game:8} ratio constrained / free decisions per second: {ratio:.2f}x")
    finally:
        backend.close()


if __name__ == "__main__":
    main()
