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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.core.chat import ChatBackend, ChatResult, UsageMeter
from cosplay_agents.core.records import CallRecord, DecisionRecord
from cosplay_agents.decision.actions import (
    ActionChoice,
    ChatRequest,
    call_record,
    choose_action,
    served_adapters,
)
from cosplay_agents.decision.budget import PromptBudget
from cosplay_agents.decision.driver import ChatDriven, Decision
from cosplay_agents.decision.options import option_prompt
from cosplay_agents.decision.parsing import parse_choice, parse_intention
from cosplay_agents.decision.prompts import (
    DEFAULT_VIEW_CHARS,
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
from cosplay_agents.llm.options import READOUTS
from cosplay_agents.skills.bank import SkillBank
from cosplay_envs.catalog import resolve_game

__all__ = ["DECIDE_MODES", "SKILL_MODES", "ChatRequest", "SkillAgent"]

#: ``"bank"``: use the bank (a path is re-read at every reset, so a co-evolving bank is seen);
#: ``"fixed"``: a frozen copy taken once; ``"none"``: no skills at all (the ablation).
SKILL_MODES = ("bank", "fixed", "none")

_INTENTION_MODES = ("reply", "rules", "llm")

#: ``"reply"``: the action is read from a generated reply (any backend); ``"option"``: it is
#: the model's pick among lettered options, one next-token distribution
#: (:mod:`cosplay_agents.decision.options`; a backend with ``choose_option``, i.e. local).
DECIDE_MODES = ("reply", "option")

#: How much of the env's text view (its first characters) joins the skill-retrieval query.
#: The views open with the state (Tetris's board, piece and stack stats: 643 characters; 2048's
#: board: under 200) and end with one line per legal action (Tetris: 34 placements, 2213
#: characters in all), so the cut keeps the whole state while a long action list, whose
#: repeated action names are BM25 terms, cannot outweigh the game, intention and summary.
_QUERY_VIEW_CHARS = 1500


def _view_of(observation: Any) -> str:
    """The env's text view: an observation's ``text`` field, or a text observation itself."""
    text = observation.get("text", "") if isinstance(observation, Mapping) else observation
    return str(text or "")


@dataclass
class _Turn:
    """One decision's inputs, and the calls and skill selection its steps add as they run."""

    game: str
    observation: Any
    info: Mapping[str, Any]
    predicates: dict[str, Any]
    view: str
    summary: StateSummary
    calls: list[CallRecord] = field(default_factory=list)
    selection: dict[str, Any] = field(default_factory=dict)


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
            ``"llm"`` (a separate base-model call, as in the paper), or ``"rules"``. Default:
            ``"reply"``, and ``"rules"`` with ``decide="option"`` (an option has no reply).
        decide: one of :data:`DECIDE_MODES`: the action from a generated reply, or from the
            model's distribution over lettered options (the Discrete games only).
        readout: with ``decide="option"``, where each option's score is read
            (:data:`~cosplay_agents.llm.options.READOUTS`: its letter after the list, or the
            end of its own line).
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
        intention: str | None = None,
        decide: str = "reply",
        readout: str = "letter",
        constrained: bool = False,
        top_k: int = 3,
        switch: SwitchConfig | None = None,
        weights: RetrievalWeights | None = None,
        temperature: float = 0.0,
        max_tokens: int = 64,
        history: int = 5,
        max_view_chars: int = DEFAULT_VIEW_CHARS,
        max_prompt_tokens: int | None = None,
        seed: int | None = None,
        name: str = "cosplay",
    ) -> None:
        if skills not in SKILL_MODES:
            raise ValueError(f"skills must be one of {SKILL_MODES}, got {skills!r}")
        if use_adapters not in (True, False, "auto"):
            raise ValueError(f"use_adapters must be True, False or 'auto', got {use_adapters!r}")
        if decide not in DECIDE_MODES:
            raise ValueError(f"decide must be one of {DECIDE_MODES}, got {decide!r}")
        if readout not in READOUTS:
            raise ValueError(f"readout must be one of {list(READOUTS)}, got {readout!r}")
        if intention is None:
            intention = "rules" if decide == "option" else "reply"
        if intention not in _INTENTION_MODES:
            raise ValueError(f"intention must be one of {_INTENTION_MODES}, got {intention!r}")
        if decide == "option" and intention == "reply":
            raise ValueError(
                "decide='option' has no reply to state an intention in: use 'rules' or 'llm'"
            )
        self.backend = backend
        self.game = resolve_game(game).key if game else ""
        self.skills_mode = skills
        self.use_adapters = use_adapters
        if not isinstance(adapters, AdapterMap):
            raise TypeError(f"adapters must be an AdapterMap, got {type(adapters).__name__}")
        self.adapters = adapters
        self.intention_mode = intention
        self.decide = decide
        self.readout = readout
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
        # Orders each decision's options (decide="option"): its own seeded stream.
        self._option_rng = np.random.default_rng(self._seed)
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
        """One decision, as the module docstring's steps, then its record."""
        turn = self._begin_turn(observation, info)
        intention, source = yield from self._intention_for(turn)
        reason = yield from self._switch_if_due(turn, intention)
        choice = yield from self._ask_action(turn, intention)
        intention, source = self._adopt_stated_intention(choice, intention, source)
        self._remember_action(choice)
        record = self._record(turn, choice, intention, source, reason)
        self.last_extras = record.as_dict()
        self.records.append(record)
        return choice.action

    def _begin_turn(self, observation: Any, info: Mapping[str, Any]) -> _Turn:
        """Read the state for this decision; an unobserved last action is credited nothing."""
        predicates = dict(info.get("predicates") or {})
        self._credit(0.0, predicates)  # no observe() since the last action: credit nothing
        game = self.game or detect_game(predicates)
        score = info.get("score")
        score = score if isinstance(score, int | float) and not isinstance(score, bool) else None
        self._summary = summarize(game, predicates, self._summary, score=score)
        return _Turn(game, observation, info, predicates, _view_of(observation), self._summary)

    def _intention_for(self, turn: _Turn) -> Generator[ChatRequest, ChatResult, tuple[str, str]]:
        """The intention for this decision, and where it came from (``intention_source``)."""
        if self.intention_mode == "rules":
            return rule_intention(turn.game, turn.predicates), "rules"
        if self.intention_mode == "llm":
            return (yield from self._ask_intention(turn))
        if self._intention:
            return self._intention, "reply"  # stated in the previous action reply
        return rule_intention(turn.game, turn.predicates), "rules"

    def _ask_intention(self, turn: _Turn) -> Generator[ChatRequest, ChatResult, tuple[str, str]]:
        """The paper's separate base-model call for the intention; the rules if unreadable."""
        messages = intention_messages(turn.game, summary=turn.summary.text, view=turn.view)
        request = ChatRequest("intention", messages, None)
        result = yield request
        turn.calls.append(call_record(request, result))
        stated = parse_intention(result.text)
        if stated is None:
            self.counts["intention_fallbacks"] += 1
            return rule_intention(turn.game, turn.predicates), "fallback"
        return stated, "llm"

    def _switch_if_due(
        self, turn: _Turn, intention: str
    ) -> Generator[ChatRequest, ChatResult, str | None]:
        """Check the switching rules; on a switch, select a skill. Returns why it switched."""
        tag = tag_of(intention)
        if self.retriever is None:
            return None
        self.tracker.note_intention(tag)
        reason = self.tracker.switch_reason(turn.predicates, tag)
        if reason is not None:
            yield from self._select_skill(turn, intention, tag, reason)
        return reason

    def _ask_action(
        self, turn: _Turn, intention: str
    ) -> Generator[ChatRequest, ChatResult, ActionChoice]:
        """Ask for the action with the action prompt and parse the reply (or fall back)."""
        skill = self.tracker.skill
        progress = self.tracker.progress(turn.predicates)
        if self.decide == "option":
            skill_text = skill_block(skill, progress) if skill is not None else ""
            return (yield from self._ask_option(turn, intention, skill_text))
        context = {
            "summary": turn.summary.text,
            "intention": intention,
            "skill_text": skill_block(skill, progress) if skill is not None else "",
            "history": self._history[-self.history_len :] if self.history_len else [],
            "view": turn.view,
            "max_view_chars": self.max_view_chars,
        }
        return (
            yield from choose_action(
                turn.game,
                turn.observation,
                turn.info,
                context,
                turn.calls,
                adapter=self._adapter("action"),
                constrained=self.constrained,
                counts=self.counts,
                budget=self.budget,
            )
        )

    def _ask_option(
        self, turn: _Turn, intention: str, skill_text: str
    ) -> Generator[ChatRequest, ChatResult, ActionChoice]:
        """The action as the model's pick among the shuffled, merged options."""
        messages, options = option_prompt(
            turn.game,
            turn.observation,
            turn.info,
            self._option_rng,
            summary=turn.summary.text,
            intention=intention,
            skill_text=skill_text,
        )
        request = ChatRequest(
            "action", messages, self._adapter("action"), options=len(options), readout=self.readout
        )
        result = yield request
        turn.calls.append(call_record(request, result))
        k = options.labels.index(result.text)
        return ActionChoice(
            options.actions[k], options.names[k], "option", 0, result,
            list(options.names), list(options.actions),
        )  # fmt: skip

    def _adopt_stated_intention(
        self, choice: ActionChoice, intention: str, source: str
    ) -> tuple[str, str]:
        """In ``"reply"`` mode, the intention the action reply states (kept for the next turn)."""
        if self.intention_mode != "reply":
            return intention, source
        stated = parse_intention(choice.result.text) if choice.result is not None else None
        if stated is not None:
            intention, source = stated, "reply"
        self._intention = intention
        return intention, source

    def _remember_action(self, choice: ActionChoice) -> None:
        """Count the decision and put its action in the history, awaiting its reward."""
        self.counts["decisions"] += 1
        self.counts["fallbacks"] += choice.fallback
        self.counts["truncations"] += choice.truncation.truncated
        self._history.append((choice.name, 0.0))
        self._awaiting_outcome = True

    def _record(
        self,
        turn: _Turn,
        choice: ActionChoice,
        intention: str,
        source: str,
        reason: str | None,
    ) -> DecisionRecord:
        """The decision's training record: the action call, the skill and why, the parse."""
        skill = self.tracker.skill
        action_call = turn.calls[-1] if turn.calls and turn.calls[-1].purpose == "action" else None
        return DecisionRecord(
            agent=self.name,
            game=turn.game,
            decision=len(self.records),
            summary=turn.summary.text,
            intention=intention,
            intention_source=source,
            skill=skill.skill_id if skill is not None else "",
            skill_name=skill.name if skill is not None else "",
            skill_step=self.tracker.steps if skill is not None else 0,
            skill_contract=list(self.tracker.contract),
            switch_reason=reason or "",
            prompt=action_call.messages if action_call is not None else [],
            completion=action_call.completion if action_call is not None else "",
            adapter=action_call.adapter if action_call is not None else None,
            parse=choice.parse,
            fallback=bool(choice.fallback),
            action_text=choice.name,
            options=list(choice.options),
            option_actions=list(choice.option_actions),
            truncation=choice.truncation.as_dict() if self.budget is not None else {},
            skills_mode=self.skills_mode,
            adapters_mode=str(self.use_adapters),
            calls=turn.calls,
            **turn.selection,
        )

    def _select_skill(
        self, turn: _Turn, intention: str, tag: str, reason: str
    ) -> Generator[ChatRequest, ChatResult, None]:
        """Rank the bank's skills, let the model pick, start the pick; note it in the turn."""
        assert self.retriever is not None
        summary, selection = turn.summary, turn.selection
        query = f"{turn.game} {intention} {summary.text} {turn.view[:_QUERY_VIEW_CHARS]}"
        candidates: list[Candidate] = self.retriever.rank(query, turn.predicates)
        selection["candidates"] = [c.as_dict() for c in candidates]
        if not candidates:
            self.tracker.clear()
            return
        pick, method = 0, "only"
        if len(candidates) >= 2:
            names = [c.skill.name for c in candidates]
            messages = skill_messages(
                turn.game, summary=summary.text, intention=intention, candidates=candidates
            )
            request = ChatRequest("skill_selection", messages, self._adapter("retrieval"))
            result = yield request
            turn.calls.append(call_record(request, result))
            parsed = parse_choice(result.text, names, label="SKILL", prompt=messages)
            if parsed.ok:
                pick, method = int(parsed.index), parsed.method  # type: ignore[arg-type]
            else:
                self.counts["skill_fallbacks"] += 1
                method = "fallback"
        chosen = candidates[pick]
        previous = self.tracker.skill
        self.tracker.start(chosen.skill, turn.predicates, tag)
        self.retriever.note_selected(chosen.skill.skill_id)
        switched = previous is None or previous.skill_id != chosen.skill.skill_id
        self.counts["switches"] += switched
        selection.update(
            switched=switched,
            skill_parse=method,
            retrieval_confidence=round(chosen.confidence, 6),
        )
