"""An HTTP/1.1 request head checked before websockets parses it (RFC 9112 sections 2-5), pure:
bytes in, a verdict out.

``HeadReader`` is fed what the socket read. It checks each line of the head once, when its LF
arrives, and the head as a whole against ``MAX_HEAD_BYTES``; it returns ``None`` while it needs
more, a ``Head`` (the head's bytes, and what came after them in the same read) once the blank
line ends a head that broke no rule, or a ``Refusal`` (a status and a fixed reason, never the
peer's bytes) at the first rule broken. Lines are checked in order and each line's bytes in
order; a line is judged when its LF arrives, or, if the head passes ``MAX_HEAD_BYTES`` first, as
far as it goes; nothing past the first ``MAX_HEAD_BYTES`` bytes is looked at. So the verdict
depends on the bytes, never on how they were split into reads.

The rules, and the answer each gets:

- the request line is ``GET SP request-target SP HTTP/1.1``, single spaces: another method is a
  405 (``Allow: GET``), another ``HTTP/x.y`` a 505, anything else a 400;
- the request target is visible ASCII, at most ``MAX_TARGET_BYTES``, else 414 (RFC 9112 3);
- each header line is ``name ":" value``: the name a token with nothing between it and the colon,
  the value HTAB, SP, visible ASCII or obs-text (RFC 9110 5.5); a line starting with whitespace
  (obsolete folding, RFC 9112 5.2) is refused;
- at most ``MAX_FIELDS`` header lines, and the head, request line to blank line with every CRLF,
  at most ``MAX_HEAD_BYTES``: 431 beyond either (the target's 414 comes first when the request
  line is what is too long);
- a CR is allowed only right before an LF, and every LF needs its CR (RFC 9112 2.2);
- no body: a ``Transfer-Encoding``, or a ``Content-Length`` other than 0, is a 400.

These are at least as strict as websockets' own parser (``Request.parse``: GET and HTTP/1.1 only
in websockets 14, the token and value grammars, at most 128 headers and 8192 bytes a line by
default, its documented ``WEBSOCKETS_MAX_NUM_HEADERS`` and ``WEBSOCKETS_MAX_LINE_LENGTH``), so a
head this module passes is one websockets turns into a request; ``tests/test_http_head.py`` checks
that on random heads.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from http import HTTPStatus

MAX_HEAD_BYTES = 8192     # the request line, the header lines and the blank line, CRLFs included
MAX_TARGET_BYTES = 4096   # the request target (path and query); a token is at most 1024 bytes
MAX_FIELDS = 100          # header lines; websockets accepts 128 (WEBSOCKETS_MAX_NUM_HEADERS)
MAX_METHOD_BYTES = 16     # a longer method is no method the hub serves

CR, SP, HTAB, COLON = 0x0D, 0x20, 0x09, 0x3A
_TOKEN = re.compile(rb"[-!#$%&'*+.^_`|~0-9A-Za-z]*")           # RFC 9110 5.6.2 tchar
_TARGET = re.compile(rb"[\x21-\x7e]*")                          # visible ASCII
_VALUE = re.compile(rb"[\t\x20-\x7e\x80-\xff]*")               # RFC 9110 5.5 field-value bytes
_VERSION = b"HTTP/1.1"
_PHRASES = {400: "Bad Request", 405: "Method Not Allowed", 414: "URI Too Long",
            431: "Request Header Fields Too Large", 505: "HTTP Version Not Supported"}


TEXT = "text/plain; charset=utf-8"


def response_fields(body: bytes, content_type: str = TEXT,
                    extra: Sequence[tuple[str, str]] = ()) -> list[tuple[str, str]]:
    """The header fields of every response the hub makes itself (a refusal here, a 503 from
    the shell, the ops endpoints' answers): it closes the connection and is never cached."""
    return [("Content-Type", content_type), ("Content-Length", str(len(body))),
            ("Cache-Control", "no-store"), ("Connection", "close"), *extra]


def raw_response(status: int, text: str, extra: Sequence[tuple[str, str]] = ()) -> bytes:
    """A whole plain-text response with ``response_fields``, ready to write (before the
    websockets handshake has a request to answer)."""
    body = text.encode() + b"\n"
    fields = "".join(f"{k}: {v}\r\n" for k, v in response_fields(body, extra=extra))
    return f"HTTP/1.1 {status} {HTTPStatus(status).phrase}\r\n{fields}\r\n".encode() + body


@dataclass(frozen=True, slots=True)
class Head:
    """A head that broke no rule: its bytes through the blank line, and the bytes after it."""

    head: bytes
    rest: bytes


@dataclass(frozen=True, slots=True)
class Refusal:
    """The answer to a head that broke a rule; ``reason`` names the rule."""

    status: int
    reason: str

    def __post_init__(self) -> None:
        if self.status not in _PHRASES or not self.reason.isascii():
            raise ValueError(f"not a refusal this module sends: {self.status} {self.reason!r}")

    def response(self) -> bytes:
        """The whole HTTP response, ready to write; the connection closes after it."""
        return raw_response(self.status, self.reason,
                            [("Allow", "GET")] if self.status == 405 else [])


# Every refusal there is: a fixed set, so a reason can label a metric.
BARE_CR = Refusal(400, "bad request: a bare CR (a CR must be followed by LF; RFC 9112 2.2)")
BARE_LF = Refusal(400, "bad request: a bare LF (lines end with CRLF; RFC 9112 2.2)")
BAD_REQUEST_LINE = Refusal(400, "bad request: the request line is not "
                                "'GET SP request-target SP HTTP/1.1' (RFC 9112 3)")
BAD_TARGET = Refusal(400, "bad request: the request target has a byte that is not visible "
                          "ASCII (RFC 9112 3.2)")
BAD_VERSION = Refusal(400, "bad request: the HTTP version is not HTTP/1.1 (RFC 9112 2.3)")
FOLDED = Refusal(400, "bad request: a header line starts with whitespace (obsolete line "
                      "folding; RFC 9112 5.2)")
SPACE_BEFORE_COLON = Refusal(400, "bad request: whitespace between a header field's name and "
                                  "its colon (RFC 9112 5.1)")
BAD_FIELD_NAME = Refusal(400, "bad request: a header line without a colon, or a field name that "
                              "is not a token (RFC 9110 5.1)")
BAD_FIELD_VALUE = Refusal(400, "bad request: a control character in a header field value "
                               "(RFC 9110 5.5)")
BODY = Refusal(400, "bad request: the hub takes no request body (Transfer-Encoding, or "
                    "Content-Length other than 0)")
NO_HOST = Refusal(400, "bad request: no Host header (RFC 9112 3.2)")
NOT_GET = Refusal(405, "only GET is served")
TARGET_TOO_LONG = Refusal(414, f"the request target is over {MAX_TARGET_BYTES} bytes")
TOO_MANY_FIELDS = Refusal(431, f"more than {MAX_FIELDS} header fields")
HEAD_TOO_LONG = Refusal(431, f"the request head is over {MAX_HEAD_BYTES} bytes")
NOT_HTTP_11 = Refusal(505, "only HTTP/1.1 is served")


def _bad(byte: int, otherwise: Refusal) -> Refusal:
    return BARE_CR if byte == CR else otherwise


def _run(pattern: re.Pattern[bytes], line: bytes, pos: int) -> int:
    """Where the run of ``pattern``'s bytes starting at ``pos`` ends."""
    m = pattern.match(line, pos)
    return pos if m is None else m.end()


def _version(text: bytes, complete: bool) -> Refusal | None:
    """``HTTP/DIGIT.DIGIT``, checked byte by byte so that a prefix is judged as the whole is."""
    for i, byte in enumerate(text):
        if i >= 8 or (byte != _VERSION[i] if i != 5 and i != 7 else not 0x30 <= byte <= 0x39):
            return _bad(byte, BAD_VERSION)
    if not complete:
        return None
    if len(text) < 8:
        return BAD_VERSION
    return None if text == _VERSION else NOT_HTTP_11


def request_line(line: bytes, complete: bool = True) -> Refusal | None:
    """The first rule ``line`` (without its CRLF) breaks. With ``complete`` false, ``line`` is
    the start of a request line, and only what its bytes so far decide is said."""
    m = _run(_TOKEN, line, 0)
    if m > MAX_METHOD_BYTES:
        return NOT_GET
    if m == len(line):
        return BAD_REQUEST_LINE if complete else None
    if line[m] != SP:
        return _bad(line[m], BAD_REQUEST_LINE)
    if m == 0:
        return BAD_REQUEST_LINE
    if line[:m] != b"GET":
        return NOT_GET
    start = m + 1
    end = _run(_TARGET, line, start)
    if end - start > MAX_TARGET_BYTES:
        return TARGET_TOO_LONG
    if end == len(line):
        return BAD_REQUEST_LINE if complete else None
    if line[end] != SP:
        return _bad(line[end], BAD_TARGET)
    if end == start:
        return BAD_REQUEST_LINE                # two spaces: an empty target
    return _version(line[end + 1:], complete)


def field_line(line: bytes, complete: bool = True) -> Refusal | None:
    """The first rule a header line (without its CRLF, not empty) breaks. With ``complete``
    false, only what its bytes so far decide."""
    if line[0] in (SP, HTAB):
        return FOLDED
    n = _run(_TOKEN, line, 0)
    if n == len(line):
        return BAD_FIELD_NAME if complete else None
    if line[n] != COLON:
        if n and line[n] in (SP, HTAB):
            return SPACE_BEFORE_COLON
        return _bad(line[n], BAD_FIELD_NAME)
    if n == 0:
        return BAD_FIELD_NAME
    v = _run(_VALUE, line, n + 1)
    if v < len(line):
        return _bad(line[v], BAD_FIELD_VALUE)
    if complete:
        name = line[:n].lower()
        if name == b"transfer-encoding" or (
                name == b"content-length" and line[n + 1:].strip(b" \t") != b"0"):
            return BODY
    return None


class HeadReader:
    """Checks a request head as it arrives: feed it each read until it returns a verdict.

    It holds at most ``MAX_HEAD_BYTES`` plus the last read, and checks each line once, when its
    LF arrives (or, once the head is over the limit, the line it was in).
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._line = 0          # where the line being read starts
        self._searched = 0      # no LF between _line and here
        self._lines = 0         # lines checked: the request line, then header lines
        self._fields = 0
        self._host = False      # a Host field was seen (RFC 9112 3.2: a MUST)

    def feed(self, data: bytes) -> Head | Refusal | None:
        buf = self._buf
        buf += data
        while (lf := buf.find(b"\n", max(self._line, self._searched), MAX_HEAD_BYTES)) >= 0:
            start, self._line = self._line, lf + 1
            if lf == start or buf[lf - 1] != CR:          # an LF without its CR
                return self._check(bytes(buf[start:lf]), False) or BARE_LF
            line = bytes(buf[start:lf - 1])
            if not line and self._lines:
                if not self._host:
                    return NO_HOST
                return Head(bytes(buf[:lf + 1]), bytes(buf[lf + 1:]))
            if refusal := self._check(line, True):
                return refusal
            self._lines += 1
        self._searched = len(buf)
        if len(buf) <= MAX_HEAD_BYTES:
            return None
        # Over the limit: the line it was in is judged as far as it goes (a CR at its end may
        # have been the start of its CRLF), then the limit itself.
        line = bytes(buf[self._line:MAX_HEAD_BYTES]).removesuffix(b"\r")
        return self._check(line, False) or HEAD_TOO_LONG

    def _check(self, line: bytes, complete: bool) -> Refusal | None:
        """The first rule ``line`` (without its CRLF) breaks, as the head's next line."""
        if not self._lines:
            return request_line(line, complete)
        if not line:
            return None                 # an LF without CR, or the blank line cut by the limit
        self._fields += 1
        if self._fields > MAX_FIELDS:
            return TOO_MANY_FIELDS
        refusal = field_line(line, complete)
        if refusal is None and complete and line[:5].lower() == b"host:":
            self._host = True
        return refusal
