"""Keys never reach a suite, a record, a trajectory, an error message or a log.

Agent options are written into every episode record, so a key in them would be copied into
thousands of files. Keys come from environment variables (``api_key_env`` names the variable;
only the name is recorded) or an explicit ``api_key=`` in Python code, never from a suite
file or the command line. Two lines of defence, both here:

* :func:`find_secret` refuses at load time anything that looks like a key: an option whose
  *name* says it holds one (``api_key``, ``token``, ``Authorization``, ``X-Api-Key`` ...), a
  *value* shaped like one (``sk-...``, ``Bearer ...``, a long mixed-case token), a URL with
  user-info (``https://user:pass@host``) or a key in its query (``?api_key=...``), at any depth
  (``backend_options.headers``, ``extra_body``).
* :func:`public_options` and :func:`redact_text` remove the same things from whatever is
  written anyway (options of agents built from Python, exception messages and tracebacks).

Detection is by shape, so it errs on the side of refusing: a false alarm costs one renamed
option, a miss costs a leaked key.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any
from urllib.parse import parse_qsl, urlsplit

__all__ = ["REDACTED", "find_secret", "looks_secret", "public_options", "redact_text"]

#: What a redacted value is replaced with.
REDACTED = "[redacted]"

#: Names of options, headers and query parameters that hold a key (``api_key_env``, the
#: *name* of a variable, does not match: it ends in ``_env``).
_SECRET_NAME = re.compile(
    r"(^|[_\-])(api[_\-]?key|key|secret|password|passwd|token|auth|authorization|"
    r"credentials?|signature|sig)$",
    re.I,
)
#: Values shaped like a key: known prefixes, HTTP credentials, or a long mixed-case token.
_SECRET_VALUE = re.compile(
    r"\b(?:sk|pk|rk)-[A-Za-z0-9_\-]{16,}"
    r"|\b(?:ghp|gho|ghs|github_pat|hf|xox[abprs])_?[A-Za-z0-9_\-]{20,}"
    r"|\bAKIA[0-9A-Z]{16}\b"
    r"|\b(?:Bearer|Basic|Token)\s+[A-Za-z0-9._~+/=\-]{8,}"
    r"|(?<![A-Za-z0-9_\-])(?=[A-Za-z0-9_\-]*\d)(?=[A-Za-z0-9_\-]*[a-z])(?=[A-Za-z0-9_\-]*[A-Z])"
    r"[A-Za-z0-9_\-]{32,}(?![A-Za-z0-9_\-])"
)
#: ``scheme://user:password@`` or ``scheme://token@`` in a URL.
_USERINFO = re.compile(r"(?P<scheme>[A-Za-z][A-Za-z0-9+.\-]*://)(?P<info>[^/@\s?#]+)@")
#: ``name=value`` of a query string, where ``name`` holds a key.
_QUERY_PAIR = re.compile(r"(?P<name>[?&;][^=&#\s]+)=(?P<value>[^&#\s]*)")


def _secret_url(text: str) -> str | None:
    """Why URL ``text`` carries a key (user-info or a key-named query value), else None."""
    if "://" not in text:
        return None
    try:
        parts = urlsplit(text.strip())
    except ValueError:
        return None
    if parts.username or parts.password:
        return "a URL with user-info (user:password@); put the key in an environment variable"
    for name, value in parse_qsl(parts.query, keep_blank_values=True):
        if value and _SECRET_NAME.search(name):
            return f"a URL whose query holds a key ({name}=...)"
    return None


def looks_secret(text: str) -> str | None:
    """Why ``text`` looks like (or carries) a key, or None."""
    why = _secret_url(text)
    if why is not None:
        return why
    if _SECRET_VALUE.search(text):
        return "a value shaped like a key or token"
    return None


def find_secret(value: Any, path: str = "") -> tuple[str, str] | None:
    """The first key-looking item of ``value`` (nested tables and lists too), or None.

    Returns ``(path, why)``, ``path`` dotted from the top
    (``backend_options.headers.Authorization``).
    """
    if isinstance(value, Mapping):
        for key, item in value.items():
            where = f"{path}.{key}" if path else str(key)
            if _SECRET_NAME.search(str(key)) and item not in (None, "", {}, []):
                return where, f"option {str(key)!r} holds a key"
            found = find_secret(item, where)
            if found is not None:
                return found
        return None
    if isinstance(value, list | tuple):
        for i, item in enumerate(value):
            found = find_secret(item, f"{path}[{i}]")
            if found is not None:
                return found
        return None
    if isinstance(value, str):
        why = looks_secret(value)
        return (path, why) if why is not None else None
    return None


def redact_text(text: str) -> str:
    """``text`` with URL user-info, key-named query values and key-shaped tokens replaced."""
    text = _USERINFO.sub(lambda m: f"{m['scheme']}{REDACTED}@", text)
    text = _QUERY_PAIR.sub(
        lambda m: f"{m['name']}={REDACTED}" if _SECRET_NAME.search(m["name"][1:]) else m[0],
        text,
    )
    return _SECRET_VALUE.sub(REDACTED, text)


def public_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` without anything that looks like a secret, nested tables and lists included.

    Key-named entries are dropped; key-shaped strings are redacted in place. ``api_key_env``
    (the *name* of the variable holding a key) is kept: it says where the key came from
    without being one.
    """
    out: dict[str, Any] = {}
    for key, value in options.items():
        if _SECRET_NAME.search(str(key)):
            continue
        out[key] = _public(value)
    return out


def _public(value: Any) -> Any:
    if isinstance(value, Mapping):
        return public_options(value)
    if isinstance(value, list | tuple):
        return [_public(v) for v in value]
    if isinstance(value, str):
        return redact_text(value)
    return value
