"""Driving the app without a browser: a minimal client of viser's WebSocket protocol.

For load tests and scripted checks (``benchmarks/app_load.py``, the tests): a
:class:`RemoteSession` connects as a browser tab would (viser's subprotocol,
an ``Origin`` header, a camera message, which is when viser makes the tab's
session), collects the GUI elements the app sends, moves a slider by its
label and waits for the app's answer. It speaks viser 1.1's wire format
(client to server: one msgpack message a frame; server to client: a
zstd-compressed msgpack window of messages, binary buffers after it).
"""

from __future__ import annotations

import time

__all__ = ["RemoteSession"]

_TEXT_KEYS = ("_markdown", "content")  # a Markdown element's text on the wire, and its property name


class RemoteSession:
    """One tab's connection to the app at ``url`` (``http://host:port``).

    Attributes:
        labels: {label: uuid} of the GUI inputs received (sliders, boxes, buttons).
        contents: {uuid: latest Markdown content}.
        values: {uuid: latest value}.
    """

    def __init__(self, url: str, origin: str | None = None, timeout: float = 30.0):
        import viser
        from websockets.sync.client import connect

        host = url.split("//", 1)[-1].rstrip("/")
        headers = {"Origin": origin} if origin is not None else None
        self.timeout = timeout
        self.socket = connect(f"ws://{host}", subprotocols=[f"viser-v{viser.__version__}"],
                              additional_headers=headers, max_size=2**27, open_timeout=timeout)
        self.labels: dict[str, str] = {}
        self.contents: dict[str, str] = {}
        self.values: dict[str, object] = {}
        self._send("ViewerCameraMessage", wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, -1.7, 0.9), fov=1.0,
                   near=0.01, far=100.0, image_height=480, image_width=640, look_at=(0.0, 0.0, 0.85),
                   up_direction=(0.0, 0.0, 1.0))

    def _send(self, kind: str, **fields) -> None:
        import msgspec

        self.socket.send(msgspec.msgpack.encode(dict(fields, type=kind)))

    def _receive(self, timeout: float) -> list[dict]:
        import msgspec
        import zstandard

        frame = self.socket.recv(timeout=timeout)
        size, packed = int.from_bytes(frame[:8], "little"), int.from_bytes(frame[8:16], "little")
        inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + packed], max_output_size=size)
        messages = msgspec.msgpack.decode(inner)["messages"]
        for m in messages:
            props = m.get("props") or {}
            if "label" in props and "uuid" in m and "value" in m:  # inputs only (a folder may share a label)
                self.labels[props["label"]] = m["uuid"]
            for key in _TEXT_KEYS:
                if key in props:
                    self.contents[m["uuid"]] = props[key]
            if "value" in m and "uuid" in m:
                self.values[m["uuid"]] = m["value"]
            if m.get("type") == "GuiUpdateMessage":
                updates = m.get("updates", {})
                for key in _TEXT_KEYS:
                    if key in updates:
                        self.contents[m["uuid"]] = updates[key]
                if "value" in updates:
                    self.values[m["uuid"]] = updates["value"]
        return messages

    def wait_for(self, predicate, timeout: float | None = None) -> float:
        """Receive until ``predicate(self)`` holds; returns the seconds it took. Raises TimeoutError."""
        start = time.perf_counter()
        deadline = start + (self.timeout if timeout is None else timeout)
        while not predicate(self):
            left = deadline - time.perf_counter()
            if left <= 0:
                raise TimeoutError("the app did not answer in time")
            self._receive(left)
        return time.perf_counter() - start

    def set_value(self, label: str, value) -> None:
        """Move the GUI element with this label (a slider, a checkbox, a text box) to ``value``."""
        self._send("GuiUpdateMessage", uuid=self.labels[label], updates={"value": value})

    def click(self, label: str) -> None:
        self._send("GuiUpdateMessage", uuid=self.labels[label], updates={"value": True})

    def markdown_containing(self, text: str) -> list[str]:
        return [c for c in self.contents.values() if text in c]

    def close(self) -> None:
        self.socket.close()
