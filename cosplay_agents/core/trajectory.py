"""Episode trajectories and their MCAP files.

A :class:`Trajectory` is what one episode leaves behind: for every decision, the text the
acting seat saw, the action it chose, the reward, the env's symbolic predicates and the agent's
own fields (intention, skill, prompt, completion, adapter...). The harness writes one MCAP file
per episode; the skill-bank agent and ``cosplay replay`` read them back.

File layout (readable by any standard MCAP tool):

* one JSON-schema ``cosplay.Step`` and one channel per seat, topic ``/agent/<seat>``, message
  encoding ``json``;
* one message per step, ``log_time = publish_time = sequence = t`` (the step index, never a
  clock), so files are byte-for-byte reproducible and time-ordered iteration is step order;
* one metadata record ``cosplay.trajectory`` holding the episode id, game, seed, seat -> agent
  map and ``meta`` (each value JSON-encoded, because MCAP metadata maps strings to strings).

Writes are atomic (temporary file in the same folder, then ``os.replace``), so a killed run
never leaves a truncated trajectory under the final name.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from cosplay_agents.core.atomic import write_bytes_atomic
from cosplay_envs.core import json_safe

__all__ = [
    "METADATA_NAME",
    "STEP_SCHEMA",
    "Step",
    "Trajectory",
    "encode_mcap",
    "iter_trajectories",
    "read_mcap",
    "topic_for",
    "write_mcap",
    "write_mcap_bytes",
]

#: Name of the MCAP metadata record that carries the episode header.
METADATA_NAME = "cosplay.trajectory"

#: JSON schema of one step message; registered in every file so generic viewers can decode it.
STEP_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "cosplay.Step",
    "type": "object",
    "properties": {
        "t": {"type": "integer"},
        "agent": {"type": "string"},
        "text": {"type": "string"},
        "action": {"type": ["integer", "string"]},
        "action_name": {"type": "string"},
        "reward": {"type": "number"},
        "predicates": {"type": "object"},
        "terminated": {"type": "boolean"},
        "truncated": {"type": "boolean"},
        "extras": {"type": "object"},
    },
    "required": ["t", "agent", "text", "action", "action_name", "reward", "predicates"],
}

_TOPIC_PREFIX = "/agent/"


def topic_for(agent: str) -> str:
    """Return the MCAP topic of one seat's channel."""
    return f"{_TOPIC_PREFIX}{agent}"


_PLAIN = (bool, int, float, str, type(None))


def _flat_json(data: Mapping[str, Any]) -> dict[str, Any]:
    """``json_safe(dict(data))`` with a fast path for flat dicts of plain values.

    Predicates are flat ``str -> bool | int | str`` by contract; skipping the recursive
    conversion for them is most of the cost of writing a trajectory, which runs on the event
    loop once per finished episode.
    """
    if all(type(k) is str and type(v) in _PLAIN for k, v in data.items()):
        return dict(data)
    return json_safe(dict(data))


@dataclass(frozen=True)
class Step:
    """One decision of one seat.

    Attributes:
        t: global step index within the episode (0-based; in AEC games it counts every
            seat's decisions, so it is unique and ordered across channels).
        agent: the seat that acted (``"player"`` in single-player games, ``"player_3"``,
            ``"france"``...).
        text: exactly the text observation the seat saw before acting.
        action: the action passed to ``env.step`` (an id or a text action).
        action_name: a readable name for it (``"up"``, ``"A PAR - BUR"``).
        reward: the reward this seat received for the step.
        predicates: ``info["predicates"]`` before the action (the skill bank learns
            contracts over their changes).
        terminated: the episode ended in a terminal state after this step.
        truncated: the episode was cut (step cap) after this step.
        extras: the agent's own fields (intention, skill, prompt, completion, adapter...).
            Must be JSON-representable; tuples come back as lists.
    """

    t: int
    agent: str
    text: str
    action: int | str
    action_name: str
    reward: float
    predicates: dict[str, bool | int | str]
    terminated: bool = False
    truncated: bool = False
    extras: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """Return the step as a JSON-safe dict (the MCAP message body)."""
        return {
            "t": int(self.t),
            "agent": str(self.agent),
            "text": str(self.text),
            "action": json_safe(self.action),
            "action_name": str(self.action_name),
            "reward": float(self.reward),
            "predicates": _flat_json(self.predicates),
            "terminated": bool(self.terminated),
            "truncated": bool(self.truncated),
            "extras": _flat_json(self.extras),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Step:
        """Inverse of :meth:`to_json`."""
        return cls(
            t=int(data["t"]),
            agent=str(data["agent"]),
            text=str(data["text"]),
            action=data["action"],
            action_name=str(data["action_name"]),
            reward=float(data["reward"]),
            predicates=dict(data.get("predicates", {})),
            terminated=bool(data.get("terminated", False)),
            truncated=bool(data.get("truncated", False)),
            extras=dict(data.get("extras", {})),
        )


@dataclass(frozen=True)
class Trajectory:
    """A whole episode: header plus steps in order.

    Attributes:
        episode_id: deterministic id (the harness derives it from suite, agent, game, seat,
            seed), also the file stem.
        game: the game key (``"2048"``, ``"avalon"``...).
        seed: the env seed of the episode.
        agents: seat -> agent name, for every seat that played.
        steps: the decisions in order of ``t``.
        meta: free-form JSON-safe header fields (suite, outcome, returns...).
    """

    episode_id: str
    game: str
    seed: int
    agents: dict[str, str]
    steps: list[Step]
    meta: dict[str, Any] = field(default_factory=dict)


def encode_mcap(trajectory: Trajectory) -> bytes:
    """The MCAP file of ``trajectory``, as bytes (what :func:`write_mcap` writes).

    Separate from the write so that a worker process can encode an episode where it played
    and hand the bytes to whoever owns the run folder (the Ray executor does).

    Channels are registered in order of first appearance of each seat, then any seat listed in
    ``trajectory.agents`` that never acted, so every seat has a channel.
    """
    stream = io.BytesIO()
    writer = Writer(stream, compression=CompressionType.ZSTD)
    writer.start(profile="", library="cosplay")
    schema_id = writer.register_schema(
        name="cosplay.Step",
        encoding="jsonschema",
        data=json.dumps(STEP_SCHEMA, sort_keys=True).encode(),
    )
    seats = list(dict.fromkeys([s.agent for s in trajectory.steps]))
    seats += [seat for seat in trajectory.agents if seat not in seats]
    channels = {
        seat: writer.register_channel(
            topic=topic_for(seat),
            message_encoding="json",
            schema_id=schema_id,
            metadata={"agent_name": trajectory.agents.get(seat, "")},
        )
        for seat in seats
    }
    for step in trajectory.steps:
        writer.add_message(
            channel_id=channels[step.agent],
            log_time=int(step.t),
            publish_time=int(step.t),
            sequence=int(step.t),
            data=json.dumps(step.to_json(), separators=(",", ":")).encode(),
        )
    header = {
        "episode_id": json.dumps(trajectory.episode_id),
        "game": json.dumps(trajectory.game),
        "seed": json.dumps(int(trajectory.seed)),
        "agents": json.dumps(json_safe(trajectory.agents), sort_keys=True),
        "meta": json.dumps(json_safe(trajectory.meta), sort_keys=True),
    }
    writer.add_metadata(METADATA_NAME, header)
    writer.finish()
    return stream.getvalue()


def write_mcap_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write an encoded trajectory (:func:`encode_mcap`) to ``path`` atomically."""
    # No fsync, like the record written after it: a lost trajectory is simply rerun.
    return write_bytes_atomic(path, data, fsync=False)


def write_mcap(path: str | os.PathLike[str], trajectory: Trajectory) -> Path:
    """Write ``trajectory`` to ``path`` atomically and return the path."""
    return write_mcap_bytes(path, encode_mcap(trajectory))


def read_mcap(path: str | os.PathLike[str]) -> Trajectory:
    """Read a trajectory written by :func:`write_mcap`.

    Raises:
        ValueError: the file has no ``cosplay.trajectory`` metadata (not a cosplay file).
    """
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        header: dict[str, str] | None = None
        for record in reader.iter_metadata():
            if record.name == METADATA_NAME:
                header = dict(record.metadata)
        if header is None:
            raise ValueError(
                f"{path}: no {METADATA_NAME!r} metadata record; not a cosplay trajectory"
            )
        steps = [
            Step.from_json(json.loads(message.data))
            for _schema, channel, message in reader.iter_messages(log_time_order=True)
            if channel.topic.startswith(_TOPIC_PREFIX)
        ]
    steps.sort(key=lambda s: s.t)
    return Trajectory(
        episode_id=json.loads(header["episode_id"]),
        game=json.loads(header["game"]),
        seed=int(json.loads(header["seed"])),
        agents=dict(json.loads(header["agents"])),
        steps=steps,
        meta=dict(json.loads(header["meta"])),
    )


def iter_trajectories(run_dir: str | os.PathLike[str]) -> Iterator[Trajectory]:
    """Yield every trajectory under ``run_dir`` (recursively), in sorted path order.

    Lazy: one file is in memory at a time, so a skill-bank pass over a large run stays flat.
    Temporary files of interrupted writes (``.*.tmp``) are never matched.
    """
    for path in sorted(Path(run_dir).rglob("*.mcap")):
        yield read_mcap(path)
