"""When the decision agent drops its active skill and retrieves a new one.

A skill is kept while it is working; it is dropped (and a reason recorded, so training can
credit the choice) when any of these holds, checked in this order:

1. ``"none"``: there is no active skill;
2. ``"success"``: after at least ``success_min_steps`` steps, the skill's success is reached:
   every checkable success criterion holds, or the whole effect contract is satisfied;
3. ``"abort"``: a checkable abort criterion holds;
4. ``"duration"``: the skill ran ``max(expected_duration + duration_slack, min_duration)``
   steps;
5. ``"no_progress"``: ``no_progress_steps`` steps in a row with no positive reward and no new
   contract literal satisfied;
6. ``"intention"``: a sharp intention change, i.e. the tag differs from the tag the skill was
   chosen under for ``intention_change_steps`` decisions in a row, or at once when the new tag
   is one of ``urgent_tags``.

All thresholds are keyword fields of :class:`SwitchConfig`; the defaults are the reference
code's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from cosplay_agents.decision.conditions import (
    Predicates,
    SkillContext,
    contract_progress,
    evaluate,
)
from cosplay_agents.skills.bank import Skill

__all__ = ["SWITCH_REASONS", "SkillTracker", "SwitchConfig"]

#: Every reason :meth:`SkillTracker.switch_reason` can give, in check order.
SWITCH_REASONS = ("none", "success", "abort", "duration", "no_progress", "intention")


@dataclass(frozen=True)
class SwitchConfig:
    """Thresholds of the switching rules (see the module docstring)."""

    duration_slack: int = 3
    min_duration: int = 5
    default_duration: int = 10
    no_progress_steps: int = 4
    success_min_steps: int = 2
    intention_change_steps: int = 2
    urgent_tags: tuple[str, ...] = ("SURVIVE", "DEFEND")

    def __post_init__(self) -> None:
        for name in ("min_duration", "default_duration", "no_progress_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("duration_slack", "success_min_steps", "intention_change_steps"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")


@dataclass
class SkillTracker:
    """The active skill and how it is going.

    Call :meth:`start` when a skill is chosen, :meth:`record_step` after each of its actions
    (reward, then the new predicates), and :meth:`switch_reason` before each decision.
    """

    config: SwitchConfig = field(default_factory=SwitchConfig)
    skill: Skill | None = None
    start_predicates: dict[str, bool | int | str] = field(default_factory=dict)
    start_tag: str = ""
    steps: int = 0
    total_reward: float = 0.0
    stale_steps: int = 0
    off_tag_steps: int = 0
    satisfied: tuple[str, ...] = ()

    @property
    def contract(self) -> tuple[str, ...]:
        """The active skill's signed contract literals (``+x`` / ``-x``), sorted."""
        if self.skill is None:
            return ()
        return tuple(sorted(self.skill.contract.literals()))

    @property
    def limit(self) -> int:
        """Steps after which the duration rule fires."""
        if self.skill is None:
            return self.config.default_duration
        expected = self.skill.protocol.expected_duration or self.config.default_duration
        return max(expected + self.config.duration_slack, self.config.min_duration)

    def start(self, skill: Skill, predicates: Predicates, tag: str) -> None:
        """Make ``skill`` active from the state ``predicates`` under intention ``tag``."""
        self.skill = skill
        self.start_predicates = dict(predicates)
        self.start_tag = tag
        self.steps = 0
        self.total_reward = 0.0
        self.stale_steps = 0
        self.off_tag_steps = 0
        self.satisfied = ()

    def clear(self) -> None:
        """Drop the active skill (e.g. at the end of an episode)."""
        self.skill = None
        self.start_predicates = {}
        self.start_tag = ""
        self.steps = 0
        self.total_reward = 0.0
        self.stale_steps = 0
        self.off_tag_steps = 0
        self.satisfied = ()

    def context(self) -> SkillContext:
        """What the skill's conditions may refer to."""
        return SkillContext(self.start_predicates, self.steps, self.contract)

    def record_step(self, reward: float, predicates: Predicates) -> None:
        """Account one action of the active skill: its reward and the state it led to."""
        if self.skill is None:
            return
        self.steps += 1
        self.total_reward += reward
        done, _ = contract_progress(self.contract, self.start_predicates, predicates)
        progressed = reward > 0 or bool(set(done) - set(self.satisfied))
        self.satisfied = tuple(sorted(set(self.satisfied) | set(done)))
        self.stale_steps = 0 if progressed else self.stale_steps + 1

    def note_intention(self, tag: str) -> None:
        """Account the intention tag stated for the coming decision."""
        if self.skill is None or not tag:
            return
        self.off_tag_steps = self.off_tag_steps + 1 if tag != self.start_tag else 0

    def success(self, predicates: Predicates) -> bool:
        """Whether the skill reached its goal (checkable criteria, else the whole contract)."""
        if self.skill is None:
            return False
        ctx = self.context()
        checks = [evaluate(c, predicates, ctx) for c in self.skill.protocol.success_criteria]
        known = [c for c in checks if c is not None]
        if known:
            return all(known)
        contract = self.contract
        if not contract:
            return False
        _, pending = contract_progress(contract, self.start_predicates, predicates)
        return not pending

    def aborted(self, predicates: Predicates) -> str | None:
        """The first abort criterion that holds now, or None."""
        if self.skill is None:
            return None
        ctx = self.context()
        for criterion in self.skill.protocol.abort_criteria:
            if evaluate(criterion, predicates, ctx) is True:
                return criterion
        return None

    def switch_reason(self, predicates: Predicates, tag: str = "") -> str | None:
        """Why the active skill should be dropped now, or None to keep it (see module doc)."""
        cfg = self.config
        if self.skill is None:
            return "none"
        if self.steps >= cfg.success_min_steps and self.success(predicates):
            return "success"
        if self.aborted(predicates) is not None:
            return "abort"
        if self.steps >= self.limit:
            return "duration"
        if self.stale_steps >= cfg.no_progress_steps:
            return "no_progress"
        if tag and tag != self.start_tag:
            if tag in cfg.urgent_tags or self.off_tag_steps >= cfg.intention_change_steps:
                return "intention"
        return None

    def progress(self, predicates: Predicates) -> dict[str, int | list[str]]:
        """Where the skill stands: steps, plan step, contract literals done and pending."""
        if self.skill is None:
            return {}
        plan = self.skill.protocol.plan
        expected = max(1, self.skill.protocol.expected_duration)
        plan_step = min(len(plan) - 1, self.steps * len(plan) // expected) if plan else 0
        done, pending = contract_progress(self.contract, self.start_predicates, predicates)
        return {
            "steps": self.steps,
            "limit": self.limit,
            "plan_step": plan_step,
            "done": list(done),
            "pending": list(pending),
        }
