"""The hub's log lines: text for people, or one JSON object per line for a log shipper.

Hub events carry their fields as ``extra`` (``fields("join", room, pid)``), so the JSON form
has them as keys: ``time`` (UTC, ISO 8601), ``level``, ``event``, ``room``, ``id``, ``reason``,
plus ``name`` (only when names are logged), ``message`` (the text line) and the event's own
numbers (``data``). Points are never logged.
"""

from __future__ import annotations

import json
import logging
import sys
from datetime import UTC, datetime
from typing import Any

TEXT_FORMAT = "%(asctime)s %(name)s %(message)s"


def fields(event: str, room: str | None = None, pid: int | None = None,
           reason: str | None = None, name: str | None = None,
           **data: Any) -> dict[str, Any]:
    """The ``extra`` of a hub log call: the event's name and what it is about."""
    out: dict[str, Any] = {"event": event, "room": room, "pid": pid, "reason": reason}
    if name is not None:
        out["participant"] = name
    if data:
        out["data"] = data
    return out


class JsonFormatter(logging.Formatter):
    """One JSON object per record, on one line."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(
                timespec="milliseconds"),
            "level": record.levelname.lower(),
            "event": getattr(record, "event", None) or "log",
            "room": getattr(record, "room", None),
            "id": getattr(record, "pid", None),
            "reason": getattr(record, "reason", None),
        }
        name = getattr(record, "participant", None)
        if name is not None:
            out["name"] = name
        data = getattr(record, "data", None)
        if isinstance(data, dict):
            out.update({k: v for k, v in data.items() if k not in out})
        out["logger"] = record.name
        out["message"] = record.getMessage()
        if record.exc_info:
            out["exception"] = self.formatException(record.exc_info)
        return json.dumps(out, ensure_ascii=False, default=str)


def setup_hub_logging(log_format: str = "text", level: int = logging.INFO) -> None:
    """Log to stderr as text or JSON lines (``log_format``), ``level`` and up (the command's
    ``--log-level``, ``-v``, ``-q``)."""
    handler = logging.StreamHandler(sys.stderr)
    if log_format == "json":
        handler.setFormatter(JsonFormatter())
    else:
        handler.setFormatter(logging.Formatter(TEXT_FORMAT))
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level)
