"""The recording format: an MCAP file of the hub's own messages, msgpack-encoded.

Four schemaless channels, ``message_encoding = "msgpack"``, each message exactly the bytes the
hub sent (protocol.md), ``log_time`` the receive time in ns since the Unix epoch:

| topic | message | when |
|---|---|---|
| ``/emolink/welcome`` | WELCOME | each (re)connection: a new epoch means a restarted hub |
| ``/emolink/model`` | MODEL (the room's weights) | after each WELCOME |
| ``/emolink/frame`` | FRAME | every frame received |
| ``/emolink/entered`` | ENTERED (when each participant entered its region) | after the snapshot |

Metadata ``emolink`` holds the room, the hub URL and whether names were pseudonymised. Chunks are
zstd-compressed and closed at least every ``FLUSH_S`` seconds, so a recorder killed with SIGKILL
leaves every chunk but the open one readable; ``read_recording`` reads up to the first damaged
record.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, Any

from ..errors import EmolinkError, ProtocolError
from ..protocol import Entered, Frame, ModelMsg, Welcome, parse_hub

TOPIC_WELCOME = "/emolink/welcome"
TOPIC_MODEL = "/emolink/model"
TOPIC_FRAME = "/emolink/frame"
TOPIC_ENTERED = "/emolink/entered"
TOPICS = (TOPIC_WELCOME, TOPIC_MODEL, TOPIC_FRAME, TOPIC_ENTERED)
ENCODING = "msgpack"
PROFILE = "emolink"
CHUNK_BYTES = 256 * 1024   # close a chunk when it holds this much (before compression)
FLUSH_S = 1.0              # ... or when it is this old: a SIGKILL loses at most this much


class RecordingError(EmolinkError):
    """A recording cannot be written or read."""


def _mcap() -> Any:
    try:
        import mcap.writer
    except ImportError:
        raise RecordingError("recording needs the mcap package: pip install "
                             "'emolink[record]'") from None
    return mcap


class Pseudonyms:
    """Stable pseudonyms ``P001``, ``P002``, ... by order of first appearance of a name."""

    def __init__(self) -> None:
        self.of: dict[str, str] = {}

    def __call__(self, name: str) -> str:
        if name not in self.of:
            self.of[name] = f"P{len(self.of) + 1:03d}"
        return self.of[name]

    def frame(self, frame: Frame) -> Frame:
        """The frame with every joining name replaced by its pseudonym."""
        if not frame.joins:
            return frame
        return replace(frame, joins=tuple((pid, self(name)) for pid, name in frame.joins))


class RecordingWriter:
    """Writes hub messages to an MCAP file; ``add(data, t_ns)`` per message, ``close()`` last."""

    def __init__(self, path: str | Path, metadata: dict[str, str] | None = None,
                 anonymise: bool = False, chunk_bytes: int = CHUNK_BYTES,
                 flush_s: float = FLUSH_S) -> None:
        mcap = _mcap()
        from mcap.writer import CompressionType, Writer

        del mcap
        self.path = Path(path)
        self._file: IO[bytes] = open(self.path, "wb")      # noqa: SIM115 - closed in close()
        self.writer: Any = Writer(self._file, chunk_size=chunk_bytes,
                             compression=CompressionType.ZSTD)
        self.writer.start(profile=PROFILE, library="emolink")
        self.channels = {t: self.writer.register_channel(t, ENCODING, 0) for t in TOPICS}
        self.writer.add_metadata("emolink", {**(metadata or {}),
                                             "anonymised": "yes" if anonymise else "no"})
        self.pseudonyms = Pseudonyms() if anonymise else None
        self.flush_s = flush_s
        self._last_flush = time.monotonic()
        self._dims: int | None = None
        self.messages = 0
        self.frames = 0
        self.closed = False

    def add(self, data: bytes, t_ns: int | None = None) -> None:
        """Record one hub message (WELCOME, MODEL, FRAME or ENTERED; others are ignored)."""
        t_ns = time.time_ns() if t_ns is None else t_ns
        msg = parse_hub(data, self._dims)
        if isinstance(msg, Welcome):
            self._dims, topic = msg.dims, TOPIC_WELCOME
        elif isinstance(msg, ModelMsg):
            topic = TOPIC_MODEL
        elif isinstance(msg, Entered):
            topic = TOPIC_ENTERED
        elif isinstance(msg, Frame):
            topic = TOPIC_FRAME
            self.frames += 1
            if self.pseudonyms is not None and msg.joins:
                data = self.pseudonyms.frame(msg).serialize()
        else:
            return
        self.writer.add_message(self.channels[topic], t_ns, data, t_ns, self.messages)
        self.messages += 1
        self.maybe_flush()

    def maybe_flush(self, now: float | None = None) -> None:
        """Close the open chunk if it is ``flush_s`` old (call it now and then when idle)."""
        now = time.monotonic() if now is None else now
        if now - self._last_flush >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        self.writer.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.writer.finish()
            self._file.close()


@dataclass
class Recording:
    """What a recording holds, in order: ``messages`` are (t seconds since the Unix epoch,
    message) with message a Welcome, ModelMsg or Frame; ``complete`` is False for a file cut
    short (a killed recorder)."""

    messages: list[tuple[float, Welcome | ModelMsg | Frame | Entered]] = field(
        default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)
    complete: bool = False

    def frames(self) -> Iterator[tuple[float, Frame]]:
        for t, m in self.messages:
            if isinstance(m, Frame):
                yield t, m

    @property
    def epochs(self) -> list[int]:
        return [m.epoch for _, m in self.messages if isinstance(m, Welcome)]

    @property
    def model(self) -> ModelMsg | None:
        return next((m for _, m in reversed(self.messages) if isinstance(m, ModelMsg)), None)

    @property
    def dims(self) -> int:
        return next((m.dims for _, m in self.messages if isinstance(m, Welcome)), 2)

    @property
    def span(self) -> tuple[float, float]:
        if not self.messages:
            return (0.0, 0.0)
        return (self.messages[0][0], self.messages[-1][0])


def read_recording(path: str | Path) -> Recording:
    """Read every message up to the end, or up to the first damaged record of a cut file."""
    _mcap()
    from mcap.exceptions import McapError
    from mcap.records import Channel, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader

    rec = Recording()
    topics: dict[int, str] = {}
    dims: int | None = None
    try:
        with open(path, "rb") as f:
            try:
                for record in StreamReader(f, record_size_limit=64 << 20).records:
                    if isinstance(record, Channel):
                        topics[record.id] = record.topic
                    elif isinstance(record, Metadata) and record.name == "emolink":
                        rec.metadata.update(record.metadata)
                    elif isinstance(record, Message) and topics.get(record.channel_id) in TOPICS:
                        msg = parse_hub(record.data, dims)
                        if isinstance(msg, Welcome):
                            dims = msg.dims
                        if isinstance(msg, Welcome | ModelMsg | Frame | Entered):
                            rec.messages.append((record.log_time / 1e9, msg))
                    elif isinstance(record, Footer):
                        rec.complete = True
            except (McapError, EOFError, ValueError, struct.error, ProtocolError) as exc:
                if not rec.messages and not rec.metadata:
                    raise RecordingError(f"{path}: not a readable recording ({exc})") from None
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read ({exc.strerror})") from None
    return rec
