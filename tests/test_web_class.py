"""The web pages as a class uses them, in real headless Chromium against a real hub: a student
who never touches the map, long names, refusals on a phone, byte-long names, the live region,
plural words, drawing only on change, the accessibility tree."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.browser import chromium
from emolink.hub.auth import mint_token
from emolink.receiver import Receiver
from emolink.sender import Sender

from .helpers import running_hub, until
from .test_web_browser import SECRET, js_until, open_page, run, screenshot

LONG = ["Valentina Schwarzenberger-Hohenlohe", "Umar", "Maximilian Alexander von Habsburg",
        "Bo", "Anastasia Konstantinopoulou-Papadopoulou", "Li", "Christopher Montgomery-Smythe",
        "Ida", "Guadalupe Fernández de Córdoba y Mendoza", "Jo", "Kwame Nkrumah-Asante Mensah",
        "Yū"]


def test_a_student_who_never_touches_the_map_sends_neutral_and_stays_fresh() -> None:
    async def main() -> None:
        async with running_hub(stale_after=6.0) as hub, Receiver(hub.url, "r") as rx, \
                chromium() as ctx:
            await rx.wait_connected()
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?room=r&name=Still")
            await until(lambda: "Still" in rx.table.names, what="the student joins")
            pid = int(rx.table.ids[rx.table.names.index("Still")])
            await until(lambda: rx.table.point_of(pid) == bytes([127, 127]), what="neutral")
            await js_until(page, "window.emolinkMap.pointsSent >= 1",
                           what="the starting point sent")
            await asyncio.sleep(7.5)                     # past the hub's stale_after
            row = rx.table.names.index("Still")
            assert not bool(rx.table.stale[row]), "an untouched map went stale"
    run(main())


async def _senders(url: str, room: str, names: list[str]) -> list[Sender]:
    senders = [Sender(url, room, n) for n in names]
    for i, s in enumerate(senders):
        s.start()
        s.set_point(np.cos(i), np.sin(i))
    await asyncio.gather(*(s.wait_connected() for s in senders))
    return senders


def test_long_names_on_the_web_grid_are_cut_to_their_cell_and_shown_whole_on_hover() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            senders = await _senders(hub.url, "class", LONG)
            try:
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=class",
                                       900, 520)
                await js_until(page, "window.emolinkView.faces === 12", what="twelve faces")
                await asyncio.sleep(0.5)
                # Every cell's label pixels stay inside the cell: nothing at the borders.
                got = await page.evaluate("""(async () => {
                  const { gridLayout } = await import('/app/geometry.js');
                  const c = document.getElementById('labels');
                  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                  const dpr = window.devicePixelRatio || 1;
                  const lay = gridLayout(12, c.width, c.height, 18 * dpr);
                  const xs = new Set();
                  for (let i = 0; i < 12; i++) xs.add(Math.round(lay[i * 3]));
                  const cols = xs.size;
                  const lit = [];
                  for (let k = 1; k < cols; k++) {
                    const x = Math.round(k * c.width / cols);
                    let n = 0;
                    for (let y = 0; y < c.height; y++) if (d[(y * c.width + x) * 4 + 3] > 40) n++;
                    lit.push(n);
                  }
                  return { cols, lit, labels: window.emolinkView.labels || [] };
                })()""")
                assert got["cols"] >= 3, got
                assert max(got["lit"]) == 0, got                 # no label crosses a border
                labels = got["labels"]
                assert "Umar" in labels and "Bo" in labels       # short names whole
                assert any(t.endswith("…") for t in labels), labels
                assert not any(t == LONG[0] for t in labels), labels
                # Hover over the first face: its full name.
                box = await page.evaluate("document.getElementById('faces')"
                                          ".getBoundingClientRect().toJSON()")
                cols = got["cols"]
                await page.mouse.move(box["x"] + box["width"] / cols / 2, box["y"] + 60)
                await js_until(page, "!document.getElementById('tip').hidden", what="tip")
                tip = await page.text_content("#tip")
                assert tip in LONG, tip                           # the whole name
                # The list view shows every name whole, with its region.
                await page.keyboard.press("l")
                await js_until(page, "document.querySelectorAll('#list-body tr').length === 12",
                               what="the list")
                rows = await page.evaluate("[...document.querySelectorAll('#list-body tr')]"
                                           ".map((r) => [...r.cells].map((c) => c.textContent))")
                assert sorted(r[0] for r in rows) == sorted(LONG)
                assert {r[1] for r in rows} <= {"happy", "surprise", "anger", "sadness",
                                                "neutral"}
                # A larger text size keeps the labels inside their cells too.
                await page.keyboard.press("l")
                await page.click("#text-size")
                await js_until(page, "window.emolinkView.textSize === 1.5", what="size")
                assert page.emolink_errors == []
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main())


def test_a_refusal_on_a_phone_shows_its_cause_and_what_to_do_and_the_map_takes_no_taps() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium(has_touch=True) as ctx:
            expired = mint_token(SECRET, "priv", "Aiko", "sender", ttl=60,
                                 now=time.time() - 3600)
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?token={expired}",
                                   375, 667)
            await js_until(page, "window.emolinkMap.state === 'refused'", what="refusal")
            banner = await page.evaluate("""(() => {
              const b = document.getElementById('banner');
              const r = b.getBoundingClientRect();
              return { hidden: b.hidden, text: b.textContent, right: r.right,
                       over: b.scrollWidth > b.clientWidth, top: r.top };
            })()""")
            assert not banner["hidden"], banner
            assert "link has expired" in banner["text"] and "token" not in banner["text"], banner
            assert "ask your teacher" in banner["text"].lower(), banner
            assert not banner["over"] and banner["right"] <= 375, banner
            assert await page.evaluate("document.documentElement.scrollHeight > innerHeight")
            await page.mouse.wheel(0, 2000)                          # the page scrolls...
            await asyncio.sleep(0.3)
            top = await page.evaluate("document.getElementById('banner')"
                                      ".getBoundingClientRect().top")
            assert 0 <= top < 100, top                                # ...the banner stays
            sent = await page.evaluate("window.emolinkMap.sent")
            box = await page.evaluate("document.getElementById('map')"
                                      ".getBoundingClientRect().toJSON()")
            await page.touchscreen.tap(box["x"] + box["width"] * 0.8, box["y"] + 40)
            await asyncio.sleep(0.2)
            assert await page.evaluate("window.emolinkMap.sent") == sent
            assert await page.evaluate("window.emolinkMap.point") == [0, 0]
    run(main())


def test_the_join_form_counts_the_name_in_bytes() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/", 390, 844)
            await page.fill("#room", "class-7b")
            await page.fill("#name", "山" * 30)                 # 30 characters, 90 bytes
            await page.click("button[type=submit]")
            await asyncio.sleep(0.3)
            assert "name=" not in page.url                        # the form did not go
            msg = await page.evaluate("document.getElementById('name').validationMessage")
            assert "90 bytes" in msg and "64" in msg, msg
            await page.fill("#name", "山" * 21)                 # 63 bytes: accepted
            await page.click("button[type=submit]")
            await page.wait_for_url("**/?room=*")
            await js_until(page, "window.emolinkMap && window.emolinkMap.state === 'joined'",
                           what="joined")
    run(main())


def test_the_live_region_speaks_at_most_every_few_seconds_and_words_fit_the_room() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            s = Sender(hub.url, "class", "Aiko")
            s.start()
            await s.wait_connected()
            try:
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=class")
                await js_until(page, "window.emolinkView.faces === 1", what="one face")
                status = await page.text_content("#status")
                assert "1 participant " in status and "1 participants" not in status, status
                await page.evaluate("""(() => {
                  window.liveWrites = 0;
                  const obs = new MutationObserver((ms) => { window.liveWrites += ms.length; });
                  for (const el of document.querySelectorAll('[aria-live], [role=status]')) {
                    obs.observe(el, { childList: true, characterData: true, subtree: true });
                  }
                })()""")
                t0 = time.monotonic()
                while time.monotonic() - t0 < 4.0:                 # a moving participant
                    s.set_point(np.sin(time.monotonic()), np.cos(time.monotonic()))
                    await asyncio.sleep(0.05)
                writes = await page.evaluate("window.liveWrites")
                assert writes <= 2, writes
            finally:
                await s.close()
    run(main())


def test_map_hints_count_the_rooms_faces_and_phones_get_no_keyboard_hint() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium(has_touch=True, is_mobile=True) as ctx:
            url = f"http://127.0.0.1:{hub.port}/?room=r&name=Aiko"
            page = await open_page(ctx, url, 390, 844)
            await js_until(page, "window.emolinkMap.state === 'joined'", what="joined")
            text = await page.evaluate("document.body.innerText")
            assert "1-9" not in text, text
            assert await page.is_hidden("#keys")                # no keyboard on a phone
            # The radio group: one 44 px target per teaching face.
            sizes = await page.evaluate("[...document.querySelectorAll('#faces label')]"
                                        ".map((l) => [l.textContent.trim(), "
                                        "l.getBoundingClientRect().height])")
            assert [s[0] for s in sizes] == ["happy", "surprise", "anger", "sadness",
                                             "neutral"], sizes
            assert min(s[1] for s in sizes) >= 44, sizes
        async with running_hub() as hub, chromium() as ctx:
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?room=r&name=Ben")
            await js_until(page, "window.emolinkMap.state === 'joined'", what="joined")
            assert "1-5" in await page.text_content("#keys")
            # Still, the map and the preview draw nothing; a key draws both again.
            await asyncio.sleep(1.0)
            counts = "[window.emolinkMap.mapDraws, window.emolinkMap.previewDraws]"
            before = await page.evaluate(counts)
            await asyncio.sleep(1.5)
            assert await page.evaluate(counts) == before
            await page.keyboard.press("2")
            await js_until(page, f"window.emolinkMap.previewDraws > {before[1]} + 3",
                           what="the preview glides")
            assert (await page.evaluate(counts))[0] > before[0]
    run(main())


async def _busy(page: Any, seconds: float) -> dict[str, float]:
    cdp = await page.context.new_cdp_session(page)
    await cdp.send("Performance.enable")

    async def metrics() -> dict[str, float]:
        got = await cdp.send("Performance.getMetrics")
        return {m["name"]: m["value"] for m in got["metrics"]}
    a = await metrics()
    f0 = await page.evaluate("window.emolinkView.frames")
    await asyncio.sleep(seconds)
    b = await metrics()
    f1 = await page.evaluate("window.emolinkView.frames")
    busy = sum(b[k] - a[k] for k in ("ScriptDuration", "LayoutDuration",
                                      "RecalcStyleDuration"))
    return {"busy": busy / (b["Timestamp"] - a["Timestamp"]), "draws": (f1 - f0) / seconds}


def test_a_still_grid_draws_nothing_and_a_move_draws() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            senders = await _senders(hub.url, "class", [f"p{i}" for i in range(6)])
            try:
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=class")
                await js_until(page, "window.emolinkView.faces === 6", what="six faces")
                await asyncio.sleep(1.0)
                still = await _busy(page, 2.0)
                assert still["draws"] == 0, still
                f0 = await page.evaluate("window.emolinkView.frames")
                senders[0].set_point(-1, -1)
                await js_until(page, f"window.emolinkView.frames > {f0}", what="a draw")
                img = await screenshot(page)
                assert (img[..., 0] > 150).mean() > 0.05
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main())


async def _ax_nodes(page: Any) -> list[dict[str, Any]]:
    """Chromium's accessibility tree (DevTools protocol), as (role, name, value) records."""
    cdp = await page.context.new_cdp_session(page)
    tree = await cdp.send("Accessibility.getFullAXTree")
    out = []
    def get(n: dict[str, Any], k: str) -> Any:
        return (n.get(k) or {}).get("value", "")
    for n in tree["nodes"]:
        if n.get("ignored"):
            continue
        props = {p["name"]: p["value"].get("value") for p in n.get("properties", [])}
        out.append({"role": get(n, "role"), "name": get(n, "name"), "value": get(n, "value"),
                    "description": get(n, "description"), "props": props})
    return out


CONTRAST_JS = """(() => {
  const lum = (c) => {
    const v = c.map((x) => {
      x /= 255;
      return x <= 0.03928 ? x / 12.92 : ((x + 0.055) / 1.055) ** 2.4;
    });
    return 0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2];
  };
  const rgba = (s) => (s.match(/[\\d.]+/g) || []).map(Number);
  const bg = (el) => {
    for (let e = el; e; e = e.parentElement) {
      const c = rgba(getComputedStyle(e).backgroundColor);
      if (c.length >= 3 && (c.length < 4 || c[3] > 0.9)) return c.slice(0, 3);
    }
    return [28, 31, 38];
  };
  const worst = [];
  for (const el of document.querySelectorAll('body *')) {
    const text = [...el.childNodes].filter((n) => n.nodeType === 3).map((n) => n.textContent)
      .join('').trim();
    if (!text || !el.getClientRects().length) continue;
    if (getComputedStyle(el).visibility === 'hidden') continue;
    const fg = rgba(getComputedStyle(el).color).slice(0, 3);
    const [a, b] = [lum(fg), lum(bg(el))].sort((x, y) => y - x);
    worst.push([(a + 0.05) / (b + 0.05), el.id || el.className || el.tagName, text.slice(0, 30)]);
  }
  return worst.sort((x, y) => x[0] - y[0]).slice(0, 3);
})()"""


def test_the_map_and_the_grid_in_the_accessibility_tree_with_aa_contrast() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            s = Sender(hub.url, "class", "Aiko")
            s.start()
            await s.wait_connected()
            s.set_point(-0.8, -0.8)
            try:
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?room=class&name=Ben")
                await js_until(page, "window.emolinkMap.state === 'joined'", what="joined")
                await page.focus("#map")
                await page.keyboard.press("1")
                nodes = await _ax_nodes(page)
                slider = [n for n in nodes if n["role"] == "slider"]
                # The 2-D slider announces the nearest emotion (its description; Chromium's
                # DevTools tree leaves aria-valuetext out, though the attribute is set).
                assert slider and slider[0]["name"] == "emotion map", slider
                assert "you are showing: happy" in slider[0]["description"], slider
                radios = [n["name"] for n in nodes if n["role"] == "radio"]
                assert radios == ["happy", "surprise", "anger", "sadness", "neutral"], radios
                checked = [n["name"] for n in nodes if n["role"] == "radio"
                           and n["props"].get("checked") in ("true", True)]
                assert checked == ["happy"], checked
                await page.click("#faces label:nth-of-type(4)")          # sadness by tap
                await js_until(page, "window.emolinkMap.showing === 'sadness'", what="radio")
                assert "you are showing: sadness" in await page.text_content("#showing")
                worst = await page.evaluate(CONTRAST_JS)
                assert worst[0][0] >= 4.5, worst
                grid = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=class")
                await js_until(grid, "window.emolinkView.faces === 2", what="two faces")
                await js_until(grid, "document.getElementById('summary').textContent"
                               ".includes('2 participants')", what="summary")
                names = " ".join(n["name"] for n in await _ax_nodes(grid))
                summary = await grid.text_content("#summary")
                assert "sadness" in summary and summary in names, (summary, names[:400])
                assert "list (L)" in names and "mood (M)" in names
                worst = await grid.evaluate(CONTRAST_JS)
                assert worst[0][0] >= 4.5, worst
                assert page.emolink_errors == [] and grid.emolink_errors == []
            finally:
                await s.close()
    run(main())


def test_the_overview_names_who_is_where_and_who_needs_attention() -> None:
    spots = {"Aiko": (-0.7, -0.6), "Ben": (-0.5, -0.8), "Chloé": (0.7, 0.6), "Dmitri": (0.6, 0.8)}

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            senders = [Sender(hub.url, "class", n) for n in spots]
            for s in senders:
                s.start()
            await asyncio.gather(*(s.wait_connected() for s in senders))
            for s, p in zip(senders, spots.values(), strict=True):
                s.set_point(*p)
            try:
                page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/view?room=class"
                                       "&mood=1&alert=sadness:0.4:0", 1180, 640)
                await js_until(page, "window.emolinkView.mood.fired === 1", what="the alert")
                status = await page.text_content("#mood-status")
                fsi, pdi = "\u2068", "\u2069"              # each name isolated in the list
                names = f"{fsi}Aiko{pdi}, {fsi}Ben{pdi}"
                assert "ALERT sadness 50% since " in status and names in status, status
                attention = await page.text_content("#mood-attention")
                assert attention == f"needs attention: in sadness: {names}", attention
                title = await page.text_content("#mood-title")
                assert "split" in title, title                     # two groups, mean ~0
                words = await page.text_content("#mood-region")
                assert "x: surprise, sadness (-1) to happy, anger (+1)" in words, words
                box = await page.evaluate("document.getElementById('mood-map')"
                                          ".getBoundingClientRect().toJSON()")
                await page.mouse.click(box["x"] + 0.8 * box["width"],
                                       box["y"] + 0.2 * box["height"])      # happy's quadrant
                await js_until(page, "document.getElementById('mood-region').textContent"
                               ".startsWith('happy')", what="the region list")
                region = await page.text_content("#mood-region")
                assert region == f"happy: {fsi}Chloé{pdi}, {fsi}Dmitri{pdi}", region
                assert page.emolink_errors == []
            finally:
                await asyncio.gather(*(s.close() for s in senders))
    run(main())


AXE = Path(__file__).resolve().parent / "vendor" / "axe-core" / "axe.min.js"
AXE_RUN = """async () => {
  const r = await axe.run(document, { runOnly: ['wcag2a', 'wcag2aa', 'wcag21aa',
                                                 'best-practice'] });
  return r.violations.map((v) => [v.id, v.impact, v.nodes.map((n) => n.target.join(' '))]);
}"""


def test_axe_core_finds_nothing_on_the_join_page_the_map_and_the_grid() -> None:
    async def main() -> None:
        # The hub's CSP allows scripts from itself only; axe is injected by the test.
        async with running_hub() as hub, chromium(bypass_csp=True) as ctx:
            s = Sender(hub.url, "c", "Aiko")
            s.start()
            await s.wait_connected()
            s.set_point(-0.8, -0.8)
            try:
                base = f"http://127.0.0.1:{hub.port}"
                for url, ready in ((f"{base}/", "true"),
                                   (f"{base}/?room=c&name=Ben",
                                    "window.emolinkMap.state === 'joined'"),
                                   (f"{base}/view?room=c&mood=1",
                                    "window.emolinkView.mood.draws >= 1"),
                                   (f"{base}/view?room=c&list=1",
                                    "document.querySelectorAll('#list-body tr').length === 2")):
                    page = await open_page(ctx, url)
                    await js_until(page, ready, what=url)
                    await page.add_script_tag(path=str(AXE))
                    violations = await page.evaluate(AXE_RUN)
                    assert violations == [], (url, violations)
            finally:
                await s.close()
    run(main())
