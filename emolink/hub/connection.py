"""The hub's websocket connection: websockets' own parser, messages dispatched synchronously.

websockets parses every frame (there is no second frame scanner beside it). Instead of queueing
messages for ``recv()`` in the handler task, which costs most of the hub's CPU for 4-byte points,
``process_event`` hands each complete binary message straight to the connection's ``Session``, in
order, on the event loop. Events that arrive before the session is attached (bytes pipelined
with the upgrade request) wait in a short bounded list.

The transport-level guards live here too, because they must hold whatever fills the buffers:

* the write buffer: a connection whose outgoing buffer passes ``MAX_WRITE_BUFFER`` plus the
  largest message the hub itself queued for it is aborted (pongs to a peer that never reads
  would otherwise grow it without bound);
* pings from the peer are rate limited (``PING_RATE_HZ``, ``PING_BURST``);
* once condemned, a connection costs O(1) per read: its bytes are dropped unparsed, nothing is
  answered, and the transport is aborted if the close handshake is not done in
  ``CLOSE_TIMEOUT_S``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Protocol

from websockets.asyncio.server import ServerConnection
from websockets.frames import Frame, Opcode
from websockets.protocol import Event, State

from ..protocol import ErrorMsg
from .config import CLOSE_TIMEOUT_S, MAX_EARLY_EVENTS, MAX_WRITE_BUFFER
from .limits import PING_BURST, PING_RATE_HZ, TokenBucket

log = logging.getLogger("emolink.hub")


class MessageSink(Protocol):
    """What a connection feeds: the per-connection session (``hub.session.Session``)."""

    def message(self, data: bytes) -> None: ...
    def invalid(self, why: str) -> None: ...
    def flooded(self, why: str) -> None: ...
    def lost(self) -> None: ...
    def close(self, code: int, reason: str, last: ErrorMsg | None = None) -> None: ...
    def abort(self) -> None: ...


class HubConnection(ServerConnection):
    """A server connection that dispatches messages to a session and bounds its buffers."""

    sink: MessageSink | None = None
    condemned = False
    allowance = 0                        # the largest message the hub queued for this peer
    _early: list[Frame] | None = None
    _abort_timer: asyncio.TimerHandle | None = None
    _pings: TokenBucket | None = None
    ping_rate = PING_RATE_HZ             # the hub sets its configured limits
    ping_burst = PING_BURST

    # -- events in -------------------------------------------------------------------------------

    def data_received(self, data: bytes) -> None:
        if self.condemned:
            return                       # O(1): not parsed, not answered
        super().data_received(data)
        self.check_write_buffer()

    def process_event(self, event: Event) -> None:
        if not isinstance(event, Frame):
            super().process_event(event)     # the handshake request
            return
        if self.condemned:
            return
        if event.opcode is Opcode.PING:      # websockets has queued the pong already
            self._ping()
            return
        if event.opcode is Opcode.PONG:
            super().process_event(event)    # keepalive bookkeeping
            return
        if event.opcode not in (Opcode.BINARY, Opcode.TEXT, Opcode.CONT):
            return                           # CLOSE: websockets has handled it
        sink = self.sink
        if sink is None:
            early = self._early if self._early is not None else []
            self._early = early
            early.append(event)
            if len(early) > MAX_EARLY_EVENTS:
                self.abort()
            return
        self._dispatch(sink, event)

    def _dispatch(self, sink: MessageSink, frame: Frame) -> None:
        try:
            self._dispatch_frame(sink, frame)
        except Exception:      # the session catches its own; this is the last safety net
            log.exception("internal error dispatching a message")
            self.abort()

    def _dispatch_frame(self, sink: MessageSink, frame: Frame) -> None:
        # One message is one frame (protocol.md): a fragmented message is refused once and its
        # continuation frames are dropped.
        if frame.opcode is Opcode.CONT:
            return
        if not frame.fin:
            sink.invalid("a message must be one unfragmented frame")
        elif frame.opcode is Opcode.TEXT:
            sink.invalid("messages must be binary frames")
        else:
            sink.message(bytes(frame.data))

    def attach(self, sink: MessageSink) -> None:
        """Start dispatching to ``sink``, first the events that arrived before it."""
        self.sink = sink
        early, self._early = self._early or [], None
        for frame in early:
            if self.condemned:
                break
            self._dispatch(sink, frame)

    def _ping(self) -> None:
        bucket = self._pings
        if bucket is None:
            bucket = self._pings = TokenBucket(self.ping_rate, self.ping_burst, limit=0)
        if not bucket.take(self.loop.time()):
            if self.sink is not None:
                self.sink.flooded("too many pings")
            else:
                self.abort()

    def connection_lost(self, exc: Exception | None) -> None:
        super().connection_lost(exc)
        if self._abort_timer is not None:
            self._abort_timer.cancel()
        self._release()

    def _release(self) -> None:
        sink, self.sink = self.sink, None
        if sink is not None:
            sink.lost()

    # -- bytes out -------------------------------------------------------------------------------

    def write_message(self, data: bytes) -> None:
        """Queue one binary message now (no await, like websockets' ``broadcast``)."""
        if self.condemned or self.protocol.state is not State.OPEN:
            return
        if len(data) > self.allowance:
            self.allowance = len(data)
        self.protocol.send_binary(data)
        self.send_data()
        self.check_write_buffer()

    def check_write_buffer(self) -> None:
        transport = self.transport
        if transport is not None and (transport.get_write_buffer_size()
                                      > MAX_WRITE_BUFFER + self.allowance):
            self.abort()

    def condemn(self, code: int, reason: str, last: bytes | None = None) -> None:
        """Close: ``last`` (an ERROR) and the close frame go out, then nothing more is read or
        answered. The socket closes as soon as they are flushed (we read nothing more, so
        waiting for the peer's close frame would only hold the socket), and is aborted if
        they are not flushed in ``CLOSE_TIMEOUT_S`` (a peer that does not read)."""
        if self.condemned:
            return
        if last is not None:
            self.write_message(last)
        self.condemned = True
        if self.protocol.state is State.OPEN:
            with contextlib.suppress(Exception):
                self.protocol.send_close(code, reason)
                self.send_data()
        self.recv_messages.close()
        if self.transport is not None:
            self.transport.close()
        self._abort_timer = self.loop.call_later(CLOSE_TIMEOUT_S, self.abort)

    def abort(self) -> None:
        """Drop the connection now, and whatever is queued for it."""
        self.condemned = True
        if self.transport is not None:
            self.transport.abort()
        self._release()                   # leave the room now, not at connection_lost
