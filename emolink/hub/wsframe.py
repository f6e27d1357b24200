"""WebSocket framing after the handshake (RFC 6455 section 5), server side, pure: bytes in, frames
out, and frames to bytes. The only frame parser the hub has.

``FrameReader`` is a pull parser: the shell feeds what it read and takes one frame at a time with
``next()``, so it can stop the moment a frame condemns the connection — nothing past that frame is
parsed. Limits are checked from the header, before a payload is read. Every violation raises
``FrameError`` with the close code it calls for (1002 protocol error, 1007 invalid UTF-8 in a
text or close frame, 1009 too large).
"""

from __future__ import annotations

import codecs
from dataclasses import dataclass

OP_CONT, OP_TEXT, OP_BINARY = 0x0, 0x1, 0x2
OP_CLOSE, OP_PING, OP_PONG = 0x8, 0x9, 0xA
DATA_OPCODES = frozenset((OP_CONT, OP_TEXT, OP_BINARY))
CONTROL_OPCODES = frozenset((OP_CLOSE, OP_PING, OP_PONG))
MAX_CONTROL_PAYLOAD = 125

CLOSE_NORMAL = 1000
CLOSE_PROTOCOL_ERROR = 1002
CLOSE_NO_STATUS = 1005          # never sent: a close frame without a code
CLOSE_INVALID_DATA = 1007
CLOSE_TOO_BIG = 1009
# Close codes a peer may send (RFC 6455 section 7.4): 1000-1003, 1007-1011, 1012-1014 and the
# registered/private range 3000-4999. 1004-1006 and 1015 must never appear on the wire.
_PEER_CODES = frozenset((1000, 1001, 1002, 1003, 1007, 1008, 1009, 1010, 1011, 1012, 1013, 1014))


class FrameError(Exception):
    """The peer broke the framing rules; ``code`` is the close code to answer with."""

    def __init__(self, code: int, reason: str) -> None:
        super().__init__(reason)
        self.code = code
        self.reason = reason


@dataclass(frozen=True, slots=True)
class WsFrame:
    """One frame from the peer, payload unmasked."""

    opcode: int
    fin: bool
    payload: bytes


class FrameReader:
    """Frames out of a byte stream from a client (every client frame is masked).

    The buffer holds at most one incomplete frame past what ``next()`` has returned, so it is
    bounded by ``max_size`` plus a header whatever the peer sends.
    """

    def __init__(self, max_size: int) -> None:
        self.max_size = max_size
        self._buf = bytearray()
        self._pos = 0

    def feed(self, data: bytes) -> None:
        if self._pos:
            del self._buf[:self._pos]      # compact once per read, not once per frame
            self._pos = 0
        self._buf += data

    def clear(self) -> None:
        """Drop what is buffered, unparsed."""
        self._buf, self._pos = bytearray(), 0

    @property
    def buffered(self) -> int:
        """Bytes fed and not yet returned as frames."""
        return len(self._buf) - self._pos

    def next(self) -> WsFrame | None:
        """The next complete frame, or None until more bytes are fed."""
        buf, pos = self._buf, self._pos
        have = len(buf) - pos
        if have < 2:
            return None
        b0, b1 = buf[pos], buf[pos + 1]
        if b0 & 0x70:
            raise FrameError(CLOSE_PROTOCOL_ERROR, "reserved bits set (no extension is in use)")
        if not b1 & 0x80:
            raise FrameError(CLOSE_PROTOCOL_ERROR, "client frames must be masked")
        opcode, fin, length = b0 & 0x0F, bool(b0 & 0x80), b1 & 0x7F
        head = 6
        if length == 126:
            if have < 4:
                return None
            length, head = int.from_bytes(buf[pos + 2:pos + 4], "big"), 8
        elif length == 127:
            if have < 10:
                return None
            length, head = int.from_bytes(buf[pos + 2:pos + 10], "big"), 14
        _check_header(opcode, fin, length, self.max_size)
        end = pos + head + length
        if len(buf) < end:
            return None
        self._pos = end
        return WsFrame(opcode, fin, unmask(bytes(buf[end - length:end]),
                                           bytes(buf[pos + head - 4:pos + head])))


def _check_header(opcode: int, fin: bool, length: int, max_size: int) -> None:
    if opcode in CONTROL_OPCODES:
        if length > MAX_CONTROL_PAYLOAD or not fin:
            raise FrameError(CLOSE_PROTOCOL_ERROR, "control frames are short and unfragmented")
    elif opcode not in DATA_OPCODES:
        raise FrameError(CLOSE_PROTOCOL_ERROR, f"unknown opcode {opcode}")
    elif length > max_size:
        raise FrameError(CLOSE_TOO_BIG, f"frame of {length} bytes exceeds {max_size}")


def unmask(payload: bytes, mask: bytes) -> bytes:
    """XOR ``payload`` with the repeating 4-byte ``mask`` (one big-integer XOR, no byte loop)."""
    n = len(payload)
    if not n:
        return payload
    key = (mask * ((n >> 2) + 1))[:n]
    return (int.from_bytes(payload, "little") ^ int.from_bytes(key, "little")).to_bytes(n, "little")


def small_point(frame: bytes) -> bytes | None:
    """The coordinates of ``frame``, one whole masked client frame with a 7-bit length (7
    bytes or more), if its payload is a POINT of 2 or 3 coordinates (``c4 <n> q...``: a frame
    of 10 or 11 bytes); else None. The hub's hot path: the header bytes are unmasked and
    checked on their own, no payload copy is made."""
    n = len(frame)
    if frame[6] ^ frame[2] != 0xC4:
        return None
    if n == 10 and frame[7] ^ frame[3] == 2:
        return bytes((frame[8] ^ frame[4], frame[9] ^ frame[5]))
    if n == 11 and frame[7] ^ frame[3] == 3:
        return bytes((frame[8] ^ frame[4], frame[9] ^ frame[5], frame[10] ^ frame[2]))
    return None


def header(opcode: int, n: int) -> bytes:
    """The header of an unmasked, final server frame of ``n`` payload bytes."""
    if n < 126:
        return bytes((0x80 | opcode, n))
    if n < 65536:
        return bytes((0x80 | opcode, 126)) + n.to_bytes(2, "big")
    return bytes((0x80 | opcode, 127)) + n.to_bytes(8, "big")


def encode(opcode: int, payload: bytes) -> bytes:
    """One unmasked, final server frame."""
    return header(opcode, len(payload)) + payload


def encode_binary(payload: bytes) -> bytes:
    return encode(OP_BINARY, payload)


def close_payload(code: int, reason: str) -> bytes:
    """A close frame's payload: the code and the reason, cut to fit 125 bytes at a character."""
    data = reason.encode()[:MAX_CONTROL_PAYLOAD - 2]
    return code.to_bytes(2, "big") + data.decode(errors="ignore").encode()


def parse_close(payload: bytes) -> tuple[int, str]:
    """A peer's close frame -> (code, reason); 1005 for an empty one."""
    if not payload:
        return CLOSE_NO_STATUS, ""
    if len(payload) == 1:
        raise FrameError(CLOSE_PROTOCOL_ERROR, "a close frame payload of one byte")
    code = int.from_bytes(payload[:2], "big")
    if code not in _PEER_CODES and not 3000 <= code <= 4999:
        raise FrameError(CLOSE_PROTOCOL_ERROR, f"close code {code} is not allowed")
    try:
        reason = payload[2:].decode()
    except UnicodeDecodeError:
        raise FrameError(CLOSE_INVALID_DATA, "close reason is not UTF-8") from None
    return code, reason


class TextCheck:
    """Incremental UTF-8 validation of one (possibly fragmented) text message (RFC 6455 8.1:
    invalid UTF-8 fails the connection with 1007)."""

    def __init__(self) -> None:
        self._decoder = codecs.getincrementaldecoder("utf-8")()

    def feed(self, payload: bytes, fin: bool) -> None:
        try:
            self._decoder.decode(payload, final=fin)
        except UnicodeDecodeError:
            raise FrameError(CLOSE_INVALID_DATA, "text frame is not valid UTF-8") from None


MESSAGE, REFUSED, NOTHING = "message", "refused", "nothing"


class Messages:
    """Data frames -> messages. One message is one binary frame (protocol.md); a text message
    or a fragmented one is refused once (its continuation frames come to nothing), and a text
    message's UTF-8 is still checked to its end, as RFC 6455 requires. A fragmented message
    is held to the size limit of a whole one: the fragment that takes it past ``max_size``
    bytes fails the connection with 1009 (its bytes are not kept, but each costs a parse)."""

    def __init__(self, max_size: int = 1 << 62) -> None:
        self.max_size = max_size
        self.open = False               # inside a fragmented message
        self.size = 0                   # its bytes so far
        self._text: TextCheck | None = None

    def take(self, frame: WsFrame) -> tuple[str, bytes | str]:
        """(MESSAGE, payload), (REFUSED, why) or (NOTHING, b"")."""
        op = frame.opcode
        if op == OP_BINARY and frame.fin and not self.open:
            return MESSAGE, frame.payload
        if op == OP_CONT:
            if not self.open:
                raise FrameError(CLOSE_PROTOCOL_ERROR, "a continuation frame with no message")
            self.size += len(frame.payload)
            if self.size > self.max_size:
                raise FrameError(CLOSE_TOO_BIG, "a fragmented message over the size limit")
            if self._text is not None:
                self._text.feed(frame.payload, frame.fin)
            if frame.fin:
                self.open, self._text = False, None
            return NOTHING, b""
        if self.open:
            raise FrameError(CLOSE_PROTOCOL_ERROR, "a new message inside a fragmented one")
        if op == OP_TEXT:
            check = TextCheck()
            check.feed(frame.payload, frame.fin)
            if not frame.fin:
                self.open, self._text, self.size = True, check, len(frame.payload)
            return REFUSED, "messages must be binary frames"
        self.open, self.size = True, len(frame.payload)     # a binary frame without fin
        return REFUSED, "a message must be one unfragmented frame"
