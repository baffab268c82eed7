"""The fake chat server's side of the wire: what a request asks for, and how answers go out.

Kept apart from :mod:`cosplay_agents.llm.fake_server` (the server, its script, faults and
log) because these are the HTTP details every answer shares: the constrained-output fields
a body may carry (vLLM's ``guided_choice`` and OpenAI's ``response_format`` JSON schema),
JSON and plain-text answers, and server-sent event streams.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from http.server import BaseHTTPRequestHandler
from typing import Any

__all__ = ["send_json", "send_stream", "send_text", "structured_options"]


def structured_options(body: Mapping[str, Any]) -> tuple[str, list[str]] | None:
    """``("json_schema" | "guided_choice", allowed)`` if the body asks for constrained output."""
    guided = body.get("guided_choice")
    if isinstance(guided, list) and guided:
        return "guided_choice", [str(g) for g in guided]
    fmt = body.get("response_format")
    if isinstance(fmt, Mapping) and fmt.get("type") == "json_schema":
        schema = (fmt.get("json_schema") or {}).get("schema") or {}
        enum = ((schema.get("properties") or {}).get("choice") or {}).get("enum")
        if isinstance(enum, list) and enum:
            return "json_schema", [str(e) for e in enum]
    return None


def send_json(
    handler: BaseHTTPRequestHandler,
    status: int,
    payload: Any,
    headers: Mapping[str, str] | None = None,
) -> None:
    """A JSON answer with its length (kept-alive connections need it) and any extra headers."""
    data = json.dumps(payload).encode()
    handler.send_response(status)
    handler.send_header("Content-Type", "application/json")
    handler.send_header("Content-Length", str(len(data)))
    for key, value in (headers or {}).items():
        handler.send_header(key, value)
    handler.end_headers()
    handler.wfile.write(data)


def send_text(handler: BaseHTTPRequestHandler, status: int, text: str) -> None:
    """A plain-text answer (vLLM's LoRA routes answer success this way)."""
    data = text.encode()
    handler.send_response(status)
    handler.send_header("Content-Type", "text/plain; charset=utf-8")
    handler.send_header("Content-Length", str(len(data)))
    handler.end_headers()
    handler.wfile.write(data)


def send_stream(
    handler: BaseHTTPRequestHandler,
    model: str,
    replies: list[tuple[str, str]],
    usage: dict[str, int],
    body: Mapping[str, Any],
    done: bool,
) -> None:
    """Server-sent events: word-sized deltas per sample, finish chunks, usage, ``[DONE]``.

    Without ``done`` the stream just ends after the usage chunk, as ``transformers serve``'s.
    """
    handler.send_response(200)
    handler.send_header("Content-Type", "text/event-stream")
    handler.send_header("Cache-Control", "no-cache")
    handler.send_header("Connection", "close")
    handler.end_headers()
    handler.close_connection = True

    def event(choices: list[dict[str, Any]], extra: Mapping[str, Any] | None = None) -> None:
        chunk = {"id": "chatcmpl-fake", "object": "chat.completion.chunk", "model": model}
        chunk["choices"] = choices
        chunk.update(extra or {})
        handler.wfile.write(f"data: {json.dumps(chunk)}\n\n".encode())
        handler.wfile.flush()

    for i, (reply, why) in enumerate(replies):
        event([{"index": i, "delta": {"role": "assistant", "content": ""}}])
        pieces = reply.split(" ")
        for j, piece in enumerate(pieces):
            text = piece if j == len(pieces) - 1 else piece + " "
            event([{"index": i, "delta": {"content": text}, "finish_reason": None}])
        event([{"index": i, "delta": {}, "finish_reason": why}])
    if (body.get("stream_options") or {}).get("include_usage"):
        event([], {"usage": usage})
    if done:
        handler.wfile.write(b"data: [DONE]\n\n")
        handler.wfile.flush()
