"""One episode as a unit of work: play it, turn it into a record and a trajectory, write both.

Playing (:func:`play_episode`) and writing (:func:`write_episode`) are separate so that every
executor makes records the same way: the local executor plays and writes in one process; the
Ray executor plays in a worker process, possibly on another machine, and hands the
:class:`EpisodeOutput` (the record and the encoded MCAP bytes) to the driver, which writes it
into the run folder. Either way the record comes out of the same function from the same
spec, so the executors agree bit for bit except on the timing fields
(:data:`TIMING_FIELDS`).

LLM policies report their token usage and latency through ``drain_usage()``; the record
carries it per seat (``usage``), never env infos or trajectories, since latencies are clock
readings. Opponents are agents with options too: the record names each one with its model
(``opponent_agents``) and totals their fallbacks (``opponent_fallbacks``), so a result is never
read without knowing whom it was measured against and whether that opponent really played or
mostly fell back to its deterministic default. Each record's ``llm`` says what every HTTP
backend did for the episode (calls, requests, retries, faults by kind, constraint verdicts,
fallbacks, model mismatches).
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.core.trajectory import Trajectory, encode_mcap, write_mcap_bytes
from cosplay_agents.harness.agents import make_agent
from cosplay_agents.harness.games import game_spec
from cosplay_agents.harness.run.episode import EpisodeResult, make_env, play_aec, play_gym
from cosplay_agents.harness.run.records import (
    RECORD_VERSION,
    record_path,
    trajectory_path,
    write_json_atomic,
)
from cosplay_agents.harness.secrets import public_options, redact_text
from cosplay_agents.harness.suite.load import EpisodeSpec
from cosplay_agents.llm.stats import close_ledger, open_ledger

__all__ = [
    "TIMING_FIELDS",
    "EpisodeOutput",
    "PlayedEpisode",
    "failed_record",
    "play",
    "play_episode",
    "run_episode",
    "without_timings",
    "write_episode",
]

#: Record keys that hold clock readings, at any depth (``wall_seconds`` of the episode, the
#: ``latency_s`` of each seat's and each adapter's LLM calls). Everything else in a record is a
#: function of the episode's spec.
TIMING_FIELDS = frozenset({"wall_seconds", "latency_s"})


@dataclass(frozen=True)
class EpisodeOutput:
    """What one played episode leaves: its record and, if kept, its trajectory's MCAP bytes."""

    record: dict[str, Any]
    mcap: bytes | None = None


@dataclass(frozen=True)
class PlayedEpisode:
    """An episode just played: its record and trajectory, the trajectory not yet encoded.

    Encoding is a separate step (:meth:`output`) so that an executor can start a slot's next
    episode first and encode when its event loop has a moment (the local executor does); the
    record is final either way.
    """

    record: dict[str, Any]
    trajectory: Trajectory | None = None

    def output(self) -> EpisodeOutput:
        """The record and the trajectory's MCAP bytes (:func:`encode_mcap`), ready to write.

        The encoding's time is added to the record's ``wall_seconds``, which so means play
        and encoding whoever encodes, as it did when both were one step.
        """
        if self.trajectory is None:
            return EpisodeOutput(self.record)
        started = time.perf_counter()
        mcap = encode_mcap(self.trajectory)
        record = dict(self.record)
        record["wall_seconds"] = round(record["wall_seconds"] + time.perf_counter() - started, 6)
        return EpisodeOutput(record, mcap)


def spec_header(spec: EpisodeSpec) -> dict[str, Any]:
    """The fields every record of ``spec`` starts with, whatever happens in the episode."""
    return {
        "version": RECORD_VERSION,
        "episode_id": spec.episode_id,
        "fingerprint": spec.fingerprint(),
        "suite": spec.suite,
        "agent": spec.agent,
        "agent_name": spec.agent_name,
        # refused at suite load; an agent built from Python code may still carry a key
        "agent_options": public_options(spec.agent_options),
        "game": spec.game,
        "seat": spec.seat,
        "seed": spec.seed,
        "policy_seed": spec.policy_seed,
        "opponents": {seat: o.name for seat, o in spec.opponents.items()},
        "opponent_agents": {seat: o.describe() for seat, o in spec.opponents.items()},
        "max_steps": spec.max_steps,
    }


def failed_record(spec: EpisodeSpec, exc: BaseException) -> dict[str, Any]:
    """The record of an episode that raised ``exc``: the header, the error and its traceback.

    The error and traceback are redacted: an exception message may quote a URL or a header,
    and keys never reach a record.
    """
    record = spec_header(spec)
    record.update(
        status="failed",
        error=redact_text(f"{type(exc).__name__}: {exc}"),
        traceback=redact_text("".join(traceback.format_exception(exc))[-4000:]),
    )
    return record


async def play_episode(spec: EpisodeSpec, trajectories: bool = True) -> EpisodeOutput:
    """Play one episode and return its record and encoded trajectory (nothing is written)."""
    return (await play(spec, trajectories)).output()


async def play(spec: EpisodeSpec, trajectories: bool = True) -> PlayedEpisode:
    """Play one episode and return its record and trajectory, unencoded (nothing is written).

    A policy or env that raises makes a ``failed`` record (see :func:`failed_record`); it
    never propagates, so one broken episode cannot stop a run. ``wall_seconds`` is the play
    so far; :meth:`PlayedEpisode.output` adds the encoding's.
    """
    game = game_spec(spec.game)
    started = time.perf_counter()
    result: EpisodeResult | None = None
    policies: dict[str, Any] = {}
    ledger, token = open_ledger()  # what the HTTP backends did for this episode
    try:
        seat_policy = make_agent(spec.agent_name, spec.game, spec.policy_seed, spec.agent_options)
        policies[spec.seat] = seat_policy
        for seat, opponent in spec.opponents.items():
            seed = derive_seed(spec.seed, seat)
            policies[seat] = make_agent(opponent.name, spec.game, seed, opponent.options)
        for seat, policy in policies.items():  # the seat under test: derive_seed == policy_seed
            policy.reset(seed=derive_seed(spec.seed, seat))
        env = make_env(game, spec.max_steps if game.kind == "gym" else None, spec.env_kwargs)
        try:
            if game.kind == "gym":
                result = await play_gym(env, seat_policy, spec.seed, spec.seat)
            else:
                result = await play_aec(env, policies, spec.seed, spec.max_steps)
        finally:
            env.close()
    except Exception as exc:  # a failing policy or env must not stop the run
        record = failed_record(spec, exc)
    else:
        record = spec_header(spec)
        seat_return = result.returns[spec.seat]
        final = result.final_info.get(spec.seat, {})
        record.update(
            status="ok",
            error=None,
            **{"return": seat_return},
            returns=result.returns,
            length=result.decisions[spec.seat],
            total_steps=len(result.steps),
            score=final.get("score"),
            rewards=result.rewards[spec.seat],
            terminated=result.terminated,
            truncated=result.truncated,
            illegal_actions=result.illegal.get(spec.seat, 0),
            outcome=game.outcome(final, seat_return),
        )
        if game.multiplayer:
            record["seat_outcomes"] = {
                s: game.outcome(result.final_info.get(s, {}), r) for s, r in result.returns.items()
            }
    finally:
        close_ledger(token)
    for seat, opponent in spec.opponents.items():
        record["opponent_agents"][seat] = opponent.describe(model_of(policies.get(seat)))
    usage = _drain_usage(policies)
    if usage:
        record["usage"] = usage
    fallbacks = _opponent_fallbacks(usage, spec.opponents)
    if fallbacks is not None:
        record["opponent_fallbacks"] = fallbacks
    llm = ledger.as_dict(_backend_fallbacks(policies, usage))
    if llm:  # per backend: calls, requests, retries, faults, constraint verdicts, fallbacks
        record["llm"] = llm
    trajectory = None
    if trajectories and result is not None:
        trajectory = _trajectory(spec, record, result)
        record["trajectory"] = trajectory_path(".", spec.episode_id).as_posix()
    record["wall_seconds"] = round(time.perf_counter() - started, 6)
    return PlayedEpisode(record, trajectory)


def write_episode(run_dir: str | Path, output: EpisodeOutput) -> dict[str, Any]:
    """Write the trajectory, then the record, each atomically; return the record.

    In that order, so a record's presence means the episode is complete on disk.
    """
    episode_id = str(output.record["episode_id"])
    if output.mcap is not None:
        write_mcap_bytes(trajectory_path(run_dir, episode_id), output.mcap)
    write_json_atomic(record_path(run_dir, episode_id), output.record)
    return output.record


async def run_episode(spec: EpisodeSpec, run_dir: str | Path, trajectories: bool = True) -> dict:
    """Play one episode, write its trajectory then its record, and return the record."""
    return write_episode(run_dir, await play_episode(spec, trajectories))


def without_timings(record: Any) -> Any:
    """``record`` without its clock readings (:data:`TIMING_FIELDS`, at any depth).

    What two runs of the same spec must agree on exactly, whichever executor ran them.
    """
    if isinstance(record, Mapping):
        return {k: without_timings(v) for k, v in record.items() if k not in TIMING_FIELDS}
    if isinstance(record, list):
        return [without_timings(v) for v in record]
    return record


def _trajectory(spec: EpisodeSpec, record: Mapping[str, Any], result: EpisodeResult) -> Trajectory:
    agents = {spec.seat: spec.agent, **{s: o.label for s, o in spec.opponents.items()}}
    meta = {k: record[k] for k in ("suite", "seat", "status", "return", "outcome")}
    # The state after each seat's last action (a step stores the state *before* its action),
    # so the skill bank also sees what the final action changed.
    meta["final_predicates"] = {
        seat: dict(info.get("predicates", {}))
        for seat, info in result.final_info.items()
        if isinstance(info, Mapping)
    }
    return Trajectory(spec.episode_id, spec.game, spec.seed, agents, result.steps, meta)


def _drain_usage(policies: Mapping[str, Any]) -> dict[str, Any]:
    """Each LLM seat's usage of the episode (calls, tokens, latency, counters), by seat."""
    usage = {}
    for seat, policy in policies.items():
        drain = getattr(policy, "drain_usage", None)
        if callable(drain):
            usage[seat] = drain()
    return usage


def _backend_fallbacks(policies: Mapping[str, Any], usage: Mapping[str, Any]) -> dict[str, int]:
    """Fallbacks of the episode summed per backend name (seats sharing a backend add up)."""
    out: dict[str, int] = {}
    for seat, policy in policies.items():
        name = model_of(policy)
        counts = usage.get(seat, {}).get("counts") if isinstance(usage.get(seat), Mapping) else None
        if name is not None and isinstance(counts, Mapping):
            out[name] = out.get(name, 0) + int(counts.get("fallbacks", 0))
    return out


def model_of(policy: Any) -> str | None:
    """What the policy's chat backend calls itself (``openai:MODEL``), if it has one."""
    name = getattr(getattr(policy, "backend", None), "name", None)
    return name if isinstance(name, str) and name else None


def _opponent_fallbacks(
    usage: Mapping[str, Any], opponents: Mapping[str, Any]
) -> dict[str, int] | None:
    """Fallbacks and decisions summed over the opponent seats that count them, or None.

    An LLM opponent whose replies never parse plays its deterministic fallback every turn;
    a win rate against it is a win rate against that fallback, and this says so.
    """
    counts = [
        usage[seat].get("counts") for seat in opponents if isinstance(usage.get(seat), Mapping)
    ]
    counts = [c for c in counts if isinstance(c, Mapping)]
    if not counts:
        return None
    return {
        "fallbacks": sum(int(c.get("fallbacks", 0)) for c in counts),
        "decisions": sum(int(c.get("decisions", 0)) for c in counts),
    }
