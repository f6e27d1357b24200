"""The hub's websocket connection class, with a fast path for small binary messages."""

from __future__ import annotations

from collections.abc import Callable

from websockets.asyncio.server import ServerConnection
from websockets.frames import apply_mask  # type: ignore[attr-defined]
from websockets.protocol import Event, State


class HubConnection(ServerConnection):
    """A server connection with a fast path for the hub's stream of small binary messages.

    websockets queues every message for ``recv()`` in the handler task, and parses frames in a
    generator; for 4-byte points that is most of the hub's CPU. Once the connection has joined
    (``on_message`` is set), a chunk of complete, unfragmented, masked binary frames under 126
    bytes is unmasked and handed to ``on_message`` right here. Anything else (control frames,
    text, longer or fragmented frames, a frame split across reads) goes to websockets unchanged,
    in order; ``_tail`` remembers a frame left incomplete so the fast path only ever starts on a
    frame boundary.
    """

    on_message: Callable[[bytes | str], None] | None = None
    _tail = b""

    def data_received(self, data: bytes) -> None:
        handler = self.on_message
        if (handler is None or self._tail or self.protocol.state is not State.OPEN
                or self.protocol.current_size is not None):
            self._slow(data)
            return
        at, end = 0, len(data)
        while at + 6 <= end:
            n = data[at + 1] ^ 0x80               # masked, so the top bit must be set
            if data[at] != 0x82 or n >= 126 or at + 6 + n > end:
                break
            handler(apply_mask(data[at + 6:at + 6 + n], data[at + 2:at + 6]))
            at += 6 + n
        if at < end:
            self._slow(data[at:])

    def _slow(self, data: bytes) -> None:
        """Give ``data`` to websockets, and note whether it ends inside a frame."""
        if self.protocol.state is State.OPEN:     # after that the fast path never resumes
            self._tail = frame_remainder(self._tail + data)
        super().data_received(data)

    def process_event(self, event: Event) -> None:
        # Fragmented or otherwise slow-path messages still reach on_message, via the queue.
        super().process_event(event)


def frame_remainder(data: bytes) -> bytes:
    """The trailing bytes of ``data`` that do not complete a client frame (empty at a boundary)."""
    at, end = 0, len(data)
    while at < end:
        if end - at < 2:
            return data[at:]
        n = data[at + 1] & 0x7F
        head = 2 + (2 if n == 126 else 8 if n == 127 else 0) + (4 if data[at + 1] & 0x80 else 0)
        if end - at < head:
            return data[at:]
        if n == 126:
            n = int.from_bytes(data[at + 2:at + 4], "big")
        elif n == 127:
            n = int.from_bytes(data[at + 2:at + 10], "big")
        if end - at < head + n:
            return data[at:]
        at += head + n
    return b""
