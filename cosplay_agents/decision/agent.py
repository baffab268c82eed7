"""The skill-augmented decision agent (COS-PLAY section 4.1) as a cosplay policy.

One :class:`SkillAgent` plays one seat of any of the six games. Per decision it:

1. summarises the state (:func:`~cosplay_agents.decision.state.summarize`) and takes the
   current intention (stated by the model in its previous reply, asked for separately, or
   derived from the predicates, by ``intention=``);
2. checks the switching rules (:class:`~cosplay_agents.decision.switching.SkillTracker`); on a
   switch it ranks the bank's skills (:class:`~cosplay_agents.decision.retrieval.Retriever`)
   and, with two or more candidates, lets the model pick with the skill-selection prompt;
3. asks for the action with the action prompt and parses the reply; an unusable reply becomes
   the deterministic fallback (the first legal action; for Diplomacy, hold for each unit not
   ordered), which is counted and recorded, never hidden.

Everything training needs is one typed, versioned
:class:`~cosplay_agents.core.records.DecisionRecord` per decision, kept for the episode in
:attr:`SkillAgent.records` and offered to the harness as :attr:`SkillAgent.last_extras` (its
JSON form, which the harness copies into ``Step.extras``): prompts, completions, the chosen
skill and why, the intention, the adapter of each call, the parse rule and whether the
fallback was used. Training reads it back with ``DecisionRecord.from_extras``. Token usage
and latency go to the agent's own :class:`~cosplay_agents.core.chat.UsageMeter`
(:meth:`SkillAgent.drain_usage`), never into env infos or step extras, since latencies are
clock readings. Each decision is written once, as a generator of chat requests that
:class:`~cosplay_agents.decision.driver.ChatDriven` serves blocking (``act``) or awaiting
(``aact``).
"""

from __future__ import annotations

import copy
from collections.abc import Generator, Mapping
from pathlib import Path
from typing import Any

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.chat import ChatBackend, ChatResult, UsageMeter
from cosplay_agents.core.records import CallRecord, DecisionRecord
from cosplay_agents.decision.actions import (
    ChatRequest,
    call_record,
    choose_action,
    served_adapters,
)
from cosplay_agents.decision.budget import PromptBudget
from cosplay_agents.decision.driver import ChatDriven, Decision
from cosplay_agents.decision.parsing import parse_choice, parse_intention
from cosplay_agents.decision.prompts import (
    intention_messages,
    skill_block,
    skill_messages,
)
from cosplay_agents.decision.retrieval import Candidate, RetrievalWeights, Retriever
from cosplay_agents.decision.state import (
    StateSummary,
    detect_game,
    rule_intention,
    summarize,
    tag_of,
)
from cosplay_agents.decision.switching import SkillTracker, SwitchConfig
from cosplay_agents.skills.bank import SkillBank
from cosplay_envs.catalog import resolve_game

__all__ = ["SKILL_MODES", "ChatRequest", "SkillAgent"]

#: ``"bank"``: use the bank (a path is re-read at every reset, so a co-evolving bank is seen);
#: ``"fixed"``: a frozen copy taken once; ``"none"``: no skills at all (the ablation).
SKILL_MODES = ("bank", "fixed", "none")

_INTENTION_MODES = ("reply", "rules", "llm")


class SkillAgent(ChatDriven):
    """The COS-PLAY decision agent: a policy over any chat backend.

    Args:
        backend: the chat backend (OpenAI-compatible server or local model).
        game: any name of the game table (``"2048"``, ``"Candy"``...); ``""`` detects it
            from the predicates.
        bank: a :class:`SkillBank`, a path to a bank file (``{game}`` in it is replaced by
            the game key), or None for no skills.
        skills: one of :data:`SKILL_MODES`.
        use_adapters: True passes the per-function adapter names to the backend (an adapter
            it does not serve is an error); False asks the base model for everything (the
            adapters-off ablation); ``"auto"`` passes only the adapters the backend serves
            (its ``adapters``, else its ``list_models()``), so an untrained model still runs.
        adapters: which adapter serves each function (this agent asks for ``retrieval`` and
            ``action``); default: the paper's one adapter per function.
        intention: ``"reply"`` (the model states it in the action reply; one call per step),
            ``"llm"`` (a separate base-model call, as in the paper), or ``"rules"``.
        constrained: send the action options as ``choices`` so the backend constrains the
            reply (structured output / log-likelihood scoring) instead of free generation.
        top_k: skills shown to the model at a switch.
        switch: switching thresholds.
        weights: retrieval weights.
        temperature: sampling temperature (0: greedy, reproducible).
        max_tokens: completion budget of each call.
        history: recent (action, reward) pairs shown in the prompt.
        max_view_chars: how much of the env's text view the prompt includes.
        max_prompt_tokens: the action prompt's token budget (default: the backend's
            ``max_prompt_tokens`` if it has one, else none). Over budget, the view and then
            the history shrink; the rules, state, skill block and legal actions never do
            (:mod:`cosplay_agents.decision.budget`); every shrink is counted.
        seed: base seed of sampling (per call: seed + decision index).
        name: the agent's name in records.
    """

    def __init__(
        self,
        backend: ChatBackend,
        game: str = "",
        *,
        bank: SkillBank | str | Path | None = None,
        skills: str = "bank",
        use_adapters: bool | str = "auto",
        adapters: AdapterMap = DEFAULT_ADAPTERS,
        intention: str = "reply",
        constrained: bool = False,
        top_k: int = 3,
        switch: SwitchConfig | None = None,
        weights: RetrievalWeights | None = None,
        temperature: float = 0.0,
        max_tokens: int = 64,
        history: int = 5,
        max_view_chars: int = 2000,
        max_prompt_tokens: int | None = None,
        seed: int | None = None,
        name: str = "cosplay",
    ) -> None:
        if skills not in SKILL_MODES:
            raise ValueError(f"skills must be one of {SKILL_MODES}, got {skills!r}")
        if use_adapters not in (True, False, "auto"):
            raise ValueError(f"use_adapters must be True, False or 'auto', got {use_adapters!r}")
        if intention not in _INTENTION_MODES:
            raise ValueError(f"intention must be one of {_INTENTION_MODES}, got {intention!r}")
        self.backend = backend
        self.game = resolve_game(game).key if game else ""
        self.skills_mode = skills
        self.use_adapters = use_adapters
        if not isinstance(adapters, AdapterMap):
            raise TypeError(f"adapters must be an AdapterMap, got {type(adapters).__name__}")
        self.adapters = adapters
        self.intention_mode = intention
        self.constrained = constrained
        self.top_k = top_k
        self.switch_config = switch or SwitchConfig()
        self.weights = weights or RetrievalWeights()
        self.temperature = temperature
        self.max_tokens = max_tokens
        self.history_len = history
        self.max_view_chars = max_view_chars
        self.budget = PromptBudget.for_backend(backend, max_prompt_tokens)
        self.name = name
        self._served: set[str] | None = None
        self._seed = seed
        self._bank_source = bank
        self._bank: SkillBank | None = None
        if skills == "fixed" and bank is not None:
            self._bank = copy.deepcopy(self._read_bank(bank))
        self.retriever: Retriever | None = None
        self.meter = UsageMeter()
        self.records: list[DecisionRecord] = []
        self.last_extras: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.tracker = SkillTracker(self.switch_config)
        self.reset(seed)

    # -- episode lifecycle ----------------------------------------------------------------

    def _read_bank(self, bank: SkillBank | str | Path) -> SkillBank:
        if isinstance(bank, SkillBank):
            return bank
        return SkillBank.load(str(bank).replace("{game}", self.game or "game"))

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: forget the state, the skill and the records; reload a bank path.

        Skill use counts (the exploration bonus) persist across episodes of one agent, since
        the bonus is about how much a skill has been tried, not within one game.
        """
        if seed is not None:
            self._seed = seed
        if self.skills_mode == "bank" and self._bank_source is not None:
            self._bank = self._read_bank(self._bank_source)
        skills = [] if self.skills_mode == "none" or self._bank is None else None
        active = skills if skills is not None else self._bank.active_skills()  # type: ignore[union-attr]
        uses = self.retriever.uses if self.retriever is not None else None
        self.retriever = Retriever(active, self.weights, self.top_k) if active else None
        if self.retriever is not None and uses is not None:
            self.retriever.uses.update(uses)
        self.tracker = SkillTracker(self.switch_config)
        self.records = []
        self.last_extras = {}
        self.counts = {
            "decisions": 0,
            "fallbacks": 0,
            "skill_fallbacks": 0,
            "intention_fallbacks": 0,
            "switches": 0,
            "units_defaulted": 0,
            "truncations": 0,
        }
        self._summary: StateSummary | None = None
        self._intention = ""
        self._history: list[tuple[str, float]] = []
        self._awaiting_outcome = False

    def observe(self, reward: float, terminated: bool, truncated: bool, info: Any) -> None:
        """Credit the last action: its reward, and the state it led to, go to the skill."""
        predicates = info.get("predicates", {}) if isinstance(info, Mapping) else {}
        self._credit(float(reward), predicates)
        if terminated or truncated:
            self.tracker.clear()

    def _credit(self, reward: float, predicates: Mapping[str, Any]) -> None:
        if not self._awaiting_outcome:
            return
        self._awaiting_outcome = False
        if self._history:
            action, _ = self._history[-1]
            self._history[-1] = (action, reward)
        self.tracker.record_step(reward, predicates)

    def drain_usage(self) -> dict[str, Any]:
        """Token usage and latency since the last drain, plus the episode's counters.

        For the harness to put into the episode record (not into infos or step extras).
        """
        usage = self.meter.drain()
        usage["counts"] = dict(self.counts)
        return usage

    # -- acting ---------------------------------------------------------------------------

    def _call(self, request: ChatRequest) -> dict[str, Any]:
        seed = None if self._seed is None else (self._seed + self.counts["decisions"]) % 2**31
        kwargs: dict[str, Any] = {
            "messages": request.messages,
            "adapter": request.adapter,
            "temperature": self.temperature,
            "max_tokens": self.max_tokens,
            "seed": seed,
        }
        if request.choices:
            kwargs["choices"] = request.choices
        kwargs.update(request.kwargs)
        return kwargs

    def _adapter(self, function: str) -> str | None:
        name = self.adapters.adapter_for(function)
        if not self.use_adapters or name is None:
            return None
        if self.use_adapters == "auto":
            if self._served is None:
                self._served = served_adapters(self.backend)
            return name if name in self._served else None
        return name

    def _decide(self, observation: Any, info: Mapping[str, Any]) -> Decision:
        predicates = dict(info.get("predicates") or {})
        self._credit(0.0, predicates)  # no observe() since the last action: credit nothing
        game = self.game or detect_game(predicates)
        text = observation.get("text", "") if isinstance(observation, Mapping) else observation
        view = str(text or "")
        score = info.get("score")
        score = score if isinstance(score, int | float) and not isinstance(score, bool) else None
        summary = summarize(game, predicates, self._summary, score=score)
        self._summary = summary
        calls: list[CallRecord] = []
        selection: dict[str, Any] = {}

        # 1. intention for this decision
        source = "reply" if self._intention else "rules"
        intention = self._intention or rule_intention(game, predicates)
        if self.intention_mode == "rules":
            intention, source = rule_intention(game, predicates), "rules"
        elif self.intention_mode == "llm":
            request = ChatRequest(
                "intention", intention_messages(game, summary=summary.text, view=view), None
            )
            result = yield request
            calls.append(call_record(request, result))
            stated = parse_intention(result.text)
            if stated is None:
                self.counts["intention_fallbacks"] += 1
                intention, source = rule_intention(game, predicates), "fallback"
            else:
                intention, source = stated, "llm"
        tag = tag_of(intention)

        # 2. switching and retrieval
        reason = None
        if self.retriever is not None:
            self.tracker.note_intention(tag)
            reason = self.tracker.switch_reason(predicates, tag)
            if reason is not None:
                yield from self._select_skill(
                    game, summary, intention, view, predicates, tag, reason, calls, selection
                )
        skill = self.tracker.skill
        progress = self.tracker.progress(predicates)
        skill_text = skill_block(skill, progress) if skill is not None else ""

        # 3. the action
        context = {
            "summary": summary.text,
            "intention": intention,
            "skill_text": skill_text,
            "history": self._history[-self.history_len :] if self.history_len else [],
            "view": view,
            "max_view_chars": self.max_view_chars,
        }
        choice = yield from choose_action(
            game,
            observation,
            info,
            context,
            calls,
            adapter=self._adapter("action"),
            constrained=self.constrained,
            counts=self.counts,
            budget=self.budget,
        )
        action, action_name = choice.action, choice.name
        fallback, result = choice.fallback, choice.result
        if self.intention_mode == "reply":
            stated = parse_intention(result.text) if result is not None else None
            if stated is not None:
                intention, source = stated, "reply"
            self._intention = intention
        self.counts["decisions"] += 1
        self.counts["fallbacks"] += fallback
        self.counts["truncations"] += choice.truncation.truncated
        self._history.append((action_name, 0.0))
        self._awaiting_outcome = True
        action_call = calls[-1] if calls and calls[-1].purpose == "action" else None
        record = DecisionRecord(
            agent=self.name,
            game=game,
            decision=len(self.records),
            summary=summary.text,
            intention=intention,
            intention_source=source,
            skill=skill.skill_id if skill is not None else "",
            skill_name=skill.name if skill is not None else "",
            skill_step=progress.get("steps", 0) if skill is not None else 0,
            skill_contract=list(self.tracker.contract),
            switch_reason=reason or "",
            prompt=action_call.messages if action_call is not None else [],
            completion=action_call.completion if action_call is not None else "",
            adapter=action_call.adapter if action_call is not None else None,
            parse=choice.parse,
            fallback=bool(fallback),
            action_text=action_name,
            options=list(choice.options),
            option_actions=list(choice.option_actions),
            truncation=choice.truncation.as_dict() if self.budget is not None else {},
            skills_mode=self.skills_mode,
            adapters_mode=str(self.use_adapters),
            calls=calls,
            **selection,
        )
        self.last_extras = record.as_dict()
        self.records.append(record)
        return action

    def _select_skill(
        self,
        game: str,
        summary: StateSummary,
        intention: str,
        view: str,
        predicates: dict[str, Any],
        tag: str,
        reason: str,
        calls: list[CallRecord],
        selection: dict[str, Any],
    ) -> Generator[ChatRequest, ChatResult, None]:
        """Rank the bank's skills, let the model pick, start the pick; note it in ``selection``."""
        assert self.retriever is not None
        query = f"{game} {intention} {summary.text} {view[:1500]}"
        candidates: list[Candidate] = self.retriever.rank(query, predicates)
        selection["candidates"] = [c.as_dict() for c in candidates]
        if not candidates:
            self.tracker.clear()
            return
        pick, method = 0, "only"
        if len(candidates) >= 2:
            names = [c.skill.name for c in candidates]
            messages = skill_messages(
                game, summary=summary.text, intention=intention, candidates=candidates
            )
            request = ChatRequest("skill_selection", messages, self._adapter("retrieval"))
            result = yield request
            calls.append(call_record(request, result))
            parsed = parse_choice(result.text, names, label="SKILL", prompt=messages)
            if parsed.ok:
                pick, method = int(parsed.index), parsed.method  # type: ignore[arg-type]
            else:
                self.counts["skill_fallbacks"] += 1
                method = "fallback"
        chosen = candidates[pick]
        previous = self.tracker.skill
        self.tracker.start(chosen.skill, predicates, tag)
        self.retriever.note_selected(chosen.skill.skill_id)
        switched = previous is None or previous.skill_id != chosen.skill.skill_id
        self.counts["switches"] += switched
        selection.update(
            switched=switched,
            skill_parse=method,
            retrieval_confidence=round(chosen.confidence, 6),
        )
