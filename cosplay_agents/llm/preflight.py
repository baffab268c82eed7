"""Before a run's first episode: is the server there, does it serve the model, what does it honour.

Without this, ``--llm openai:M`` against a server that is down, or that serves another model,
starts the whole run and fails every episode one by one. :func:`apreflight` asks once:

1. ``GET /models`` (through the retry loop): the server is reachable and says what it serves;
2. the adapters the agent will name are among them (an error only where the agent requires
   them: ``use_adapters = true``; ``"auto"`` uses what is there);
3. one small constrained request (:data:`PROBE`, two choices): the model is served, and the
   backend learns whether the server honours its structured-output mode, so the first
   episode's requests are already right.

Any failure is one :class:`PreflightError` whose message says which server, what was asked
and what it answered.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from cosplay_agents.core.chat import BackendError, ModelNotFoundError
from cosplay_agents.llm.openai_backend import OpenAIBackend

__all__ = ["PROBE", "PROBE_CHOICES", "PreflightError", "PreflightReport", "apreflight"]

#: The probe's messages; its text starts with "cosplay preflight" so logs can tell it apart.
PROBE = [{"role": "user", "content": "cosplay preflight: is 2 more than 1? Answer yes or no."}]
PROBE_CHOICES = ["yes", "no"]


class PreflightError(BackendError):
    """The server cannot be used as configured; the message says why."""


@dataclass(frozen=True)
class PreflightReport:
    """What the preflight found.

    Attributes:
        backend: the backend's name (``openai:MODEL``).
        base_url: the server.
        served: the ids ``GET /models`` listed.
        adapters: the adapters asked about that the server serves.
        missing: the adapters asked about that it does not serve.
        constraint: how choices will be enforced (``json_schema``, ``guided_choice``) or
            ``parsed`` (the server ignores or refuses the constraint, or it is off).
    """

    backend: str
    base_url: str
    served: tuple[str, ...]
    adapters: tuple[str, ...] = ()
    missing: tuple[str, ...] = ()
    constraint: str = "parsed"

    def summary(self) -> str:
        """One line for the run's log."""
        parts = [f"{self.backend} at {self.base_url}: model served", f"choices {self.constraint}"]
        if self.adapters:
            parts.append(f"adapters {', '.join(self.adapters)}")
        if self.missing:
            parts.append(f"not served (base model asked instead): {', '.join(self.missing)}")
        return "; ".join(parts)


async def apreflight(
    backend: OpenAIBackend, *, adapters: Sequence[str] = (), require_adapters: bool = False
) -> PreflightReport:
    """Check ``backend``'s server (see the module docstring); raise :class:`PreflightError`."""
    where = f"{backend.name} at {backend.base_url}"
    try:
        served = tuple(await backend.alist_models())
    except BackendError as exc:
        raise PreflightError(f"{where}: cannot list the served models: {exc}") from exc
    have = tuple(a for a in adapters if a in served)
    missing = tuple(a for a in adapters if a not in served)
    if missing and require_adapters:
        raise PreflightError(
            f"{where}: adapter(s) {', '.join(missing)} not served (use_adapters = true needs "
            f"them); GET /models lists: {', '.join(served) or 'nothing'}"
        )
    try:
        result = await backend.achat(PROBE, choices=PROBE_CHOICES, max_tokens=16)
    except ModelNotFoundError as exc:
        listed = ", ".join(served) or "nothing"
        message = f"{where}: model {backend.model!r} is not served ({listed} is): {exc}"
        raise PreflightError(message) from exc
    except BackendError as exc:
        raise PreflightError(f"{where}: the probe request failed: {exc}") from exc
    return PreflightReport(
        backend.name, backend.base_url, served, have, missing, result.constraint or "parsed"
    )
