"""Paging a large room (protocol.md, *Subscriptions*): which seats the grid window shows, what
it subscribes to (the page and a page either side), and which rows of its table are the page's.
Pure: no I/O, the clock passed in; the twin of the page's ``emolink/web/static/pager.js``.

A room of at most ``LARGE_ROOM`` participants is shown whole, as before (no SUBSCRIBE). Past it
(the table's size, or a SUMMARY: the hub sends one to a viewer that never subscribed once the
room is past its full-view limit) the grid pages. The table holds the whole room until a
SUBSCRIBE takes effect: the hub answers one with its group's FULL frame at the next tick, so the
first FULL frame after a SUBSCRIBE (not the snapshot that follows WELCOME) starts the new window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..protocol import MAX_WINDOW, Subscribe

LARGE_ROOM = 300            # past this many participants the grid pages
SMALL_ROOM = 240            # and shows the whole room again under this many
RESUBSCRIBE_S = 0.25        # at most 4 SUBSCRIBEs a second (the hub takes 5)
RETRY_S = 2.0               # a SUBSCRIBE unanswered this long is sent again
PAGE_RADIUS_PX = 28.0       # a page's faces' radius, pixels
WHOLE = 1 << 30             # the count of the window "the whole room"


def seat_key(name: str, pid: int) -> tuple[str, str, int]:
    """A participant's place in the seat order (the hub's): case fold, name, id."""
    return (name.casefold(), name, pid)


@dataclass(frozen=True, slots=True)
class Window:
    offset: int
    count: int


class Pager:
    """The page of a grid: ``offset`` and ``size`` seats (``cols`` a row) of ``total``."""

    def __init__(self) -> None:
        self.paged = False
        self.offset = 0
        self.size = 1
        self.cols = 1
        self.total = 0
        self.quiet = 0
        self.held = Window(0, WHOLE)
        self.pending: tuple[Window, float] | None = None
        self.last_sent = float("-inf")
        self.snapshot_due = True
        self.subscribed = False
        self.moves = 0

    def connected(self, resent: Subscribe | None, now: float) -> None:
        """A WELCOME: the table holds the whole room again; ``resent`` is the subscription the
        Receiver sends again after it (the hub answers it with a FULL frame)."""
        self.held = Window(0, WHOLE)
        self.snapshot_due = True
        self.subscribed = resent is not None
        self.pending = (Window(resent.offset, resent.count), now) if resent else None

    def full_frame(self) -> None:
        """A FULL frame: the join's snapshot, or the answer to the SUBSCRIBE in flight."""
        if self.snapshot_due:
            self.snapshot_due = False
        elif self.pending is not None:
            self.held, self.pending = self.pending[0], None

    def set_total(self, total: int, quiet: int | None = None, from_summary: bool = False
                  ) -> bool:
        """The room's size (the table's, or a SUMMARY's); whether paging turned on or off."""
        self.total = total
        self.quiet = self.quiet if quiet is None else quiet
        was = self.paged
        if not self.paged and total > LARGE_ROOM:
            self.paged = True
        elif self.paged and from_summary and total < SMALL_ROOM:
            self.paged = False
        self.clamp()
        return was != self.paged

    def set_size(self, size: int, cols: int) -> bool:
        """The window's page: ``size`` seats, ``cols`` a row; whether it changed."""
        size, cols = max(1, min(size, MAX_WINDOW)), max(1, min(cols, size))
        changed = (size, cols) != (self.size, self.cols)
        self.size, self.cols = size, cols
        self.clamp()
        return changed

    def last_offset(self) -> int:
        return max(0, self.total - self.size)

    def clamp(self) -> None:
        self.offset = max(0, min(self.offset, self.last_offset())) if self.paged else 0

    def move(self, key: str, rows: int = 0) -> bool:
        """``PageDown``, ``PageUp``, ``Home``, ``End``, or ``rows`` rows; whether it moved."""
        if not self.paged:
            return False
        before = self.offset
        steps = {"PageDown": self.offset + self.size, "PageUp": self.offset - self.size,
                 "Home": 0, "End": self.last_offset()}
        self.offset = steps.get(key, self.offset + rows * self.cols)
        self.clamp()
        self.moves += self.offset != before
        return self.offset != before

    def want(self) -> Window:
        """The page and a page either side (at most MAX_WINDOW); not paged: the whole room."""
        if not self.paged:
            return Window(0, MAX_WINDOW)
        margin = max(0, min(self.size, (MAX_WINDOW - self.size) // 2))
        return Window(max(0, self.offset - margin), min(MAX_WINDOW, self.size + 2 * margin))

    def due(self, now: float) -> Subscribe | None:
        """The SUBSCRIBE to send now, or None (none needed, one in flight, or too soon)."""
        if self.settled():
            return None
        if self.pending is not None and now - self.pending[1] < RETRY_S:
            return None
        if now - self.last_sent < RESUBSCRIBE_S:
            return None
        w = self.want()
        return Subscribe(w.offset, w.count)

    def sent(self, sub: Subscribe, now: float) -> None:
        self.pending = (Window(sub.offset, sub.count), now)
        self.last_sent = now
        self.subscribed = True

    def settled(self) -> bool:
        """Whether the hub has (or is getting) what the page wants."""
        if not self.paged and not self.subscribed:
            return True
        return (self.pending[0] if self.pending else self.held) == self.want()

    def page(self, ids: list[int], names: list[str]) -> tuple[list[int], list[int]]:
        """The rows of a table (``ids``/``names``) on the page, in seat order, and each one's
        cell; not paged: every row in seat order, cell by cell."""
        order = sorted(range(len(ids)), key=lambda i: seat_key(names[i], ids[i]))
        if not self.paged:
            return order, list(range(len(order)))
        rows, slots = [], []
        for k, row in enumerate(order):
            slot = self.held.offset + k - self.offset
            if 0 <= slot < self.size:
                rows.append(row)
                slots.append(slot)
        return rows, slots

    def words(self) -> str:
        """"faces 31 to 60 of 10,000" (seats from 1), or "" when not paged."""
        if not self.paged:
            return ""
        if not self.total:
            return "no faces yet"
        last = min(self.total, self.offset + self.size)
        return f"faces {self.offset + 1:,} to {last:,} of {self.total:,}"


def page_shape(width: float, height: float, radius: float, label_px: float) -> tuple[int, int]:
    """Columns and rows of faces of at least ``radius`` px (``label_px`` under each)."""
    return (max(1, int(width * 0.45 // radius)),
            max(1, int(height // (radius / 0.45 + label_px))))


def page_layout(cols: int, rows: int, width: float, height: float, label_px: float = 0.0,
                top_px: float = 0.0) -> NDArray[np.float32]:
    """Centres and radii ``(cols * rows, 3)`` of the page's cells, as ``grid_layout``'s."""
    avail_h = max(height - top_px, 1.0)
    cell_w, cell_h = width / cols, avail_h / rows
    radius = max(0.45 * min(cell_w, cell_h - label_px), 1.0)
    i = np.arange(cols * rows)
    out = np.empty((cols * rows, 3), dtype=np.float32)
    out[:, 0] = (i % cols + 0.5) * cell_w
    out[:, 1] = avail_h - (i // cols) * cell_h - (cell_h - label_px) / 2.0
    out[:, 2] = radius
    return out
