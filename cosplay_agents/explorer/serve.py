"""``cosplay explore --serve``: the site over HTTP on 127.0.0.1 (loopback only, never exposed).

The site opens from disk as it is; serving it is for a browser on another folder's terms
(a remote machine through an SSH tunnel, a browser that restricts ``file://``). The standard
library's server is enough for one reader.
"""

from __future__ import annotations

import functools
import os
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from typing import IO, Any

__all__ = ["make_server", "serve"]

HOST = "127.0.0.1"


class _QuietHandler(SimpleHTTPRequestHandler):
    """Static files without a log line per request (a site opens hundreds of scripts)."""

    def log_message(self, format: str, *args: Any) -> None:
        return


def make_server(folder: str | os.PathLike[str], port: int = 0) -> ThreadingHTTPServer:
    """A server of ``folder`` on 127.0.0.1 (``port`` 0: any free port; see ``server_port``)."""
    handler = functools.partial(_QuietHandler, directory=os.fspath(folder))
    return ThreadingHTTPServer((HOST, port), handler)


def serve(folder: str | os.PathLike[str], port: int, out: IO[str]) -> int:
    """Serve ``folder`` until interrupted; returns the exit status (0 after Ctrl-C)."""
    try:
        server = make_server(folder, port)
    except OSError as exc:
        out.write(f"cosplay explore: cannot listen on {HOST}:{port}: {exc}\n")
        return 2
    with server:
        out.write(f"serving {folder} at http://{HOST}:{server.server_port}/ (Ctrl-C stops)\n")
        out.flush()
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            pass
    return 0
