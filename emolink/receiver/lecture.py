"""The desktop viewer in a large room (protocol.md, *Subscriptions*): the network thread's
events for the pager, the page's subscription, and the overview drawn from the hub's SUMMARY.

``LectureLink`` lives on both threads: the Receiver's callbacks (network thread) only append to
a deque; the window's thread drains it in ``update``, feeds the ``Pager`` and sends the
SUBSCRIBE it asks for on the network's loop. ``SummaryTracker`` is a ``MoodTracker`` that, while
given a SUMMARY, summarises it instead of the table: the overview (``emolink.receiver.moodpanel``)
draws it unchanged, with no dots, so a room of 10,000 costs the window what one of 30 does.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import math
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..i18n import Translator, isolate, translator
from ..mood import AlertRule, MoodSummary, MoodTracker
from ..mood.regions import Regions
from ..mood.stats import summarise
from ..protocol import SUMMARY_GRID, Entered, Frame, Members, Subscribe, Summary, dequantise
from .entries import EntryClock
from .pager import WHOLE, Pager

if TYPE_CHECKING:
    from .client import Receiver

log = logging.getLogger("emolink.viewer")

MEMBERS_PAGE = 30           # a region's names listed at a time (MEMBERS, a large room)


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
    """A ``MoodTracker`` that summarises ``hub`` (a SUMMARY) instead of the table while set.

    With ``entries`` (the hub's ENTERED and the points seen since) and ``ids`` (the rows' ids,
    set with each table copy), an alert's "since" is when its region came to hold its share
    (the k-th earliest entry among its active members), as the web grid's and the report's.
    ``status_line`` says since when, in the wall clock's time of day."""

    hub: Summary | None = None
    entries: EntryClock | None = None
    ids: NDArray[np.integer] | None = None

    def update(self, points: NDArray[np.floating], stale: NDArray[np.bool_],
               t: float | None = None, *rest: Any, **options: Any) -> MoodSummary:
        """``MoodTracker.update`` (its further arguments passed on), or the SUMMARY's."""
        now = self.clock() if t is None else t
        held: Callable[[AlertRule, int], float | None] | None = None
        if self.hub is not None:
            summary = mood_summary(self.hub, self.regions, now)
        elif self.entries is not None and self.ids is not None and len(self.ids) == len(stale):
            summary = summarise(points, stale, self.regions, now)
            ids, entries, marks = self.ids, self.entries, np.asarray(stale, bool)
            reg = self.regions.classify(points)
            entries.update(ids, reg, now)

            def held(rule: AlertRule, r: int) -> float | None:
                k = math.ceil(rule.share * summary.n_active - 1e-9)
                return entries.held_since(ids, reg, marks, r, k)
        else:
            return super().update(points, stale, t, *rest, **options)
        self.fired = self.monitor.update(summary, *rest, **options) if held is None \
            else self.monitor.update(summary, held)
        summary = replace(summary, alerts=tuple(r.region for r in self.monitor.active))
        if summary.n_active:
            self.history.add(now, summary.mean)
        self.latest = summary
        return summary

    def since(self, rule: AlertRule) -> float | None:
        """When ``rule``'s alert (active now) has held since, on the tracker's clock."""
        return next((e.since for e in reversed(self.monitor.events) if e.rule == rule), None)

    def status_line(self, t: Translator | None = None) -> str:
        """The active alerts with since when, in ``t``'s language (else English): "ALERT
        sadness 60% (>= 50% for 60 s) since 10:42:05", or '' when all is calm."""
        from ..mood.words import alert_words

        return alert_words(self, t)


def lecture_overview(dims: int = 2, entries: EntryClock | None = None,
                     rules: list[AlertRule] | None = None, lang: str | None = None) -> Any:
    """The viewer's overview in ``lang`` (else the locale's), ``make_overview``'s (looked up
    on its module when called), with its tracker made a ``SummaryTracker`` of the same
    regions, rules and clock, keeping ``entries`` (the window's ``LectureLink.entries``)."""
    from . import moodpanel as overview

    made = overview.make_overview(rules, dims=dims)
    made.t = translator(lang)
    t = made.tracker
    made.tracker = SummaryTracker(t.regions, t.monitor.rules, t.clock)
    made.tracker.entries = entries
    return made


def region_at(overview: Any, x: float, y: float) -> str | None:
    """The region (label) of an overview's map (``MoodOverview.map_rect``) under window pixel
    (x, y, y up), or None off the map."""
    mx, my, side = overview.map_rect
    if not side or not (mx <= x < mx + side and my <= y < my + side):
        return None
    regions = overview.tracker.regions
    point = np.zeros((1, regions.dims))
    point[0, :2] = ((x - mx) / side * 2 - 1, (y - my) / side * 2 - 1)
    return str(regions.labels[int(regions.classify(point)[0])])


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
        self.entries = EntryClock()     # the hub's ENTERED and the points seen since
        self.members: Members | None = None     # the chosen region's page of members
        self.chosen: str | None = None          # the region (label) whose members are listed
        self.members_asked = 0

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

    def on_entered(self, entered: Entered, now: float) -> None:
        self.events.append(("entered", (entered, now)))

    def on_members(self, members: Members) -> None:
        self.events.append(("members", members))

    # -- the window's thread -------------------------------------------------------------------

    def update(self, now: float, table_size: int) -> bool:
        """Drain the events, send what the pager asks; whether the page's seating changed."""
        p, changed, turned = self.pager, False, False
        while self.events:
            kind, arg = self.events.popleft()
            changed |= kind in ("welcome", "full")
            if kind == "welcome":
                p.connected(arg, now)
                self.entries.clear()
            elif kind == "entered":
                self.entries.seed(arg[0].entries, arg[1])
            elif kind == "members":
                self.take_members(arg)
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

    def words(self, lang: str | None = None) -> str:
        """The status line's part in ``lang`` (else the locale's): "1,200 participants, 3
        quiet  |  faces 1 to 150 of 1,200"; "" when not paged."""
        p, t = self.pager, translator(lang)
        if not p.paged:
            return ""
        people = t("grid.summary", people=t.n("report.people", p.total),
                   quiet=t("mood.n_quiet", n=p.quiet), parts="")
        last = min(p.total, p.offset + p.size)
        page = t("grid.page", a=p.offset + 1, b=last, total=p.total) if p.total else \
            t("grid.page_empty")
        return f"{people}  |  {page}"

    # -- the overview: its rows, and a region's members (a large room) -------------------------

    def overview_rows(self, tracker: Any, receiver: Any) -> tuple[Any, Any]:
        """The overview's points: the table's (their ids to ``tracker`` for "since"), or none
        in a large room (its SUMMARY instead: ``tracker.hub``)."""
        tracker.hub = self.summary if self.pager.paged else None
        if tracker.hub is not None:
            dims = receiver.model.dims
            return np.zeros((0, dims), np.float32), np.zeros(0, bool)
        ids, _, points, stale, _ = receiver.copy_state()
        tracker.ids = np.asarray(ids, np.int64)
        return np.asarray(points), np.asarray(stale, bool)

    def choose(self, label: str | None, offset: int = 0) -> bool:
        """List region ``label``'s members from ``offset`` (None: stop listing): MEMBERS to
        the hub, a page at a time (a large room only); whether it asked."""
        if label != self.chosen or label is None:
            self.members = None
        self.chosen = label
        summary = self.summary
        if label is None or summary is None or label not in summary.labels or \
                self.receiver is None or self.loop is None:
            return False
        region = summary.labels.index(label)
        receiver = self.receiver
        asyncio.run_coroutine_threadsafe(
            receiver.ask_members(region, max(0, offset), MEMBERS_PAGE), self.loop)
        self.members_asked += 1
        return True

    def members_page(self, step: int) -> bool:
        """The next (+1) or previous (-1) page of the chosen region's members."""
        m = self.members
        if m is None or self.chosen is None:
            return False
        offset = m.offset + step * MEMBERS_PAGE
        if offset < 0 or offset >= m.total:
            return False
        return self.choose(self.chosen, offset)

    def take_members(self, m: Members) -> None:
        s = self.summary
        if s is not None and self.chosen in s.labels and m.region == s.labels.index(self.chosen):
            self.members = m
            log.info("members: %s", self.members_words("en"))

    def members_words(self, lang: str | None = None) -> str:
        """"sadness: Aiko, Ben (1 to 2 of 412; N, P: more)" in ``lang`` (else the
        locale's; the region in the teaching set's word), names isolated; "" when nothing is
        listed."""
        from ..mood.words import word

        label, m, t = self.chosen, self.members, translator(lang)
        if label is None:
            return ""
        region = word(label, t)
        if m is None:
            return t("mood.asking", region=region)
        if not m.total:
            return t("mood.region", region=region, names=t("mood.nobody"))
        names = t("report.comma").join(isolate(name) for _, name in m.members) or \
            t("mood.no_more")
        more = "mood.range_more" if m.total > len(m.members) else "mood.range"
        span = t(more, a=m.offset + 1, b=m.offset + len(m.members), total=m.total) \
            if m.members else ""
        return t("mood.region", region=region, names=names) + span
