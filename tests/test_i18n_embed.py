"""The components and the pages' canvases in the class's language, in real headless Chromium
against a real hub: <emolink-map> and <emolink-grid> on another site's page speak the language
of their nearest lang (an ancestor's, their own, the document's) with dir following it, and
again when it changes; the embed pages speak ?lang=; the 3-axis map's note is drawn in the
page's language (at the line's start: the right, in Arabic); the overview's sparkline runs
right to left in Arabic ("now" and the newest at the left); the grid's times are 24-hour."""

from __future__ import annotations

import asyncio
import re
from typing import Any

import numpy as np

from benchmarks.browser import chromium
from emolink.hub import Hub, HubConfig
from emolink.i18n import translator
from emolink.model import EmotionModel
from emolink.sender import Sender

from .helpers import running_hub
from .test_i18n_web import LATIN_WORD, html_lang
from .test_web_browser import js_until, open_page, run
from .test_web_embed import chat_host, hub_http, open_chat

ISOLATED = re.compile("\u2068[^\u2069]*\u2069")        # a name in running text
JA_FACES = ["幸福", "驚き", "怒り", "悲しみ", "無感情"]
AR_FACES = ["سعادة", "دهشة", "غضب", "حزن", "حياد"]
# What a person reads or hears from the components `selector` matches: their shadows' texts
# and labels, the words drawn on the map's canvas, and each part's lang and dir.
SHADOW_WORDS = """(selector) => [...document.querySelectorAll(selector)].map((el) => {
  const texts = [], parts = [];
  const walker = document.createTreeWalker(el.shadowRoot, NodeFilter.SHOW_TEXT);
  for (let n = walker.nextNode(); n; n = walker.nextNode()) texts.push(n.textContent);
  for (const part of el.shadowRoot.children) {
    if (part.hasAttribute('aria-label')) texts.push(part.getAttribute('aria-label'));
    parts.push([part.getAttribute('lang'), part.getAttribute('dir')]);
  }
  return { texts: texts.concat(el.labelsShown || []), parts,
           status: el.shadowRoot.querySelector('.status').textContent,
           label: (el.shadowRoot.querySelector('[aria-label]') || el).getAttribute('aria-label'),
           faces: el.labelsShown || null };
})"""


def latin(texts: list[str]) -> list[str]:
    """Latin words in `texts`, isolated names and "emolink" aside."""
    words = [w for text in texts for w in LATIN_WORD.findall(ISOLATED.sub(" ", text))]
    return [w for w in words if w != "emolink"]


async def shadows(page: Any, selector: str) -> list[dict[str, Any]]:
    return list(await page.evaluate(SHADOW_WORDS, selector))


def test_components_speak_the_language_of_their_ancestor_their_own_and_follow_changes() -> None:
    ja, ar = translator("ja"), translator("ar")

    async def main() -> None:
        async with running_hub() as hub, Sender(hub.url, "x", "Pia") as pia, \
                chat_host() as host, chromium(locale="en-US") as ctx:
            pia.set_point(0.5, 0.5)
            await pia.wait_connected()
            page = await open_chat(ctx, host, hub, "elsewhere", "Host")   # an English page
            hub_at = hub_http(hub)
            await page.evaluate("""([hub]) => {
              const s = document.createElement('section');
              s.id = 'class';
              s.setAttribute('lang', 'ja');
              s.style.cssText = 'position:fixed;left:0;top:0;width:600px;height:240px;' +
                'z-index:10;background:#000;display:flex';
              s.innerHTML =
                `<emolink-map class="t" hub="${hub}" room="x" name="山田"></emolink-map>` +
                `<emolink-grid class="t" hub="${hub}" room="x"></emolink-grid>` +
                `<emolink-map class="t" id="lost" hub="http://127.0.0.1:9" room="x"
                   name="b"></emolink-map>` +
                `<emolink-map class="t" id="bad" hub="${hub}" room="x" name="c"
                   liveness="sometimes"></emolink-map>`;
              for (const el of s.children) el.style.cssText = 'width:150px;height:240px';
              document.body.append(s);
            }""", [hub_at])
            grid = "document.querySelector('section emolink-grid')"
            await js_until(page, f"{grid}.receiver && {grid}.receiver.table.people.size === 2",
                           what="the grid sees Pia and 山田")
            await js_until(page, "document.getElementById('lost').sender.state === 'backoff'",
                           what="the unreachable map backs off")
            want_grid = ja.n("map.participants", 2) + ": "
            await js_until(page, f"{grid}.shadowRoot.querySelector('[role=img]')"
                           f".getAttribute('aria-label').startsWith({want_grid!r})",
                           what="the grid's label in Japanese")
            m, g, lost, bad = await shadows(page, "section .t")
            for el in (m, g, lost, bad):
                assert set(map(tuple, el["parts"])) == {("ja", "ltr")}, el
                assert latin(el["texts"]) == [], el["texts"]
            assert m["faces"] == JA_FACES                  # drawn on its canvas
            assert m["label"] == ja("embed.map_label", n=5), m["label"]
            assert m["status"] == ""                                  # joined
            assert g["label"] in (want_grid + "\u2068Pia\u2069、\u2068山田\u2069",
                                  want_grid + "\u2068山田\u2069、\u2068Pia\u2069"), g["label"]
            assert lost["status"] in (ja("state.connecting"),       # it keeps trying
                                      f"{ja('state.backoff')}: {ja('backoff.lost')}"), lost
            assert bad["status"] == ja("embed.not_started"), bad
            # The host switches the section to Arabic: every component says it again, rtl.
            await page.evaluate("document.getElementById('class').setAttribute('lang', 'ar')")
            await js_until(page, "[...document.querySelectorAll('section .t')].every((e) => "
                           "e.shadowRoot.querySelector('.status').getAttribute('dir') === "
                           "'rtl') && " + f"{grid}.shadowRoot.querySelector('[role=img]')"
                           f".getAttribute('aria-label').startsWith("
                           f"{ar.n('map.participants', 2) + ': '!r}) && document."
                           f"querySelector('section emolink-map').labelsShown[0] === "
                           f"{AR_FACES[0]!r}", what="all in Arabic")
            m, g, lost, bad = await shadows(page, "section .t")
            for el in (m, g, lost, bad):
                assert set(map(tuple, el["parts"])) == {("ar", "rtl")}, el
                assert latin(el["texts"]) == [], el["texts"]
            assert m["faces"] == AR_FACES
            assert g["label"].startswith(ar.n("map.participants", 2) + ": "), g["label"]
            assert bad["status"] == ar("embed.not_started"), bad
            # Its own lang beats the ancestor's; an unknown one is the page's choice (English).
            await page.evaluate(f"{grid}.setAttribute('lang', 'en')")
            await js_until(page, f"{grid}.shadowRoot.querySelector('[role=img]')"
                           ".getAttribute('aria-label').startsWith('2 participants in the "
                           "room: ')", what="the grid in its own English")
            await page.evaluate("document.querySelector('section emolink-map')"
                                ".setAttribute('lang', 'fr')")
            await js_until(page, "document.querySelector('section emolink-map')"
                           ".labelsShown[0] === 'happy'", what="the map in the page's English")
            assert page.emolink_errors == []
    run(main(), 90)


def test_the_embed_pages_speak_the_language_of_their_link() -> None:
    ja, ar = translator("ja"), translator("ar")

    async def main() -> None:
        async with running_hub() as hub, chromium(locale="en-US") as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            page = await open_page(ctx, f"{base}/embed/map?room=r&name=Aiko&lang=ja", 300, 300)
            el = "document.getElementById('embedded')"
            await js_until(page, f"{el}.sender && {el}.sender.state === 'joined' && "
                           f"{el}.labelsShown && {el}.labelsShown[0] === '幸福'",
                           what="the Japanese map")
            assert await html_lang(page) == ("ja", "ltr")
            assert await page.title() == ja("embed.map_title")
            (m,) = await shadows(page, "#embedded")
            assert set(map(tuple, m["parts"])) == {("ja", "ltr")}
            assert latin(m["texts"]) == [] and m["faces"] == JA_FACES, m
            page = await open_page(ctx, f"{base}/embed/grid?room=r&lang=ar", 300, 300)
            await js_until(page, f"{el}.receiver && {el}.receiver.state === 'joined' && "
                           f"{el}.shadowRoot.querySelector('[role=img]').getAttribute('dir') "
                           "=== 'rtl'", what="the Arabic grid")
            assert await html_lang(page) == ("ar", "rtl")
            assert await page.title() == ar("embed.grid_title")
            (g,) = await shadows(page, "#embedded")
            assert latin(g["texts"]) == [], g
            assert page.emolink_errors == []
    run(main(), 60)


NOTE_RGB = np.array([170, 170, 185])           # mapdraw.js's NOTE colour (#aaaab9)
NOTE_PIXELS = """(() => {
  const c = document.getElementById('map');
  const pad = window.emolinkMap.pad * (window.devicePixelRatio || 1);
  const y = c.height - pad - Math.round(22 * (window.devicePixelRatio || 1));
  const d = c.getContext('2d').getImageData(0, y, c.width, c.height - pad - y);
  return { w: d.width, h: d.height, data: Array.from(d.data) };
})()"""


async def note_columns(page: Any) -> tuple[float, float]:
    """The first and last column with the note's colour in the map's bottom band, as shares
    of the canvas's width."""
    got = await page.evaluate(NOTE_PIXELS)
    img = np.array(got["data"], dtype=int).reshape(got["h"], got["w"], 4)[..., :3]
    cols = (np.abs(img - NOTE_RGB).max(axis=2) <= 12).any(axis=0).nonzero()[0]
    assert len(cols) > 20, "no note drawn"
    return cols.min() / got["w"], cols.max() / got["w"]


def test_the_3_axis_maps_note_is_in_the_pages_language_at_the_lines_start() -> None:
    async def main() -> None:
        hub = Hub(HubConfig(host="127.0.0.1", port=0), EmotionModel.builtin("ekman3d"))
        async with hub.running(), chromium(locale="en-US") as ctx:
            for lang in ("ja", "ar", "en"):
                tr = translator(lang)
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?room=r"
                                       f"&name=n{lang}&lang={lang}", 1000, 700)
                await js_until(page, "window.emolinkMap && window.emolinkMap.dims === 3 && "
                               "window.emolinkMap.mapNote", what="the 3-axis map")
                note = await page.evaluate("window.emolinkMap.mapNote")
                axes = [tr(f"axis.{a}") for a in ("pleasure", "arousal", "dominance")]
                assert note == tr("map.axes_note", x=axes[0], y=axes[1], z=axes[2]), note
                if lang != "en":
                    assert latin([note]) == [], note
                first, last = await note_columns(page)
                if lang == "ar":                 # ends at the right edge, starts well inside
                    assert last > 0.9 and first > 0.1, (first, last)
                else:
                    assert first < 0.05, (first, last)
                assert page.emolink_errors == []
                await page.close()
    run(main(), 60)


LINES = np.array([[90, 170, 255], [255, 170, 80]])     # moodview.js's LINE_X, LINE_Y
SPARK_PIXELS = """(() => {
  const c = document.getElementById('mood-spark');
  const axis = Math.round(12 * (window.devicePixelRatio || 1));
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height - axis);
  return { w: d.width, h: d.height, data: Array.from(d.data),
           newest: window.emolinkView.moodPanel.sparkNewest };
})()"""
# A 12-hour clock's mark beside a time: "02:05:07 م", "2:05 PM", "午後2:05".
MERIDIEM = re.compile(r"\d{1,2}:\d\d(:\d\d)?\s*(ص|م|AM|PM)|(午前|午後)\s*\d")


def test_the_arabic_sparkline_runs_right_to_left_and_the_grids_times_are_24_hour() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium(locale="en-US") as ctx:
            senders = [Sender(hub.url, "7b", n) for n in ("Aiko", "سارا")]
            for s in senders:
                s.start()
            await asyncio.gather(*(s.wait_connected() for s in senders))
            for s in senders:
                s.set_point(-0.3, -0.9)             # sad, the mean's x and y apart
            try:
                for lang in ("ar", "ja"):
                    page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=7b"
                                           f"&mood=1&alert=sadness:0.4:1&lang={lang}",
                                           1280, 720)
                    await js_until(page, "window.emolinkView && window.emolinkView.mood && "
                                   "window.emolinkView.mood.fired >= 1", what="the alert")
                    status = await page.text_content("#mood-status") or ""
                    bar = await page.text_content("#status") or ""
                    assert re.search(r"\d{1,2}:\d\d:\d\d", status), status   # since when
                    assert not MERIDIEM.search(status) and not MERIDIEM.search(bar), (status,
                                                                                     bar)
                    await asyncio.sleep(3.5)                     # a few samples of the mean
                    got = await page.evaluate(SPARK_PIXELS)
                    img = np.array(got["data"], dtype=int).reshape(got["h"], got["w"], 4)
                    line = (np.abs(img[..., None, :3] - LINES).max(axis=3) <= 40).any(axis=2)
                    cols = line.any(axis=0).nonzero()[0]
                    assert len(cols), "no line"
                    if lang == "ar":             # the newest at the left, nothing at the right
                        assert got["newest"] == "left"
                        assert cols.max() < got["w"] * 0.1, cols
                    else:
                        assert got["newest"] == "right"
                        assert cols.min() > got["w"] * 0.9, cols
                    assert page.emolink_errors == []
                    await page.close()
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main(), 90)


def test_the_npm_package_carries_every_languages_catalog() -> None:
    """The components load their language's catalog by name (import(`./i18n-${lang}.js`)),
    which the package's import check cannot follow: every catalog is listed."""
    import json

    from emolink.i18n.build import STATIC

    files = set(json.loads((STATIC / "package.json").read_text())["files"])
    catalogs = {p.name for p in STATIC.glob("i18n*.js")}
    assert catalogs and catalogs <= files, catalogs - files


def test_the_python_side_writes_times_on_the_same_24_hour_clock() -> None:
    """Translator.time as the pages' time (CLDR's Hm, Hms): no 'م' or 'PM' in any language."""
    from datetime import datetime

    at = datetime(2026, 12, 22, 14, 5, 7)
    assert [translator(lang).time(at) for lang in ("en", "ja", "ar")] == ["14:05"] * 3
    assert translator("ar").time(at, seconds=True) == "14:05:07"
    assert translator("ja").time(datetime(2026, 12, 22, 9, 5)) == "9:05"     # as Intl's ja
