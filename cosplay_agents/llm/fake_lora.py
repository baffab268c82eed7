"""vLLM's dynamic LoRA endpoints, as the fake server plays them.

vLLM started with ``--enable-lora`` and ``VLLM_ALLOW_RUNTIME_LORA_UPDATING=True`` serves two
routes beside the OpenAI ones (``vllm/entrypoints/openai/serving_models.py``):

* ``POST /v1/load_lora_adapter`` ``{"lora_name": ..., "lora_path": ...}``: ``200`` with the
  plain-text body ``Success: LoRA adapter 'NAME' added successfully.``; ``400`` when a field is
  empty or the name is already loaded; ``404`` when no adapter is found at the path; ``400``
  when the adapter's rank is over ``--max-lora-rank``; ``422`` (FastAPI's ``{"detail": [...]}``)
  when a field is missing.
* ``POST /v1/unload_lora_adapter`` ``{"lora_name": ...}``: ``200`` with ``Success: LoRA
  adapter 'NAME' removed successfully.``; ``404`` when the name is not loaded.

Without the environment variable neither route exists, so FastAPI answers ``404
{"detail": "Not Found"}``. A loaded adapter is then a model name: chat requests may name it,
``/v1/models`` lists it with ``root`` (its path) and ``parent`` (the base model), and a request
for a name that is not loaded gets the server's usual 404 for an unknown model.

:class:`LoraRegistry` holds that state for :class:`~cosplay_agents.llm.fake_server.FakeChatServer`
and checks a folder the way vLLM's loader does before accepting it (``adapter_config.json``
and the weights file present, rank within the limit), so a client that writes a broken
adapter fails here as it would there.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

from cosplay_agents.llm.fake_profiles import ServerProfile

__all__ = ["LORA_ROUTES", "LoraRegistry"]

#: The two routes, as paths under the server root.
LORA_ROUTES = ("/v1/load_lora_adapter", "/v1/unload_lora_adapter")
_WEIGHTS = ("adapter_model.safetensors", "adapter_model.bin")

#: ``(status, body)``: a ``str`` body is sent as text/plain, anything else as JSON.
Answer = tuple[int, Any]


class LoraRegistry:
    """The adapters loaded at run time: name -> path, and the log of every load and unload.

    Args:
        profile: the server profile whose error shape the answers use.
        enabled: whether the routes exist (``VLLM_ALLOW_RUNTIME_LORA_UPDATING=True``).
        max_lora_rank: the largest LoRA rank a load accepts (``--max-lora-rank``).
    """

    def __init__(self, profile: ServerProfile, enabled: bool, max_lora_rank: int) -> None:
        self.profile = profile
        self.enabled = enabled
        self.max_lora_rank = max_lora_rank
        #: Loaded adapters: name -> the path it was loaded from, in load order.
        self.loaded: dict[str, str] = {}
        #: Every accepted call, in order: ``("load", name, path)`` or ``("unload", name, None)``.
        self.log: list[tuple[str, str, str | None]] = []
        self._lock = threading.Lock()

    def names(self) -> list[str]:
        """Loaded adapter names (in load order)."""
        with self._lock:
            return list(self.loaded)

    def cards(self, parent: str) -> list[dict[str, Any]]:
        """The ``/v1/models`` entries of the loaded adapters, as vLLM lists them."""
        with self._lock:
            return [
                {"id": name, "object": "model", "owned_by": "vllm", "root": path, "parent": parent}
                for name, path in self.loaded.items()
            ]

    def handle(self, path: str, body: dict[str, Any]) -> Answer:
        """Answer a POST to one of :data:`LORA_ROUTES`."""
        if not self.enabled:
            return 404, {"detail": "Not Found"}  # the route is not registered at all
        fields = ("lora_name", "lora_path") if path == LORA_ROUTES[0] else ("lora_name",)
        missing = [f for f in fields if not isinstance(body.get(f), str)]
        if body.get("_invalid") or missing:
            detail = [
                {"type": "missing", "loc": ["body", f], "msg": "Field required"} for f in missing
            ]
            return 422, {"detail": detail or [{"type": "json_invalid", "msg": "JSON decode error"}]}
        if path == LORA_ROUTES[0]:
            return self._load(body["lora_name"], body["lora_path"])
        return self._unload(body["lora_name"])

    def _error(self, status: int, message: str, kind: str | None = None) -> Answer:
        payload = self.profile.error(message, status)
        if kind is not None and isinstance(payload.get("type"), str):
            payload["type"] = kind
        return status, payload

    def _load(self, name: str, where: str) -> Answer:
        if not name or not where:
            return self._error(
                400, "Both 'lora_name' and 'lora_path' must be provided.", "InvalidUserInput"
            )
        with self._lock:
            if name in self.loaded:
                message = f"The lora adapter '{name}' has already been loaded."
                return self._error(400, message, "InvalidUserInput")
            problem = self._check_folder(Path(where))
            if problem is not None:
                return problem
            self.loaded[name] = where
            self.log.append(("load", name, where))
        return 200, f"Success: LoRA adapter '{name}' added successfully."

    def _unload(self, name: str) -> Answer:
        with self._lock:
            if name not in self.loaded:
                return self._error(404, f"The lora adapter '{name}' cannot be found.")
            del self.loaded[name]
            self.log.append(("unload", name, None))
        return 200, f"Success: LoRA adapter '{name}' removed successfully."

    def _check_folder(self, folder: Path) -> Answer | None:
        """The verdict of vLLM's loader on a folder: None if it loads, else the error answer."""
        config = folder / "adapter_config.json"
        if not config.is_file() or not any((folder / w).is_file() for w in _WEIGHTS):
            message = f"Loading lora {folder.name} failed: No adapter found for {folder}"
            return self._error(404, message)
        try:
            rank = int(json.loads(config.read_text())["r"])
        except (ValueError, KeyError, TypeError):
            return self._error(400, f"{config} is not a LoRA adapter config (no integer 'r')")
        if rank > self.max_lora_rank:
            message = f"LoRA rank {rank} is greater than max_lora_rank {self.max_lora_rank}."
            return self._error(400, message)
        return None
