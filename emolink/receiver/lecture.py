"""The desktop viewer in a large room (protocol.md, *Subscriptions*): the network thread's
events for the pager, the page's subscription, and the overview drawn from the hub's SUMMARY.

``LectureLink`` lives on both threads: the Receiver's callbacks (network thread) only append to
a deque; the window's thread drains it in ``update``, feeds the ``Pager`` and sends the
SUBSCRIBE it asks for on the network's loop. ``SummaryTracker`` is a ``MoodTracker`` that, while
given a SUMMARY, summarises it instead of the table: the overview (``emolink.mood.overview``)
draws it unchanged, with no dots, so a room of 10,000 costs the window what one of 30 does.
"""

from __future__ import annotations

import asyncio
import collections
import logging
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..mood import MoodSummary, MoodTracker
from ..mood.regions import Regions
from ..protocol import SUMMARY_GRID, Frame, Subscribe, Summary, dequantise
from .pager import WHOLE, Pager

if TYPE_CHECKING:
    from .client import Receiver

log = logging.getLogger("emolink.viewer")


def mood_summary(hub: Summary, regions: Regions, t: float) -> MoodSummary:
    """The hub's SUMMARY as a ``MoodSummary`` in ``regions``' order (matched by label): counts,
    shares, the mean, and the 8 x 8 grid as the density (row 0 at y = -1, as density_grid's)."""
    k = hub.participants - hub.quiet
    counts = np.array([hub.counts[hub.labels.index(label)] if label in hub.labels else 0
                       for label in regions.labels], dtype=np.int64)
    shares = counts / k if k else np.zeros(len(regions))
    mean = dequantise(hub.mean).astype(np.float64) if k else np.zeros(len(hub.mean))
    grid = np.frombuffer(hub.grid, dtype=np.uint8).reshape(SUMMARY_GRID, SUMMARY_GRID)
    total = float(grid.sum())
    density = grid / total if total else np.zeros(grid.shape)
    return MoodSummary(t, regions.labels, hub.participants, k, counts, shares, mean, density)


class SummaryTracker(MoodTracker):
    """A ``MoodTracker`` that summarises ``hub`` (a SUMMARY) instead of the table while set."""

    hub: Summary | None = None

    def update(self, points: NDArray[np.floating], stale: NDArray[np.bool_],
               t: float | None = None, *rest: Any, **options: Any) -> MoodSummary:
        """``MoodTracker.update`` (its further arguments passed on), or the SUMMARY's."""
        if self.hub is None:
            return super().update(points, stale, t, *rest, **options)
        now = self.clock() if t is None else t
        summary = mood_summary(self.hub, self.regions, now)
        self.fired = self.monitor.update(summary, *rest, **options)
        summary = replace(summary, alerts=tuple(r.region for r in self.monitor.active))
        if summary.n_active:
            self.history.add(now, summary.mean)
        self.latest = summary
        return summary


def lecture_overview(dims: int = 2) -> Any:
    """The viewer's overview, ``make_overview``'s (looked up on its module when called), with
    its tracker made a ``SummaryTracker`` of the same regions, rules and clock."""
    from ..mood import overview

    made = overview.make_overview(dims=dims)
    t = made.tracker
    made.tracker = SummaryTracker(t.regions, t.monitor.rules, t.clock)
    return made


class LectureLink:
    """The pager of a grid window and the events it needs from the Receiver."""

    def __init__(self) -> None:
        self.pager = Pager()
        self.events: collections.deque[tuple[str, Any]] = collections.deque(maxlen=10_000)
        self.summary: Summary | None = None
        self._welcome: object = None
        self.receiver: Receiver | None = None
        self.loop: asyncio.AbstractEventLoop | None = None
        self.subscribes = 0
        self.turned = False         # paging turned on or off: said once the page is seated

    # -- the network thread: callbacks only append ---------------------------------------------

    def on_frame(self, frame: Frame, now: float) -> None:
        r = self.receiver
        if r is not None and r.welcome is not self._welcome:
            self._welcome = r.welcome
            self.events.append(("welcome", r.subscription))
        if frame.full:
            self.events.append(("full", None))

    def on_summary(self, summary: Summary) -> None:
        self.events.append(("summary", summary))

    # -- the window's thread -------------------------------------------------------------------

    def update(self, now: float, table_size: int) -> bool:
        """Drain the events, send what the pager asks; whether the page's seating changed."""
        p, changed, turned = self.pager, False, False
        while self.events:
            kind, arg = self.events.popleft()
            changed |= kind != "summary"
            if kind == "welcome":
                p.connected(arg, now)
            elif kind == "full":
                p.full_frame()
            else:
                self.summary = arg
                turned |= p.set_total(arg.participants, arg.quiet, from_summary=True)
        if not p.paged and p.held.count == WHOLE:
            turned |= p.set_total(table_size)
        self.turned |= turned
        self.send(now)
        return changed or turned

    def seated(self) -> None:
        """The window seated the page: say so if paging just turned on or off."""
        if self.turned:
            self.turned = False
            log.info("paged: %s", self.pager.words() if self.pager.paged else "the whole room")

    def send(self, now: float) -> None:
        sub = self.pager.due(now)
        if sub is None or self.receiver is None or self.loop is None:
            return
        asyncio.run_coroutine_threadsafe(self._subscribe(sub), self.loop)
        self.pager.sent(sub, now)
        self.subscribes += 1

    async def _subscribe(self, sub: Subscribe) -> None:
        assert self.receiver is not None
        await self.receiver.subscribe(sub)

    def move(self, key: str, rows: int, now: float) -> bool:
        """A page key (or the wheel's ``rows``) in the window; whether the page moved."""
        if not self.pager.move(key, rows):
            return False
        log.info("page: %s", self.pager.words())
        self.send(now)
        return True

    def words(self) -> str:
        """The status line's part: "1,200 participants, 3 quiet  |  faces 1 to 150 of 1,200"."""
        p = self.pager
        return f"{p.total:,} participants, {p.quiet:,} quiet  |  {p.words()}" if p.paged else ""
