"""The small hand-written skill banks the decision-agent benchmark and tests retrieve from.

Defined here, beside the measurement, so a benchmark's figures move only when its bank does;
the decision tests import the same bank (``from benchmarks.skill_banks import ...``) rather
than keep a copy. No sibling imports, so it loads both as ``benchmarks.skill_banks`` (tests)
and as ``skill_banks`` (a script run as ``python benchmarks/X.py``).
"""

from __future__ import annotations

from cosplay_agents.skills.bank import EffectContract, Skill, SkillBank, SkillProtocol


def skill(
    skill_id: str,
    name: str,
    summary: str,
    *,
    pre: tuple[str, ...] = (),
    add: tuple[str, ...] = (),
    delete: tuple[str, ...] = (),
    success: tuple[str, ...] = (),
    abort: tuple[str, ...] = (),
    duration: int = 4,
    pass_rate: float = 0.5,
    plan: tuple[str, ...] = ("Play the obvious move", "Keep going"),
) -> Skill:
    """One skill with the given protocol and contract (category ``"test"``, version 1).

    The category stays ``"test"``: retrieval indexes it, so changing it would move the
    benchmark's figures and the retrieval tests' rankings.
    """
    protocol = SkillProtocol(summary, pre, plan, success, abort, duration, "template")
    return Skill(skill_id, name, "test", 1, protocol, EffectContract(add, delete, 5, pass_rate))


def tetris_bank() -> SkillBank:
    """Three Tetris skills with distinct texts and contracts, for retrieval to rank."""
    skills = [
        skill(
            "S0001",
            "clear_lines",
            "Complete rows and clear lines to lower the stack.",
            pre=("can_clear_line",),
            add=("lines:up",),
            delete=("can_clear_line",),
            plan=("Drop the piece into the gap that completes a row", "Repeat"),
        ),
        skill(
            "S0002",
            "dig_holes",
            "Uncover buried holes under the stack.",
            pre=("has_holes",),
            delete=("has_holes",),
            plan=("Clear the rows above the holes",),
        ),
        skill(
            "S0003",
            "build_flat",
            "Stack pieces flat and keep a well open for a tetris.",
            pre=("surface=flat", "not has_holes"),
            add=("tetris_ready",),
            plan=("Place pieces low and flat", "Leave the rightmost column empty"),
        ),
    ]
    return SkillBank(game="tetris", skills={s.skill_id: s for s in skills}, next_id=4)
