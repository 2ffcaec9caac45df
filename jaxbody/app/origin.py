"""Which requests may drive the app: the Host each names, and each WebSocket's Origin, checked against the
addresses the app serves.

A browser lets any web page open a WebSocket to any address, this machine's
loopback included, and sends the page's own address as the ``Origin`` header;
without a check, a page on another site could drive (and read) the app of
whoever has it open. Comparing the Origin with the request's own ``Host``
header is not enough: a page of ``evil.example`` whose name the attacker then
points at 127.0.0.1 (DNS rebinding) sends ``Host: evil.example`` and
``Origin: http://evil.example``, which agree. So, as Jupyter
(``allow_remote_access``) and Vite (``server.allowedHosts``) do:

- the Host must name the app: the address it is bound to, ``localhost``,
  ``127.0.0.1``, ``[::1]``, the host of an ``--allow-origin`` URL, or any IP
  address (a rebinding needs a name the attacker owns, and an app bound to
  0.0.0.0 is opened by its LAN address). Names only, not ports: an SSH tunnel
  or a port forward (``ssh -L 9000:localhost:8080``) reaches the app on
  another port under a name that is still this machine's. Any other Host is
  answered 403 before the page is served or a WebSocket upgraded;
- a WebSocket's Origin must be the app's own page (a served host, with the
  scheme, host and port of the Host it was sent to), an ``--allow-origin`` URL
  (a reverse proxy's public address), or absent (not a browser, so not a page
  of another site). Any other is closed at once with WebSocket code 1008
  (policy violation), before a session is made for it.

``*`` in the allowed origins turns both checks off.

viser has no hook for this: the Host check wraps the ``process_request`` of
viser's websockets server (viser 1.1 keeps that server only as a local of the
coroutine that serves it), and the Origin check, with the Host check again in
case that wrapping found no server, is a connection callback on viser's
WebSocket server (viser 1.1's internals, pinned in pyproject.toml; the tests
open connections with foreign Hosts and Origins).
"""

from __future__ import annotations

import asyncio
import ipaddress
from http import HTTPStatus
from urllib.parse import urlsplit

__all__ = ["origin_allowed", "host_allowed", "served_hosts", "guard_origin", "POLICY_VIOLATION", "LOOPBACK_HOSTS"]

POLICY_VIOLATION = 1008
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "::1")  # this machine's names for itself, as a Host header spells them


def _host_port(netloc: str, scheme: str) -> tuple[str, int | None]:
    """(lower-case host name without IPv6 brackets, port or the scheme's default) of ``host[:port]``."""
    parts = urlsplit("//" + netloc)
    try:
        port = parts.port
    except ValueError:  # a port that is not a number
        return "", -1
    return (parts.hostname or "").lower(), port or {"http": 80, "https": 443}.get(scheme)


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def served_hosts(bound: str = "127.0.0.1", allowed: tuple[str, ...] = ()) -> frozenset[str]:
    """The host names the app answers to (lower case, IPv6 without brackets): the address it is bound to, this
    machine's loopback names, and the hosts of the ``allowed`` origin URLs."""
    names = {bound.strip("[]").lower()}  # "::1" or "[::1]": a bare address, as Host names are compared
    for origin in allowed:
        parts = urlsplit(origin)
        if parts.netloc:
            names.add(_host_port(parts.netloc, parts.scheme)[0])
    return frozenset(names.union(LOOPBACK_HOSTS) - {""})


def host_allowed(host: str | None, allowed: tuple[str, ...] = (), *, bound: str = "127.0.0.1") -> bool:
    """Whether a request's ``Host`` header names the app bound to ``bound`` (see the module docstring)."""
    if "*" in allowed:
        return True
    if not host:
        return False  # HTTP/1.1 requires one; a browser always sends it
    name = _host_port(host, "http")[0]
    return bool(name) and (name in served_hosts(bound, allowed) or _is_ip(name))


def origin_allowed(origin: str | None, host: str | None, allowed: tuple[str, ...] = (), *,
                   bound: str = "127.0.0.1") -> bool:
    """Whether a WebSocket with this ``Origin`` header, sent with this ``Host`` header to the app bound to
    ``bound`` and allowing the origins ``allowed`` (``--allow-origin``), may connect."""
    if not host_allowed(host, allowed, bound=bound):
        return False  # not the app's address: a rebinding name, whatever its Origin says
    if origin is None or "*" in allowed or origin.rstrip("/") in {a.rstrip("/") for a in allowed}:
        return True
    parts = urlsplit(origin)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        return False  # "null" (a sandboxed or file page), or not a web origin
    name, port = _host_port(parts.netloc, parts.scheme)
    # The app's own page: a served address (checked itself, not taken from the Host), and the very one asked for.
    return (name in served_hosts(bound, allowed) or _is_ip(name)) and (name, port) == _host_port(host, parts.scheme)


def _refused_host(host: str | None, bound: str, port: int) -> str:
    """The body (plain text) of the 403 answer to a request whose Host does not name the app."""
    name = "localhost" if bound in ("", "0.0.0.0", "::") else f"[{bound}]" if ":" in bound else bound
    if not host:
        return f"jaxbody app: a request must name the app's address (a Host header): open http://{name}:{port}\n"
    return (f"jaxbody app: this address (Host: {host}) is not one the app serves, so it may be a page of another "
            f"site reaching this machine (DNS rebinding). Open http://{name}:{port}, or start the app with "
            f"--allow-origin http://{host} to serve that address too.\n")


def _websockets_server(ws):
    """The websockets Server under viser's ``WebsockServer`` ws, or None: viser 1.1 keeps it only as
    ``serve_future``, a local of the coroutine that serves it, found among the tasks of the server's event loop."""
    loop = getattr(ws, "_background_event_loop", None)
    if loop is None or loop.is_closed():
        return None

    async def find():
        for task in asyncio.all_tasks():
            frame = getattr(task.get_coro(), "cr_frame", None)
            serving = frame.f_locals.get("serve_future") if frame is not None else None
            if hasattr(serving, "process_request"):  # what ``async with websockets...serve()`` gives: its Server
                return serving
        return None

    try:
        return asyncio.run_coroutine_threadsafe(find(), loop).result(timeout=10)
    except (RuntimeError, TimeoutError):  # the loop stopped meanwhile
        return None


def guard_origin(server, allowed: tuple[str, ...] = ()) -> bool:
    """Refuse the requests of the viser ``server`` whose Host :func:`host_allowed` refuses (HTTP 403, before the
    page or the WebSocket upgrade) and close each WebSocket whose Origin :func:`origin_allowed` refuses.

    The bound address and port are the server's own (``get_host``, ``get_port``). Returns whether the Host check
    runs before the upgrade (False: viser's internals changed; the connection callback still refuses it).
    """
    ws = server._websock_server
    bound = server.get_host()

    async def check(connection) -> None:
        socket = ws._live_connections.get(connection.client_id)
        if socket is None:
            return
        headers = socket.request.headers
        if not origin_allowed(headers.get("Origin"), headers.get("Host"), allowed, bound=bound):
            await socket.close(POLICY_VIOLATION, "this page's origin may not drive the jaxbody app")

    ws.on_client_connect(check)
    websockets_server = _websockets_server(ws)
    if websockets_server is None:
        return False
    serve_request = websockets_server.process_request

    def process_request(connection, request):
        host = request.headers.get("Host")
        if not host_allowed(host, allowed, bound=bound):
            return connection.respond(HTTPStatus.FORBIDDEN, _refused_host(host, bound, server.get_port()))
        return serve_request(connection, request) if serve_request is not None else None

    websockets_server.process_request = process_request
    return True
