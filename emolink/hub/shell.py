"""The hub's I/O shell for one connection: an ``asyncio.Protocol`` that only moves bytes.

It owns the transport. The HTTP request is parsed by websockets' public sans-I/O
``ServerProtocol`` (``receive_data``, ``events_received``, ``accept``, ``send_response``,
``data_to_send``), which also builds the 101 (``httphead`` checks the head first); after it,
frames are read by ``wsframe``, one at a time, each turned into an event for the connection's
``Session``, whose actions the shell carries out. One shortcut: a read that is exactly one whole
small binary frame (a POINT, most often) has its two header bytes checked here and its payload
read by ``wsframe.small_point`` (``Session.point``, proven equal to the table's way by
test_session.py). Reading stops at the frame that condemns the connection.

Closing well (websockets' sans-I/O guide, and nginx's lingering close): the close frame is
written, the write side is half-closed, and the shell keeps reading and discarding — a few KiB
parsed for the peer's close frame, the rest unparsed, bounded in bytes and time — until the
peer's close frame or FIN. Closing with unread input would make the kernel answer RST, and the
peer would lose its unread ERROR and close frame. The socket is closed once the peer has
acknowledged everything queued for it; a peer that has not by the close timeout (it stopped
reading) is reset, as every abort is (SO_LINGER 0): a socket closed with bytes queued for a
shut window would sit in the kernel's FIN-WAIT-1 for minutes, offering them.

Buffers are bounded whatever fills them: the HTTP head (``MAX_REQUEST_BYTES``), the frame reader
(one read and one frame past it: reading pauses while a read's frames wait their turn, at most
``MAX_FRAMES_PER_READ`` a turn of the loop), and the bytes queued for the peer, checked on every
message written (a keepalive ping and the close frame are not checked: each is a few bytes, once).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
import struct
import sys
import time
from dataclasses import dataclass
from typing import Protocol, cast

from websockets.http11 import Request, Response
from websockets.server import ServerProtocol

from ..protocol import MAX_CLIENT_MESSAGE_BYTES
from . import httphead as hh
from . import wsframe as wf
from .events import (
    Abandon,
    Abort,
    Action,
    Admit,
    Broken,
    Close,
    Event,
    Failure,
    Forward,
    Fragment,
    Lost,
    Notify,
    Overflow,
    PeerClose,
    PingIn,
    Pong,
    PongIn,
    Received,
    Refused,
    Restart,
    Send,
    SendShared,
    StartTimer,
)
from .limits import MAX_FRAMES_PER_READ
from .link import TCP_INFO_BYTES, TCPI_BYTES_ACKED, LinkMeter, link_sample
from .session import Session, State

try:                                    # the kernel's send queue, where the platform tells it
    import fcntl
    import termios
except ImportError:                     # pragma: no cover - not POSIX
    fcntl = termios = None              # type: ignore[assignment]
TCP_INFO: int | None = getattr(socket, "TCP_INFO", None) if fcntl is not None else None

log = logging.getLogger("emolink.hub")
# websockets logs the request line at debug level, and a request line can carry a token: its
# logger stays at WARNING whatever the hub's level, so no token reaches the log.
HANDSHAKE_LOG = logging.getLogger("emolink.hub.handshake")
HANDSHAKE_LOG.setLevel(logging.WARNING)

MAX_REQUEST_BYTES = hh.MAX_HEAD_BYTES  # an HTTP request head: httphead checks it, and its rules
LINGER_PARSE_BYTES = 4096       # parsed for the peer's close frame after ours; the rest unparsed
LINGER_MAX_BYTES = 1 << 20      # discarded while lingering before the socket is dropped
FLUSH_POLL_S = 0.1              # a close waiting for its queue to drain looks this often
CLOSE_EXTENSIONS = 4            # close timeouts more for a peer still acknowledging bytes
_LINGER_RESET = struct.pack("ii", 1, 0)     # SO_LINGER on, 0 s: close() resets
_LIVE = (State.CONNECTED, State.ADMITTING, State.JOINED)
_PONG, _FRAGMENT = PongIn(), Fragment()     # no fields: one of each serves every frame
# A head httphead passed and websockets did not turn into a request (only if websockets is
# configured stricter than its defaults, WEBSOCKETS_MAX_NUM_HEADERS for one).
_UNPARSED = hh.Refusal(400, "bad request: the handshake parser refused the head").response()


def busy(why: str) -> bytes:
    """An HTTP 503 that says why, ready to write."""
    return hh.raw_response(503, why)



class ShellHost(Protocol):
    """What a connection's shell needs of the hub."""

    def accept(self, conn: Conn, address: str) -> str | None: ...
    def request(self, conn: Conn, request: Request) -> Response | None: ...
    def handshake(self) -> ServerProtocol: ...
    def handshake_done(self, conn: Conn) -> None: ...
    def opened(self, conn: Conn, request: Request) -> Session: ...
    def closed(self, conn: Conn) -> None: ...
    def admit(self, conn: Conn, action: Admit) -> None: ...
    def abandon(self, action: Abandon) -> None: ...
    def notify(self, conn: int, event: Event) -> None: ...
    def forward(self, action: Forward) -> None: ...


@dataclass(frozen=True)
class Limits:
    """The transport's bounds (from the hub's configuration)."""

    handshake_timeout: float
    close_timeout: float
    max_write_buffer: int
    socket_send_buffer: int
    max_backlog: float = 0.5
    tick_hz: float = 20.0


class Conn(asyncio.Protocol):
    """One TCP connection: HTTP, then websocket frames for its session. ``hot_path`` False
    sends every read the general way (tests compare the two on the same streams)."""

    hot_path = True

    def __init__(self, host: ShellHost, limits: Limits, conn_id: int) -> None:
        self.host, self.limits, self.id = host, limits, conn_id
        self.transport: asyncio.Transport | None = None
        self.session: Session | None = None
        self.address = ""
        self.allowance = 0                  # the largest message the hub queued for this peer
        self.last_heard = time.monotonic()  # when the peer last sent anything (keepalive)
        self.ping_sent: float | None = None       # a keepalive ping is out since then ...
        self.ping_mark = 0                        # ... delivered once acked bytes pass this
        self.ping_delivered: float | None = None
        self.written_total = 0                    # every byte handed to the transport
        self.meter = LinkMeter(limits.max_backlog, limits.tick_hz)
        self._sock: socket.socket | None = None
        self._head = hh.HeadReader()
        self._reader = wf.FrameReader(MAX_CLIENT_MESSAGE_BYTES)
        self._messages = wf.Messages(MAX_CLIENT_MESSAGE_BYTES)
        self._between = True                # no partial frame buffered, no fragmented message open
        self._paused = False                # reading paused: frames of a read wait their turn
        self._timers: list[asyncio.TimerHandle] = []
        self._lingered = 0
        self._answered = False              # an HTTP answer is out: the rest is discarded
        self._write_closed = False          # our close frame (or HTTP answer) is the last write
        self._deadline_set = False          # the close's timeout is running
        self._close_acked: int | None = None    # bytes acknowledged at its last look
        self._extensions = 0
        self._gone = False

    # -- the transport's callbacks ---------------------------------------------------------------

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport = cast(asyncio.Transport, transport)  # uvloop's too
        peer = transport.get_extra_info("peername")
        self.address = str(peer[0]) if isinstance(peer, tuple) and peer else "?"
        refused = self.host.accept(self, self.address)
        if refused == "":
            self._drop(abort=True)          # O(1): a flood is not answered
            return
        if refused is not None:             # over a limit: said at once, before the request
            self._answered = True
            self._respond_raw(busy(refused))
            return
        sock = self._sock = transport.get_extra_info("socket")
        if sock is not None and self.limits.socket_send_buffer:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF,
                                self.limits.socket_send_buffer)
        self._later(self.limits.handshake_timeout, self._handshake_timeout)

    def data_received(self, data: bytes) -> None:
        self.last_heard = now = time.monotonic()
        if self.ping_sent is not None:
            self.ping_sent = self.ping_delivered = None
        session = self.session
        n = len(data)
        # The hot path: one whole small binary frame (a POINT, most often) in one read, between
        # frames (nothing of an earlier frame buffered, no fragmented message open).
        if (self.hot_path and session is not None and session.state is State.JOINED
                and self._between and 6 < n < 132 and data[0] == 0x82
                and data[1] == 0x80 | (n - 6)):
            q = wf.small_point(data)
            if q is not None:
                actions = session.point(q, now)
            else:
                actions = session.receive(Received(wf.unmask(data[6:], data[2:6])), now)
            if actions:
                self._act(actions)
            return
        if session is None:
            if self._answered:
                self._discard(data)
            else:
                self._http(data)
        elif session.state in _LIVE:
            self._frames(data, session)
        elif session.state is State.CLOSING:
            self._linger(data)

    def eof_received(self) -> bool | None:
        session = self.session
        if session is not None and session.state in _LIVE:
            self._act(session.receive(Lost(), time.monotonic()))
        self._drop(abort=False)
        return True                         # the shell closes it, once what is queued is out

    def connection_lost(self, exc: Exception | None) -> None:
        self._gone = True
        for timer in self._timers:
            timer.cancel()
        self._timers.clear()
        session = self.session
        if session is not None and session.state is not State.CLOSED:
            self._act(session.receive(Lost(), time.monotonic()))
        self.host.closed(self)

    # -- HTTP ------------------------------------------------------------------------------------

    def _http(self, data: bytes) -> None:
        verdict = self._head.feed(data)     # only a head that broke no rule goes to websockets
        if verdict is None:
            return
        if isinstance(verdict, hh.Refusal):
            self._respond_raw(verdict.response())
            return
        head, rest = verdict.head, verdict.rest
        self._head = hh.HeadReader()
        proto = self.host.handshake()
        proto.receive_data(head)
        events = proto.events_received()
        if not events or not isinstance(events[0], Request):
            self._respond_raw(_UNPARSED)
            return
        request = events[0]
        try:
            answer = self.host.request(self, request)
        except Exception:
            log.exception("internal error answering a request")
            answer = proto.reject(500, "internal error")
        if answer is None:
            answer = proto.accept(request)
        proto.send_response(answer)
        self._write(b"".join(proto.data_to_send()))
        self.host.handshake_done(self)
        if answer.status_code != 101:
            self._write_closed = True
            self._finish_http()
            return
        self.session = session = self.host.opened(self, request)
        self._act(session.start())
        if rest:
            self._frames(rest, session)

    def _respond_raw(self, response: bytes) -> None:
        self._write(response)
        self.host.handshake_done(self)
        self._finish_http()

    def _finish_http(self) -> None:
        """An HTTP answer is out: half-close and discard until the peer's FIN (or the timeout),
        so a pipelined request does not turn our answer into a reset."""
        self._head = hh.HeadReader()
        self._answered = True
        self._half_close()

    def _discard(self, data: bytes) -> None:
        self._lingered += len(data)
        if self._lingered > LINGER_MAX_BYTES:
            self._drop(abort=True)

    def _handshake_timeout(self) -> None:
        if self.session is None:
            self._drop(abort=True)

    # -- frames ----------------------------------------------------------------------------------

    def _frames(self, data: bytes, session: Session) -> None:
        """Handle the frames of a read, at most ``MAX_FRAMES_PER_READ`` at a time: past that,
        reading pauses and the rest waits for the loop's next turn (other connections first),
        so a read of thousands of small frames cannot hold the loop."""
        reader = self._reader
        if data:
            reader.feed(data)
        now = time.monotonic()
        self._between = False               # until this read is parsed, whatever happens in it
        budget = MAX_FRAMES_PER_READ
        while session.state in _LIVE:
            if not budget:
                self._pause()
                return
            try:
                frame = reader.next()
                if frame is None:
                    break
                budget -= 1
                event = self._event_of(frame)
            except wf.FrameError as exc:
                event = Broken(exc.code, exc.reason)
            if event is not None:
                self._act(session.receive(event, now))
        self._between = not reader.buffered and not self._messages.open
        self._resume()
        if session.state is State.CLOSING and reader.buffered:
            self._linger(b"")

    def _pause(self) -> None:
        """Stop reading until the loop's next turn, which takes on the frames buffered."""
        t = self.transport
        if t is None or self._gone:
            return
        if not self._paused:
            self._paused = True
            with contextlib.suppress(RuntimeError):
                t.pause_reading()
        asyncio.get_running_loop().call_soon(self._more)

    def _more(self) -> None:
        session = self.session
        if self._gone or session is None:
            return
        if session.state in _LIVE:
            self._frames(b"", session)          # pauses again, or reads on
        else:
            self._resume()
            if session.state is State.CLOSING:
                self._linger(b"")

    def _resume(self) -> None:
        if self._paused:
            self._paused = False
            t = self.transport
            if t is not None and not self._gone:
                with contextlib.suppress(RuntimeError):
                    t.resume_reading()

    def _event_of(self, frame: wf.WsFrame) -> Event | None:
        op = frame.opcode
        if op == wf.OP_BINARY and frame.fin:
            kind, payload = self._messages.take(frame)
            return Received(frame.payload) if kind == wf.MESSAGE else Refused(str(payload))
        if op == wf.OP_PING:
            return PingIn(frame.payload)
        if op == wf.OP_PONG:
            self.ping_sent = None
            return _PONG
        if op == wf.OP_CLOSE:
            code, reason = wf.parse_close(frame.payload)
            return PeerClose(code, reason)
        kind, payload = self._messages.take(frame)
        if kind == wf.REFUSED:
            return Refused(str(payload))
        return _FRAGMENT if op == wf.OP_CONT else None

    def _linger(self, data: bytes) -> None:
        """After our close frame: look for the peer's in the first few KiB, drop the rest
        unparsed (what condemned a connection costs nothing more, however much it sent)."""
        self._lingered += len(data)
        if self._lingered > LINGER_MAX_BYTES:
            self._drop(abort=True)
            return
        reader = self._reader
        if reader.buffered + len(data) > LINGER_PARSE_BYTES:
            reader.clear()                   # past the parsing budget: wait for FIN, unparsed
            return
        if data:
            reader.feed(data)
        with contextlib.suppress(wf.FrameError):
            while (frame := reader.next()) is not None:
                if frame.opcode == wf.OP_CLOSE:
                    self._drop(abort=False)
                    return

    # -- actions ---------------------------------------------------------------------------------

    def feed(self, event: Event) -> None:
        """Hand ``event`` (from the hub: a tick, a drain, another connection) to the session."""
        session = self.session
        if session is not None:
            self._act(session.receive(event, time.monotonic()))

    def _act(self, actions: list[Action]) -> None:
        for action in actions:
            match action:
                case Send(data=data):
                    self.send(data)
                case SendShared(body=body, tail=tail):
                    self.send_shared(body, tail)
                case Close():
                    self._close(action)
                case Abort():
                    self._drop(abort=True)
                case StartTimer(event=event, delay=delay):
                    self._later(delay, self.feed, event)
                case Pong(payload=payload):
                    self._write(wf.encode(wf.OP_PONG, payload))
                    self._check_buffer()
                case Notify(conn=conn, event=event):
                    self.host.notify(conn, event)
                case Admit():
                    self.host.admit(self, action)
                case Abandon():
                    self.host.abandon(action)
                case Forward():
                    self.host.forward(action)
                case Failure(error=error, where=where):
                    log.error("%s", where, exc_info=error)

    def send(self, data: bytes, frame: bytes | None = None) -> None:
        """Queue one binary message (no await); the peer's queue is bounded here. ``frame``:
        ``data`` already framed (a tick frames a message once for all its viewers)."""
        if self._write_closed:
            return
        if len(data) > self.allowance:
            self.allowance = len(data)
        if frame is None:
            frame = wf.encode_binary(data)
        self._write(frame)
        self.meter.sent(len(frame))
        self._check_buffer()

    def send_shared(self, body: bytes, tail: bytes) -> None:
        """Queue the message ``body + tail`` without copying ``body``: it is written as it is,
        so every viewer that joins in a tick queues the same snapshot buffer."""
        if self._write_closed:
            return
        n = len(body) + len(tail)
        self.allowance = max(self.allowance, n)
        head = wf.header(wf.OP_BINARY, n)
        for part in (head, body, tail):
            self._write(part)
        self.meter.sent(len(head) + n)
        self._check_buffer()

    def sample_link(self, now: float) -> None:
        """Read the socket's counters into the link meter (Linux; elsewhere nothing)."""
        sock = self._sock
        if sock is None or TCP_INFO is None or self._gone:
            return
        try:
            info = sock.getsockopt(socket.IPPROTO_TCP, TCP_INFO, TCP_INFO_BYTES)
            queued = fcntl.ioctl(sock.fileno(), termios.TIOCOUTQ, b"\0\0\0\0")
        except (OSError, ValueError, AttributeError):
            self._sock = None
            return
        if len(info) < TCPI_BYTES_ACKED.stop:
            self._sock = None
            return
        self.meter.sample(link_sample(now, info, int.from_bytes(queued, sys.byteorder),
                                      self.buffered(), sock.family == socket.AF_INET6))

    def link_due(self) -> bool:
        """Whether the link is worth reading (``sample_link``) now: bytes in flight or queued
        in our buffer, or enough written since its last reading (``LinkMeter.due``)."""
        if self._sock is None or TCP_INFO is None or self._gone:
            return False
        return self.meter.due() or self.buffered() > 0

    def blocked(self, now: float, limit: int) -> bool:
        """Whether what is queued for the peer is over ``limit`` bytes of ours, or would take
        the link more than its backlog bound to drain."""
        queued = self.buffered()
        if queued > limit:
            self.meter.held_back = True
            return True
        return self.meter.blocked(queued, now)

    def abort(self) -> None:
        """Drop the transport now, and whatever is queued for it."""
        self._drop(abort=True)

    def restart(self) -> bool:
        """A drain: a websocket is closed with 1012 through its session (it leaves its room at
        once); a connection still in its handshake is cut. False if it was closing already."""
        session = self.session
        if session is None:
            self.abort()
            return False
        if session.state not in _LIVE:
            return False
        self.feed(Restart())
        return True

    def ping(self) -> None:
        """A keepalive ping (the hub's sweep decides when)."""
        self.ping_sent = time.monotonic()
        self._write(wf.encode(wf.OP_PING, b""))
        self.ping_mark = self.written_total

    def unanswered(self, now: float, timeout: float, dead_after: float) -> bool:
        """Whether the keepalive ping went unanswered: ``timeout`` seconds after the peer's
        kernel acknowledged it (a ping behind a slow link's backlog is not late), or no
        progress at all for ``dead_after``. Without the kernel's counters: ``timeout`` after
        it was sent."""
        if self.ping_sent is None:
            return False
        meter = self.meter
        if self._sock is None or meter.last is None:
            return now - self.ping_sent > timeout
        if self.ping_delivered is None and meter.last.acked >= self.ping_mark:
            self.ping_delivered = now
        if self.ping_delivered is not None:
            return now - self.ping_delivered > timeout
        return not meter.progressing(now, self.last_heard, dead_after)

    def buffered(self) -> int:
        """Bytes queued for the peer in our transport."""
        t = self.transport
        return t.get_write_buffer_size() if t is not None and not self._gone else 0

    def _check_buffer(self) -> None:
        t = self.transport
        if (t is not None and not self._write_closed
                and t.get_write_buffer_size() > self.limits.max_write_buffer + self.allowance):
            session = self.session
            if session is not None and session.state is not State.CLOSED:
                self._act(session.receive(Overflow(), time.monotonic()))
            else:
                self._drop(abort=True)

    def _close(self, action: Close) -> None:
        self._write(wf.encode(wf.OP_CLOSE, wf.close_payload(action.code, action.reason)))
        self._write_closed = True
        if action.peer_closed:
            self._drop(abort=False)           # the peer closed first: close once flushed
            return
        self._half_close()

    def _half_close(self) -> None:
        self._write_closed = True
        t = self.transport
        if t is None or self._gone:
            return
        if t.can_write_eof():
            with contextlib.suppress(OSError, RuntimeError):
                t.write_eof()
        self._close_by_deadline()

    def _close_by_deadline(self) -> None:
        """Bound the close: ``close_timeout`` from now (once; a few more for a peer still
        taking its bytes), the socket goes whatever the peer does."""
        if not self._deadline_set:
            self._deadline_set = True
            self._close_acked = self._acked()
            self._later(self.limits.close_timeout, self._expire)

    def _expire(self) -> None:
        """The close timed out. What the peer has not taken is not handed to the kernel to
        keep offering (a closed socket with bytes queued for a shut window sits in FIN-WAIT-1
        for minutes): with bytes still queued it is reset, unless the peer acknowledged some
        since the last look (a slow link still taking its close frame: slow is not dead, up
        to ``CLOSE_EXTENSIONS`` more timeouts); with none queued, closed."""
        if not self._queued():
            t = self.transport
            if t is not None and not self._gone:
                t.close()
            return
        acked, before = self._acked(), self._close_acked
        if acked is not None and before is not None and acked > before \
                and self._extensions < CLOSE_EXTENSIONS:
            self._close_acked, self._extensions = acked, self._extensions + 1
            self._later(self.limits.close_timeout, self._expire)
            return
        self._reset()

    def _acked(self) -> int | None:
        """Bytes the peer has acknowledged (``tcpi_bytes_acked``), where the platform says."""
        sock = self._sock
        if sock is None or TCP_INFO is None or self._gone:
            return None
        try:
            info = sock.getsockopt(socket.IPPROTO_TCP, TCP_INFO, TCP_INFO_BYTES)
        except (OSError, ValueError, AttributeError):
            return None
        if len(info) < TCPI_BYTES_ACKED.stop:
            return None
        return int.from_bytes(info[TCPI_BYTES_ACKED], sys.byteorder)

    def _flush_then_close(self) -> None:
        """Close once everything queued (ours and the kernel's) is acknowledged, within the
        close's deadline (then ``_expire`` decides)."""
        t = self.transport
        if t is None or self._gone or t.is_closing():
            return
        self._close_by_deadline()
        if not self._queued():
            t.close()
        else:
            self._later(FLUSH_POLL_S, self._flush_then_close)

    def _queued(self) -> int:
        """Bytes queued for the peer and not acknowledged: our buffer and the kernel's send
        queue (where the platform tells it; else ours alone)."""
        queued = self.buffered()
        sock = self._sock
        if sock is not None and fcntl is not None and not self._gone:
            try:
                kernel = fcntl.ioctl(sock.fileno(), termios.TIOCOUTQ, b"\0\0\0\0")
                queued += int.from_bytes(kernel, sys.byteorder)
            except (OSError, ValueError, AttributeError):
                pass
        return queued

    def _reset(self) -> None:
        """Drop the connection with a TCP reset (SO_LINGER 0): our buffer and the kernel's
        queue are discarded, nothing lingers in FIN-WAIT-1."""
        t = self.transport
        if t is None or self._gone:
            return
        sock = t.get_extra_info("socket")
        if sock is not None:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, _LINGER_RESET)
        t.abort()

    # -- plumbing --------------------------------------------------------------------------------

    def _write(self, data: bytes) -> None:
        t = self.transport
        if t is not None and not self._write_closed and not t.is_closing():
            t.write(data)
            self.written_total += len(data)

    def _drop(self, abort: bool) -> None:
        """``abort``: reset now; else close once what is queued is out (bounded in time)."""
        if abort:
            self._reset()
        else:
            self._flush_then_close()

    def _later(self, delay: float, callback: object, *args: object) -> None:
        if self._gone:
            return
        loop = asyncio.get_running_loop()
        self._timers.append(loop.call_later(delay, callback, *args))  # type: ignore[arg-type]
