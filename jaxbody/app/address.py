"""Where the app may listen, checked before viser tries.

viser binds its socket in a thread of its own: a port out of range, a host
that does not resolve or is not this machine's, never returns, and a busy
port silently moves to the next free one. :func:`check_address` tries the
bind itself first and says what is wrong.
"""

from __future__ import annotations

import os
import socket

__all__ = ["check_address"]


def check_address(host: str, port: int, *, allow_other_port: bool = False) -> None:
    """Refuse (ValueError) an address the app could not serve on.

    A busy port is refused unless ``allow_other_port`` (then viser moves to the next free one and the app's
    ``url`` says which).
    """
    if not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"--port must be a whole number from 1 to 65535, got {port!r}")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as e:
        raise ValueError(f"--host {host!r} is not an address or a name this machine can resolve ({e})") from e
    family, _, _, _, address = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        if os.name == "posix":  # as asyncio's server does: a port whose last connections linger in TIME_WAIT is free
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except PermissionError as e:
            raise ValueError(f"no permission to listen on port {port} (ports below 1024 need root): "
                             "choose a port from 1024 up") from e
        except OSError as e:
            if e.errno in (98, 48, 10048) and allow_other_port:  # EADDRINUSE (Linux, macOS, Windows)
                return
            if e.errno in (98, 48, 10048):
                raise ValueError(f"port {port} is in use: choose another --port, or pass --any-port to take "
                                 "the next free one") from e
            raise ValueError(f"cannot listen on {host}:{port} ({e.strerror}): --host must be an address of "
                             "this machine (127.0.0.1 for this machine only, 0.0.0.0 for every network)") from e
