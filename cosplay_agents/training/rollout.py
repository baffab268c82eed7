"""The training-side policies: an adapter-sampling LM policy and a teacher recorder.

Both are ordinary harness policies (``reset`` / ``act`` / ``last_extras``), so rollouts go
through the harness's one episode loop and land in ordinary trajectories. They share one
prompt/reply format, which is what cold-start SFT teaches and GRPO then trains on:

* prompt: the game's text observation, a numbered list of the legal actions and (when a bank
  is given) the bank's best-supported skills; rendered with the tokenizer's chat template;
* reply: ``ACTION: <n>`` (free reasoning before it is allowed; only the last ``ACTION:``
  counts).

This is the minimal decision interface the co-evolution loop needs while the skill-augmented
decision agent (``cosplay_agents.decision``) is not there: the loop needs from any policy only
``last_extras`` with ``prompt_ids``, ``completion_ids``, ``logprobs``, ``adapter`` and
``version`` (to train on) and optionally ``skill`` (a bank skill id, for contract shaping).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cosplay_agents.policy import Policy, legal_action_ids

__all__ = ["ACTION_RE", "LMPolicy", "TeacherRecorder", "parse_action", "render_prompt"]

ACTION_RE = re.compile(r"ACTION:\s*(\d+)")

SYSTEM = (
    "You play a game. Read the state, then answer with the number of one legal action "
    "in the form 'ACTION: <n>'."
)


def render_prompt(
    text: str, valid_actions: Sequence[str], skills: Sequence[str] = (), limit: int = 1500
) -> list[dict[str, str]]:
    """Chat messages for one decision (state text is cut to ``limit`` characters)."""
    lines = [text[-limit:].rstrip(), "", "Legal actions:"]
    lines += [f"{i}. {name}" for i, name in enumerate(valid_actions)]
    if skills:
        lines += ["", "Skills that worked before:"] + [f"- {s}" for s in skills]
    return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": "\n".join(lines)}]


def parse_action(reply: str, n_legal: int) -> int | None:
    """Index into the legal list named by the reply's last ``ACTION: n``, if valid."""
    found = ACTION_RE.findall(reply)
    if not found:
        return None
    k = int(found[-1])
    return k if 0 <= k < n_legal else None


def _legal(observation: Any, info: Mapping[str, Any]) -> tuple[list[int], list[str]]:
    ids = [int(i) for i in legal_action_ids(observation)]
    names = list(info.get("valid_actions", ()))
    if len(names) != len(ids):
        names = [str(i) for i in ids]
    return ids, names


def _skill_lines(bank: Any, k: int = 3) -> list[str]:
    if bank is None:
        return []
    ranked = sorted(
        bank.active_skills(),
        key=lambda s: (-len(s.instances) * s.contract.pass_rate, s.skill_id),
    )
    return [f"{s.skill_id}: {s.protocol.summary or s.name}" for s in ranked[:k]]


class LMPolicy:
    """Samples each decision from the base model with one adapter (the GRPO sampler).

    Args:
        trainer: the :class:`~cosplay_agents.training.grpo.GRPOTrainer` whose model and
            random stream sample the completions (so they are reproducible and carry the
            sampling log-probabilities).
        adapter: adapter to act with (``action_taking``), or ``None`` for the base model.
        bank: optional skill bank shown in the prompt.
        group: group key stamped on the samples (the rollout's seed).
    """

    def __init__(
        self, trainer: Any, adapter: str | None = "action_taking", bank: Any = None, group: str = ""
    ) -> None:
        self.trainer = trainer
        self.adapter = adapter
        self.bank = bank
        self.group = group
        self.last_extras: dict[str, Any] = {}
        self.samples: list[Any] = []
        self.parse_failures = 0

    def reset(self, seed: int | None = None) -> None:
        """Start an episode (the randomness is the trainer's stream, not ``seed``)."""
        self.last_extras = {}
        self.samples = []
        self.parse_failures = 0

    def act(self, observation: Any, info: Mapping[str, Any]) -> int:
        """Sample a reply and parse it; an unparsable reply plays a random legal action."""
        ids, names = _legal(observation, info)
        text = observation.get("text", "") if isinstance(observation, Mapping) else str(observation)
        messages = render_prompt(str(text), names, _skill_lines(self.bank))
        tok = self.trainer.model.tokenizer
        prompt_ids = tok.apply_chat_template(messages, add_generation_prompt=True, tokenize=True)
        if isinstance(prompt_ids, Mapping):
            prompt_ids = prompt_ids["input_ids"]
        adapter = self.adapter or self.trainer.model.names[0]
        if self.adapter is None:
            with self.trainer.model.reference():
                sample = self.trainer.sample(adapter, list(prompt_ids), n=1, group=self.group)[0]
        else:
            sample = self.trainer.sample(adapter, list(prompt_ids), n=1, group=self.group)[0]
        reply = tok.decode(sample.completion_ids, skip_special_tokens=True)
        k = parse_action(reply, len(ids))
        if k is None:
            self.parse_failures += 1
        self.samples.append(sample)
        self.last_extras = {
            "prompt": messages[-1]["content"],
            "completion": reply,
            "adapter": self.adapter or "base",
            "version": sample.version,
            "parsed": k is not None,
        }
        if k is None:  # unparsable: a random legal action from the trainer's stream explores
            k = int(self.trainer.rng.integers(len(ids)))
        return ids[k]


class TeacherRecorder:
    """Wraps any policy so each decision is recorded in the agent's prompt/reply format.

    The trajectories it leaves (``extras["prompt"]`` / ``extras["completion"]``) are the
    cold-start SFT data: the scripted baselines (or any stronger policy) as a teacher.
    """

    def __init__(self, policy: Policy, bank: Any = None) -> None:
        self.policy = policy
        self.bank = bank
        self.last_extras: dict[str, Any] = {}

    def reset(self, seed: int | None = None) -> None:
        """Reset the wrapped policy."""
        self.policy.reset(seed=seed)
        self.last_extras = {}

    def act(self, observation: Any, info: Mapping[str, Any]) -> Any:
        """Ask the teacher, then write its choice as the reply the agent should give."""
        action = self.policy.act(observation, info)
        ids, names = _legal(observation, info)
        text = observation.get("text", "") if isinstance(observation, Mapping) else str(observation)
        messages = render_prompt(str(text), names, _skill_lines(self.bank))
        chosen = int(np.asarray(action))
        k = ids.index(chosen) if chosen in ids else 0
        self.last_extras = {
            "prompt": messages[-1]["content"],
            "completion": f"ACTION: {k}",
            "adapter": "teacher",
        }
        return action
