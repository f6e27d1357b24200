"""An alert's "since" is when the students entered the region, not when the teacher's page
began watching, and a reload of the grid keeps it (issue 32, item 7): protocol.md, ENTERED. A real
hub, Python senders, and the grid in Debian's Chromium opened (and reloaded) well after the
students turned sad; and the hub's region clock itself."""

from __future__ import annotations

import asyncio
import re
import time
from pathlib import Path
from typing import Any

from benchmarks.browser import chromium
from emolink.hub.entered import RegionClock
from emolink.hub.seat import Delta, Participant
from emolink.mood import parse_rule
from emolink.record.mcapio import read_recording
from emolink.record.recorder import Recorder
from emolink.record.report import report_data
from emolink.record.timeline import build_timeline
from emolink.sender import Sender

from .helpers import running_hub
from .test_web_browser import js_until, open_page, run

SAD = ((-0.7, -0.6), (-0.5, -0.8), (-0.6, -0.7))
ALERT = "sadness:0.5:2"          # half the room in sadness for 2 s


def test_the_hub_notes_when_each_participant_entered_its_region() -> None:
    clock = RegionClock(2)
    a = Participant(5, "Aiko", 1, 0.0)
    ps = {5: a}
    clock.update(ps, Delta(joins={5}), 10.0)             # no point yet: neutral, from the join
    assert clock.ages([5], 12.0) == ((5, 2),)
    a.record = a.head + bytes((127, 130))                # still neutral: no new entry
    clock.update(ps, Delta(points={5}), 13.0)
    assert clock.ages([5], 14.0) == ((5, 4),)
    a.record = a.head + bytes((20, 30))                  # sadness
    clock.update(ps, Delta(points={5}), 15.0)
    assert clock.ages([5], 20.4) == ((5, 5),)
    del ps[5]
    clock.update(ps, Delta(leaves={5}), 21.0)
    assert clock.ages([5], 22.0) == ()


async def since_shown(page: Any) -> int:
    """The alert's "since" on the grid's overview, as seconds of the day (mod 12 h)."""
    await js_until(page, "window.emolinkView.mood.fired >= 1", timeout=4.0,
                   what="the alert, at once: the students have been sad for longer than 2 s")
    status = str(await page.text_content("#mood-status"))
    m = re.search(r"ALERT sadness \d+% since (\d\d):(\d\d):(\d\d)", status)
    assert m, status
    line = str(await page.text_content("#status"))           # the status bar says it too
    assert f"since {':'.join(m.groups())}" in line, line
    h, mi, sec = (int(x) for x in m.groups())
    return (h * 3600 + mi * 60 + sec) % 43200


def test_since_is_when_the_students_entered_and_a_reload_keeps_it() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            senders = [Sender(hub.url, "class", n) for n in ("Aiko", "Ben", "Cai", "Dana")]
            for s in senders:
                s.start()
            await asyncio.gather(*(s.wait_connected() for s in senders))
            for s, p in zip(senders[:3], SAD, strict=True):
                s.set_point(*p)
            senders[3].set_point(0.7, 0.6)
            entered = time.time()
            await asyncio.sleep(5.0)              # sad for 5 s before anyone watches
            url = f"http://127.0.0.1:{hub.port}/view?room=class&mood=1&alert={ALERT}"
            page = await open_page(ctx, url, 1180, 640)
            first = await since_shown(page)
            want = _secs(time.localtime(entered))
            assert abs(first - want) <= 1, (first, want)       # not the page's start, 5 s on
            await page.reload()
            assert abs(await since_shown(page) - first) <= 1, "a reload moved 'since'"
            for s in senders:
                await s.close()
    run(main())


def _secs(t: time.struct_time) -> int:
    return (t.tm_hour * 3600 + t.tm_min * 60 + t.tm_sec) % 43200


def test_the_reports_since_is_when_they_entered_even_before_the_recording_began(
        tmp_path: Path) -> None:
    async def main() -> None:
        async with running_hub() as hub:
            senders = [Sender(hub.url, "class", n) for n in ("Aiko", "Ben", "Cai", "Dana")]
            for s in senders:
                s.start()
            await asyncio.gather(*(s.wait_connected() for s in senders))
            for s, p in zip(senders[:3], SAD, strict=True):
                s.set_point(*p)
            senders[3].set_point(0.7, 0.6)
            await asyncio.sleep(4.0)               # sad for 4 s before the recorder joins
            async with Recorder(hub.url, "class", tmp_path / "c.mcap") as rec:
                await rec.wait_connected(5)
                await asyncio.sleep(4.0)
            for s in senders:
                await s.close()
    run(main())
    tl = build_timeline(read_recording(tmp_path / "c.mcap"))
    assert len(tl.entered) == 4
    data = report_data(tl, rules=(parse_rule(ALERT),))
    (alert,) = data.alerts
    assert -5.5 <= alert.since <= -2.5, alert.since      # before the recording began
    assert alert.t <= 1.0, alert.t                       # held 2 s already: fires at once
