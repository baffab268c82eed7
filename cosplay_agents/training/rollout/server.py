"""Rollouts served by an OpenAI-compatible server (vLLM ``--enable-lora``) during training.

With ``CoevolveConfig.rollout_server`` set, the calls that *play* go to a serving engine that
serves the adapters by name, while the trainer keeps the weights and the optimiser:

* **What is served.** The decision agent's calls in training episodes, validation and the
  final evaluation, and the skill-bank replies that are not trained on (the protocol
  writer's, and the curator's past the per-stage bound). They go through
  :class:`~cosplay_agents.training.rollout.served_chat.ServedChatBackend`, an ordinary chat backend
  over :class:`~cosplay_agents.llm.openai_backend.OpenAIBackend`.
* **What stays local.** GRPO's group samples (the action adapter's state groups, the retrieval
  adapter's selection groups and the bank stages' groups) are drawn by the trainer's own
  :meth:`~cosplay_agents.training.optim.grpo.GRPOTrainer.sample`, because the update's PPO ratio
  needs the log-probability of each sampled token under the distribution it was drawn from.
  A server's log-probabilities come from other kernels (and, in vLLM, from the raw logits
  unless ``--logprobs-mode`` says otherwise), and recomputing them locally would make the
  first epoch's ratio exactly 1, which the trainer is built to avoid.
* **Pushing.** After each update :meth:`RolloutServer.push` saves every adapter whose
  version moved (PEFT format: ``adapter_config.json`` + ``adapter_model.safetensors``) to
  ``ADAPTER_DIR/NAME-vVERSION``, then calls ``POST /v1/unload_lora_adapter`` for the version
  the server had and ``POST /v1/load_lora_adapter`` for the new one. vLLM serves those routes
  only when started with ``VLLM_ALLOW_RUNTIME_LORA_UPDATING=True``; a 404 or 405 from them
  is an error saying so. Only the served version and the one before it stay on disk.
* **Versions.** A pushed adapter's served name carries its version (``action_taking-v3``)
  and requests ask for the current one; a reply from an older version is refused (counted,
  asked again ``stale_retries`` times, then
  :class:`~cosplay_agents.training.rollout.served_chat.StaleAdapterError`; see
  :mod:`~cosplay_agents.training.rollout.served_chat`).

One server serves one run: on :meth:`RolloutServer.connect` every adapter it holds under one
of the run's adapter names (any version, left by an earlier or killed run) is unloaded, and
the run's current versions are loaded.
"""

from __future__ import annotations

import json
import os
import shutil
import urllib.error
import urllib.request
from collections import Counter
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from cosplay_agents.core.atomic import atomic_directory
from cosplay_agents.llm.openai_backend import OpenAIBackend
from cosplay_agents.llm.wire import error_detail
from cosplay_agents.training.optim.adapters import AdapterModel
from cosplay_agents.training.optim.grpo_config import GRPOConfig
from cosplay_agents.training.rollout.served_chat import (
    ReplyCheck,
    RolloutServerError,
    ServedChatBackend,
    parse_served_name,
    served_name,
)
from cosplay_agents.training.run_config import CoevolveConfig

__all__ = ["API_KEY_ENV", "RolloutServer", "normalise_url", "rollout_server_for"]

#: Environment variable holding the rollout server's API key (vLLM's ``--api-key``), if any.
API_KEY_ENV = "COSPLAY_ROLLOUT_API_KEY"
_LOAD, _UNLOAD = "/load_lora_adapter", "/unload_lora_adapter"
_RUNTIME_HINT = (
    "start vLLM with VLLM_ALLOW_RUNTIME_LORA_UPDATING=True and --enable-lora, so adapters "
    "can be pushed during training"
)


def normalise_url(url: str) -> str:
    """The OpenAI base URL (``.../v1``) of ``url``; ``http://host:8000`` gains its ``/v1``."""
    url = url.strip().rstrip("/")
    if not url.startswith(("http://", "https://")):
        raise ValueError(f"the rollout server URL must start with http:// or https://, got {url!r}")
    return url if url.endswith("/v1") else url + "/v1"


def rollout_server_for(
    cfg: CoevolveConfig, model: AdapterModel, run_dir: Path
) -> RolloutServer | None:
    """The run's rollout server, or None without ``cfg.rollout_server``.

    Adapters are written to ``cfg.adapter_dir``, by default ``RUN_DIR/served-adapters``.
    """
    if not cfg.rollout_server:
        return None
    return RolloutServer(
        cfg.rollout_server,
        model,
        adapter_dir=cfg.adapter_dir or run_dir / "served-adapters",
        server_dir=cfg.adapter_dir_on_server,
        stale_retries=cfg.stale_retries,
    )


class RolloutServer:
    """The serving engine the run's rollouts go to, and the pusher of its adapters.

    Args:
        url: the server's OpenAI base URL (``http://HOST:8000/v1``; ``/v1`` is added if
            missing).
        model: the trainer's adapters (saved from here at each push).
        adapter_dir: where pushed adapters are written (one folder per version).
        server_dir: the same folder as the server sees it (default: ``adapter_dir``'s
            absolute path), for a server that mounts it elsewhere.
        api_key: bearer token (default: the ``COSPLAY_ROLLOUT_API_KEY`` environment variable).
        timeout: seconds for one request.
        stale_retries: how many times a stale reply is asked again before it is an error.
        max_concurrency: requests in flight at once.
    """

    def __init__(
        self,
        url: str,
        model: AdapterModel,
        *,
        adapter_dir: str | os.PathLike[str],
        server_dir: str | None = None,
        api_key: str | None = None,
        timeout: float = 120.0,
        stale_retries: int = 1,
        max_concurrency: int = 8,
    ) -> None:
        self.url = normalise_url(url)
        self.model = model
        self.adapter_dir = Path(adapter_dir).absolute()
        self.server_dir = (server_dir or str(self.adapter_dir)).rstrip("/")
        self.timeout = timeout
        #: Judges and counts the replies (stale ones refused).
        self.replies = ReplyCheck(self.url, stale_retries)
        self._key = api_key if api_key is not None else os.environ.get(API_KEY_ENV)
        self._max_concurrency = max_concurrency
        self._client: OpenAIBackend | None = None
        #: The served base model's name (set by :meth:`connect`).
        self.base_model = ""
        #: adapter -> version the server holds now.
        self.served: dict[str, int] = {}
        #: Every push: ``{"adapter", "version", "name", "path", "unloaded"}``.
        self.pushes: list[dict[str, Any]] = []
        self._drained = {"pushes": 0, "stale": 0}
        self._drained_calls: Counter[str] = Counter()

    # -- connection and pushing -------------------------------------------------------

    @property
    def client(self) -> OpenAIBackend:
        """The chat client (after :meth:`connect`)."""
        if self._client is None:
            raise RolloutServerError("the rollout server is not connected; call connect()")
        return self._client

    def connect(self, versions: Mapping[str, int]) -> str:
        """Find the served base model, clear this run's names off the server, push all.

        Returns the base model's name. Raises :class:`RolloutServerError` when the server
        cannot be reached, lists no base model, or refuses the adapters.
        """
        status, body = self._request("GET", "/models", None)
        cards = body.get("data") if status == 200 and isinstance(body, dict) else None
        if not isinstance(cards, list):
            raise RolloutServerError(
                f"{self.url}/models answered HTTP {status}: {error_detail(body, fallback='?')}"
            )
        bases = [str(c.get("id")) for c in cards if isinstance(c, dict) and not c.get("parent")]
        mine = set(self.model.names)
        bases = [b for b in bases if (parse_served_name(b) or ("", 0))[0] not in mine]
        if not bases:
            raise RolloutServerError(f"{self.url}/models lists no base model: {cards!r:.300}")
        self.base_model = bases[0]
        self._client = OpenAIBackend(
            self.base_model,
            base_url=self.url,
            api_key=self._key,
            timeout=self.timeout,
            max_concurrency=self._max_concurrency,
        )
        for card in cards:
            parsed = parse_served_name(str(card.get("id", ""))) if isinstance(card, dict) else None
            if parsed is not None and parsed[0] in mine and card.get("parent"):
                self._call_route(_UNLOAD, {"lora_name": card["id"]}, tolerate_missing=True)
        self.served = {}
        self.push(versions)
        return self.base_model

    def push(self, versions: Mapping[str, int]) -> list[str]:
        """Save and load every adapter whose version differs from the served one.

        Returns the served names pushed (empty when nothing changed).
        """
        pushed = []
        for adapter in self.model.names:
            version = int(versions[adapter])
            if self.served.get(adapter) == version:
                continue
            folder = self._save(adapter, version)
            before = self.served.pop(adapter, None)
            unloaded = None
            if before is not None:
                unloaded = served_name(adapter, before)
                self._call_route(_UNLOAD, {"lora_name": unloaded}, tolerate_missing=True)
            name = served_name(adapter, version)
            path = f"{self.server_dir}/{folder.name}"
            self._call_route(_LOAD, {"lora_name": name, "lora_path": path})
            self.served[adapter] = version
            self.pushes.append(
                {"adapter": adapter, "version": version, "name": name, "path": path,
                 "unloaded": unloaded}
            )  # fmt: skip
            self._prune(adapter, {version, before})
            pushed.append(name)
        return pushed

    def current(self, adapter: str | None) -> str:
        """The name a request for ``adapter`` asks for now (``None``: the base model)."""
        if adapter is None:
            return self.base_model
        if adapter not in self.served:
            served = ", ".join(self.model.names)
            raise RolloutServerError(
                f"adapter {adapter!r} has not been pushed to {self.url}; this run's adapters: "
                f"{served}"
            )
        return served_name(adapter, self.served[adapter])

    def _save(self, adapter: str, version: int) -> Path:
        """Write one adapter in PEFT's format to its versioned folder (atomically)."""
        target = self.adapter_dir / served_name(adapter, version)
        with atomic_directory(target) as tmp:
            self.model.peft.save_pretrained(str(tmp), selected_adapters=[adapter])
            sub = tmp / adapter  # PEFT writes a named adapter into a subfolder
            if sub.is_dir():
                for item in sub.iterdir():
                    os.replace(item, tmp / item.name)
                sub.rmdir()
        return target

    def _prune(self, adapter: str, keep: set[int | None]) -> None:
        """Delete this adapter's pushed folders other than ``keep``'s versions."""
        for folder in self.adapter_dir.glob(f"{adapter}-v*"):
            parsed = parse_served_name(folder.name)
            if parsed is not None and parsed[0] == adapter and parsed[1] not in keep:
                shutil.rmtree(folder, ignore_errors=True)

    def _call_route(
        self, route: str, payload: dict[str, Any], *, tolerate_missing: bool = False
    ) -> None:
        """POST to a LoRA route; errors name the route, the status and the server's words."""
        status, body = self._request("POST", route, payload)
        if status == 200:
            return
        detail = error_detail(body, fallback=f"HTTP {status}")
        if status == 405 or (status == 404 and detail == "Not Found"):
            raise RolloutServerError(
                f"{self.url}{route} answered HTTP {status} ({detail}): the server has no "
                f"runtime LoRA updating; {_RUNTIME_HINT}"
            )
        if tolerate_missing and status == 404:
            return  # already gone (a restarted server holds no adapters)
        what = f"{payload.get('lora_name')!r}"
        if "lora_path" in payload:
            what += f" from {payload['lora_path']!r} (the path must be readable by the server)"
        raise RolloutServerError(f"{self.url}{route} refused {what}: HTTP {status}: {detail}")

    def _request(self, method: str, route: str, payload: Any) -> tuple[int, Any]:
        """One HTTP request to ``url + route``: ``(status, body as JSON, else text)``."""
        data = None if payload is None else json.dumps(payload).encode()
        headers = {"Content-Type": "application/json"}
        if self._key:
            headers["Authorization"] = f"Bearer {self._key}"
        request = urllib.request.Request(self.url + route, data, headers, method=method)
        try:
            with urllib.request.urlopen(request, timeout=self.timeout) as response:
                status, raw = int(response.status), response.read()
        except urllib.error.HTTPError as exc:
            status, raw = int(exc.code), exc.read()
        except (urllib.error.URLError, OSError) as exc:
            reason = getattr(exc, "reason", exc)
            message = f"cannot reach the rollout server {self.url}: {reason}"
            raise RolloutServerError(message) from exc
        text = raw.decode("utf-8", errors="replace")
        try:
            return status, json.loads(text)
        except ValueError:
            return status, text

    def drain(self) -> dict[str, Any]:
        """What the server did since the last drain (for the run's metrics row)."""
        calls = self.replies.calls - self._drained_calls
        out = {
            "url": self.url,
            "base_model": self.base_model,
            "calls": dict(sorted(calls.items())),
            "stale_replies": self.replies.stale - self._drained["stale"],
            "pushed": [p["name"] for p in self.pushes[self._drained["pushes"] :]],
            "serving": {a: served_name(a, v) for a, v in sorted(self.served.items())},
        }
        self._drained_calls = Counter(self.replies.calls)
        self._drained = {"pushes": len(self.pushes), "stale": self.replies.stale}
        return out

    def sync(
        self, versions: Mapping[str, int], log: Callable[[str], None] | None = None
    ) -> list[str]:
        """:meth:`connect` on first use (``log`` gets a line), then :meth:`push`."""
        if self.base_model:
            return self.push(versions)
        base = self.connect(versions)
        if log is not None:
            log(f"rollout server {self.url}: base model {base!r}")
        return [p["name"] for p in self.pushes]

    def backend(self, grpo: GRPOConfig, max_prompt_tokens: int) -> ServedChatBackend:
        """A chat backend on this server sampling as the trainer does (``grpo``'s settings)."""
        return ServedChatBackend(
            self,
            temperature=grpo.temperature,
            max_new_tokens=grpo.max_new_tokens,
            max_prompt_tokens=max_prompt_tokens,
        )

    def close(self) -> None:
        """Close the chat client (the server keeps the adapters it holds)."""
        if self._client is not None:
            self._client.close()
