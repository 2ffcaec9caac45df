"""Which pages may drive the app: each WebSocket's Origin checked against the host it was served from.

A browser lets any web page open a WebSocket to any address, this machine's
loopback included, and sends the page's own address as the ``Origin`` header;
without a check, a page on another site could drive (and read) the app of
whoever has it open. A connection is kept when its Origin is the address the
browser asked for (the ``Host`` header: the app's own page), when it names no
Origin (not a browser, so not a page of another site), or when it is in
``allowed`` (a reverse proxy's public address: ``--allow-origin``); any other
is closed at once with WebSocket code 1008 (policy violation), before a
session is made for it.

viser has no hook for this: the check is a connection callback on viser's
WebSocket server (viser 1.1's internals, pinned in pyproject.toml; the tests
open connections with foreign and own Origins).
"""

from __future__ import annotations

from urllib.parse import urlsplit

__all__ = ["origin_allowed", "guard_origin", "POLICY_VIOLATION"]

POLICY_VIOLATION = 1008


def _host_port(netloc: str, scheme: str) -> tuple[str, int | None]:
    parts = urlsplit("//" + netloc)
    try:
        port = parts.port
    except ValueError:  # a port that is not a number
        return "", -1
    return (parts.hostname or "").lower(), port or {"http": 80, "https": 443}.get(scheme)


def origin_allowed(origin: str | None, host: str | None, allowed: tuple[str, ...] = ()) -> bool:
    """Whether a WebSocket with this ``Origin`` header, sent to this ``Host`` header, may connect."""
    if origin is None:
        return True
    if "*" in allowed or origin.rstrip("/") in {a.rstrip("/") for a in allowed}:
        return True
    parts = urlsplit(origin)
    if host is None or parts.scheme not in ("http", "https") or not parts.netloc:
        return False  # "null" (a sandboxed or file page), or not a web origin
    return _host_port(parts.netloc, parts.scheme) == _host_port(host, parts.scheme)


def guard_origin(server, allowed: tuple[str, ...] = ()) -> None:
    """Close every WebSocket of the viser ``server`` whose Origin :func:`origin_allowed` refuses."""
    ws = server._websock_server

    async def check(connection) -> None:
        socket = ws._live_connections.get(connection.client_id)
        if socket is None:
            return
        headers = socket.request.headers
        if not origin_allowed(headers.get("Origin"), headers.get("Host"), allowed):
            await socket.close(POLICY_VIOLATION, "this page's origin may not drive the jaxbody app")

    ws.on_client_connect(check)
