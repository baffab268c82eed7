"""Cold-start data for the skill-bank adapters: the deterministic pipeline, rendered as replies.

The skill-bank agent's LLM hooks (segment re-ranking, contract proposal, curator verdict) ask
an optional model to refine what the deterministic core already decided: the Viterbi label of a
segment, the consensus contract of a skill, the approval of a maintenance operation the
statistics proposed. Before GRPO, the ``segmentation``, ``contract`` and ``curator`` adapters
should start from that behaviour, not from a base model that cannot even answer in format.

:class:`BankTeacher` is a group sampler (:class:`~cosplay_agents.core.chat.GroupSampler`)
that plugs into those hooks exactly where the training sampler does. For every prompt a hook
sends, it answers with the deterministic decision written in the hook's own reply format
(:func:`teacher_reply`) and records the exact messages and the reply as an
:class:`~cosplay_agents.training.optim.sft.SFTExample` for the hook's adapter. Since each reply *is*
the core's decision, the bank evolves exactly as without any model, so the data describe the
deterministic pipeline on the teacher's trajectories.

The protocol writer (also adapter ``contract``) is not taught: the training loop does not
sample it (protocols stay the deterministic template), so there is no behaviour to start from.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from cosplay_agents.baselines import make_baseline
from cosplay_agents.core.adapters import BANK_FUNCTIONS, DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.chat import ChatResult, Usage, UsageMeter
from cosplay_agents.core.trajectory import Trajectory
from cosplay_agents.skills.bank import SkillBank
from cosplay_agents.skills.pipeline import SkillBankAgent
from cosplay_agents.training.optim.sft import SFTExample
from cosplay_agents.training.rollout.episodes import episode_trajectory, play_episodes

__all__ = ["BankTeacher", "bank_examples", "scripted_bank_examples", "teacher_reply"]


def _numbers(evidence: Mapping[str, Any]) -> list[tuple[str, float]]:
    return [
        (k, float(v))
        for k, v in evidence.items()
        if isinstance(v, int | float) and not isinstance(v, bool)
    ]


def teacher_reply(stage: str, context: Mapping[str, Any]) -> str:
    """The deterministic decision of a skill-bank hook, in the reply format the hook parses.

    * ``segmentation``: the Viterbi label (``context["default"]``), the exact option string
      :func:`~cosplay_agents.skills.llm_hooks.choose` accepts.
    * ``contract``: the consensus contract (``context["current"]``, signed literals) as the JSON
      ``{"add": [...], "delete": [...]}`` the summariser asks for (names without the sign).
    * ``curator``: ``approve`` (the core applies every operation it proposes) on the first line,
      which is all :func:`~cosplay_agents.skills.llm_hooks.choose` reads, then the evidence
      numbers it rests on, which the curator reward credits as evidence-based reasons.

    Raises:
        KeyError: an unknown stage, or a context missing the field the stage needs.
    """
    if stage == "segmentation":
        return str(context["default"])
    if stage == "contract":
        lits = [str(x) for x in context["current"]]
        add = sorted(x[1:] for x in lits if x.startswith("+"))
        delete = sorted(x[1:] for x in lits if x.startswith("-"))
        return json.dumps({"add": add, "delete": delete})
    if stage == "curator":
        cited = ", ".join(
            f"{k.replace('_', ' ')} {v:g}" for k, v in _numbers(context.get("evidence", {}))
        )
        return "approve" + (f"\nEvidence: {cited}." if cited else "")
    raise KeyError(f"no teacher reply for skill-bank stage {stage!r}")


class BankTeacher:
    """Group sampler answering every skill-bank hook with the deterministic decision.

    Attributes:
        examples: the recorded (adapter, messages, reply) examples, in call order.
        meter: call counter (the protocol's usage meter; no tokens are spent).
    """

    name = "bank-teacher"

    def __init__(self) -> None:
        self.examples: list[SFTExample] = []
        self.meter = UsageMeter()

    def sample_group(
        self,
        messages: Sequence[Mapping[str, str]],
        *,
        adapter: str | None,
        choices: Sequence[str] | None,
        context: Mapping[str, Any],
    ) -> ChatResult:
        """Record and return the teacher's reply (no texts, i.e. no answer, for unknown stages)."""
        stage = str(context.get("stage", adapter))
        if adapter is None or stage not in BANK_FUNCTIONS:
            return ChatResult([], Usage(calls=0), self.name, adapter)
        reply = teacher_reply(stage, context)
        msgs = tuple((str(m["role"]), str(m["content"])) for m in messages)
        self.examples.append(SFTExample(adapter, msgs[-1][1], reply, messages=msgs))
        self.meter.record(Usage(), adapter)
        return ChatResult([reply], Usage(), self.name, adapter)


def bank_examples(
    trajectories: Sequence[Trajectory],
    game: str = "",
    passes: int = 2,
    adapters: AdapterMap = DEFAULT_ADAPTERS,
) -> tuple[list[SFTExample], SkillBank]:
    """Run the skill-bank agent ``passes`` times over ``trajectories`` with the teacher.

    A fresh bank is used and returned beside the examples. The first update can only
    materialise skills (an empty bank has no labels to re-rank and no contracts to refine); a
    later pass decodes the same episodes against the bank it built (the agent first forgets
    their earlier evidence), which is where re-ranking and contract prompts come from, as in
    the loop's second iteration.

    Raises:
        ValueError: ``passes`` < 1.
    """
    if passes < 1:
        raise ValueError(f"at least one pass over the trajectories is needed, got {passes}")
    teacher = BankTeacher()
    agent = SkillBankAgent(
        SkillBank(game=game),
        reranker=teacher,
        summariser=teacher,
        curator=teacher,
        adapters=adapters,
    )
    for _ in range(passes):
        agent.update(list(trajectories))
    return teacher.examples, agent.bank


def scripted_bank_examples(
    game: str,
    trajectories: Sequence[Trajectory],
    episodes: int,
    max_steps: int | None,
    skip: int = 0,
    adapters: AdapterMap = DEFAULT_ADAPTERS,
    env_kwargs: Mapping[str, Any] | None = None,
) -> tuple[list[SFTExample], SkillBank, list[Trajectory]]:
    """Cold-start data of the skill-bank adapters: the deterministic pipeline on teacher play.

    ``trajectories`` (the decision teacher's episodes) are topped up with plain scripted
    episodes to ``episodes`` in all (a bank needs several episodes before it has skills to
    re-rank, contracts to refine and operations to curate) and decoded twice by
    :func:`bank_examples`. Returns the examples, the bank they built and the trajectories:
    the loop starts from that bank, so the bank stages have skills to re-rank, contracts to
    refine and mutations to curate (and so groups to train on) from the first iteration; the
    trajectories are its evidence. Extra episodes use the negative seeds after the ``skip``
    the decision teacher used (``-(1 + j) mod 2**31``), never a training seed.
    """
    extra = max(0, episodes - len(trajectories))
    seeds = [-(1 + skip + j) % (2**31) for j in range(extra)]
    played = play_episodes(
        game,
        lambda s, k: make_baseline("scripted", game, s),
        seeds,
        max_steps,
        env_kwargs=env_kwargs,
    )
    out = list(trajectories)
    out += [episode_trajectory(f"teacher-{ep.seed}", game, ep, "scripted") for ep in played]
    examples, bank = bank_examples(out, game, adapters=adapters)
    return examples, bank, out
