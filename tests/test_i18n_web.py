"""The student pages in the class's language, in real headless Chromium against a real hub:
Japanese and Arabic by the browser's own preference, by ?lang= and by the remembered switch;
no English word left outside names; <html lang> and dir; Arabic right to left with the emotion
map's axes not mirrored; each refusal its own plain sentence (issue 32, item 5)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from benchmarks.browser import chromium
from emolink.hub.auth import mint_class_token, mint_token
from emolink.i18n import translator

from .helpers import running_hub
from .test_web_browser import SECRET, js_until, open_page, run

MAP = "window.emolinkMap && window.emolinkMap."   # defined once the catalog is in
LATIN_WORD = re.compile(r"[A-Za-z]{2,}")
# Every visible text and every text a screen reader reads, outside names, codes and the
# language switch (each language in its own name).
PAGE_WORDS = """(() => {
  const skip = (el) => el.closest('code, select, bdi, .sr-names');
  const out = [];
  const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  for (let n = walker.nextNode(); n; n = walker.nextNode()) {
    const el = n.parentElement;
    if (!el || skip(el) || !n.textContent.trim()) continue;
    if (el.closest('[hidden]') || getComputedStyle(el).display === 'none') continue;
    out.push(n.textContent);
  }
  for (const el of document.querySelectorAll('[aria-label], [aria-valuetext], [title], ' +
      '[aria-roledescription]')) {
    if (skip(el) || el.closest('[hidden]')) continue;
    for (const a of ['aria-label', 'aria-valuetext', 'title', 'aria-roledescription']) {
      if (el.hasAttribute(a)) out.push(el.getAttribute(a));
    }
  }
  return out;
})()"""


async def english_left(page: Any, allowed: set[str]) -> list[str]:
    """Latin words on the page (names, the room code and ``allowed`` aside)."""
    texts = await page.evaluate(PAGE_WORDS)
    words = [w for text in texts for w in LATIN_WORD.findall(text.replace("\u2068", " "))]
    return [w for w in words if w not in allowed | {"emolink"}]


async def html_lang(page: Any) -> tuple[str, str]:
    return tuple(await page.evaluate(   # type: ignore[return-value]
        "[document.documentElement.lang, document.documentElement.dir]"))


def test_a_japanese_browser_gets_the_join_page_and_the_map_in_japanese() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium(locale="ja-JP") as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            link = f"{base}/?room=7b&token={mint_class_token(SECRET, '7b', 30)}"
            page = await open_page(ctx, link, 375, 667)
            await js_until(page, "!document.getElementById('join').hidden", what="join form")
            assert await html_lang(page) == ("ja", "ltr")
            assert await english_left(page, {"b"}) == []     # the room code "7b"
            assert await page.text_content("button[type=submit]") == "参加する"
            await page.fill("#name", "山田 花子")
            await page.click("button[type=submit]")
            await page.wait_for_url("**name=*")
            assert "lang=ja" in page.url                      # the form carries it on
            await js_until(page, MAP + "state === 'joined'", what="joined")
            await js_until(page, "window.emolinkMap.modelId", what="model")
            assert await page.text_content("#showing") == "今の気持ち: 無感情"
            faces = await page.eval_on_selector_all("#faces label", "ls => ls.map(l => "
                                                    "l.textContent.trim())")
            assert faces == ["幸福", "驚き", "怒り", "悲しみ", "無感情"], faces
            await page.keyboard.press("4")
            await js_until(page, "document.getElementById('showing').textContent === "
                           "'今の気持ち: 悲しみ'", what="sadness in words")
            status = await page.text_content("#status") or ""
            assert "山田 花子 として参加中" in status, status
            assert await page.eval_on_selector_all("#status bdi", "bs => bs.map(b => "
                                                   "b.textContent)") == ["7b", "山田 花子"]
            # Not on a phone's coarse pointer here: the keys hint shows, in Japanese too.
            assert await english_left(page, {"b", "x", "y"}) == []
            assert page.emolink_errors == []
    run(main())


def test_arabic_lays_out_right_to_left_and_the_maps_axes_stay_as_they_are() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium(locale="en-US") as ctx:
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?room=r&name=سارا"
                                   "&lang=ar", 1000, 700)      # ?lang= beats the browser
            await js_until(page, MAP + "state === 'joined'", what="joined")
            await js_until(page, "window.emolinkMap.modelId", what="model")
            assert await html_lang(page) == ("ar", "rtl")
            assert await page.text_content("#showing") == "شعورك الآن: حياد"
            assert await english_left(page, {"x", "y"}) == []
            box = await page.evaluate("""(() => {
              const r = (id) => document.getElementById(id).getBoundingClientRect();
              return { map: r('map').left, preview: r('preview').left, sw: r('lang').left,
                       status: r('status').right };
            })()""")
            assert box["preview"] < box["map"], box        # mirrored: the preview on the left
            assert box["sw"] < 100, box                   # the switch at the line's start
            # The map itself is not mirrored: its right half is still x > 0 (happy at the
            # top right, as everywhere).
            m = await page.query_selector("#map")
            r = await m.bounding_box()
            await page.mouse.click(r["x"] + r["width"] * 0.9, r["y"] + r["height"] * 0.1)
            await js_until(page, "window.emolinkMap.point[0] > 0.5 && "
                           "window.emolinkMap.point[1] > 0.5", what="top right is x, y > 0")
            assert await page.text_content("#showing") == "شعورك الآن: سعادة"
            assert page.emolink_errors == []
    run(main())


def test_the_language_switch_is_remembered_over_the_browsers_own() -> None:
    async def main() -> None:
        async with running_hub() as hub, chromium(locale="en-US") as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            page = await open_page(ctx, f"{base}/")
            await js_until(page, "!document.getElementById('join').hidden", what="join form")
            assert await html_lang(page) == ("en", "ltr")
            assert await page.text_content("button[type=submit]") == "Join"
            await page.select_option("#lang", "ja")
            await page.wait_for_url("**lang=ja*")
            await js_until(page, "document.documentElement.lang === 'ja'", what="ja")
            other = await open_page(ctx, f"{base}/?room=r&name=Aiko")   # no ?lang=: stored
            await js_until(other, MAP + "state === 'joined'", what="joined")
            assert await html_lang(other) == ("ja", "ltr")
            assert (await other.text_content("#showing") or "").startswith("今の気持ち")
            assert page.emolink_errors == [] and other.emolink_errors == []
    run(main())


def test_each_refusal_is_its_own_plain_sentence_with_its_own_advice() -> None:
    """A full class link says the class is full, an expired one that it expired, a missing
    one that the class needs a link: one sentence each, no hub, token or role."""
    en, ja = translator("en"), translator("ja")

    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium(locale="en-US") as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            one = mint_class_token(SECRET, "7b", 1)
            first = await open_page(ctx, f"{base}/?room=7b&token={one}&name=Aiko")
            await js_until(first, MAP + "state === 'joined'", what="A joins")
            expired = mint_token(SECRET, "7b", "Ben", "sender", ttl=60, now=0)
            cases = [(f"{base}/?room=7b&token={one}&name=Chloe", "refusal.class_full", "en"),
                     (f"{base}/?room=7b&token={one}&name=Chloe&lang=ja", "refusal.class_full",
                      "ja"),
                     (f"{base}/?token={expired}", "refusal.expired", "en"),
                     (f"{base}/?room=7b&name=Dan", "refusal.needs_link", "en"),
                     (f"{base}/?room=7b&name=Dan&lang=ja", "refusal.needs_link", "ja")]
            for url, key, lang in cases:
                page = await open_page(ctx, url, 375, 667)
                await js_until(page, MAP + "state === 'refused'", what=key)
                banner = await page.text_content("#banner") or ""
                assert banner == (en if lang == "en" else ja)(key), (url, banner)
                status = await page.text_content("#status") or ""
                for jargon in ("hub", "token", "role", "not allowed"):
                    assert jargon not in (banner + status).lower(), (jargon, banner, status)
                assert await page.evaluate("window.emolinkMap.enabled") is False
                await page.close()
    assert en("refusal.class_full") == "The class is full: ask your teacher."
    run(main())


def test_axe_finds_nothing_on_the_japanese_and_arabic_pages() -> None:
    from .test_web_class import AXE, AXE_RUN

    async def main() -> None:
        async with running_hub() as hub, chromium(bypass_csp=True) as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            for lang in ("ja", "ar"):
                joined = (f"document.documentElement.lang === '{lang}' && "
                          "!document.getElementById('join').hidden")
                for url, ready in ((f"{base}/?lang={lang}", joined),
                                   (f"{base}/?room=c&name=Ben&lang={lang}",
                                    MAP + "state === 'joined'")):
                    page = await open_page(ctx, url)
                    await js_until(page, ready, what=url)
                    assert await html_lang(page) == (lang, "rtl" if lang == "ar" else "ltr")
                    await page.add_script_tag(path=str(AXE))
                    violations = await page.evaluate(AXE_RUN)
                    assert violations == [], (url, violations)
                    await page.close()
    run(main())


def test_the_study_in_japanese_shows_the_papers_words_and_keeps_the_labels(
        tmp_path: Path) -> None:
    """The participant reads 幸福 .. 無感情 and どれでもない; the researcher's CSV gets the
    set's own labels, whatever the page's language."""
    from emolink.model import EmotionModel
    from emolink.model.teaching import load_teaching
    from emolink.study.server import Study, StudyServer

    out = tmp_path / "answers.csv"
    study = Study(load_teaching("paper-v2"), "paper-v2", EmotionModel.builtin("paper-v2").data,
                  (128,), out)

    async def main() -> None:
        async with StudyServer(study).running() as srv, chromium(locale="ja-JP") as ctx:
            page = await open_page(ctx, f"http://127.0.0.1:{srv.port}/", 375, 667)
            await js_until(page, "window.emolinkStudy && window.emolinkStudy.step === 'intro'",
                           what="the intro")
            assert await html_lang(page) == ("ja", "ltr")
            assert await english_left(page, set()) == []
            await page.click("#begin")
            words = await page.eval_on_selector_all("#words label", "ls => ls.map(l => "
                                                    "l.textContent.trim())")
            assert words == ["幸福", "驚き", "怒り", "悲しみ", "無感情", "どれでもない"], words
            assert await english_left(page, set()) == []
            await page.click("#next")
            assert await page.text_content("#error") == "先に言葉を選んでください。"
            await page.click("#words label >> nth=3")        # 悲しみ
            await page.click("#next")
            await js_until(page, "window.emolinkStudy.step === 'place'", what="place")
            assert "「悲しみ」を選びました" in (await page.text_content("#progress") or "")
            assert await english_left(page, {"x", "y"}) == []
            await page.keyboard.press("4")
            await page.click("#next")
            await js_until(page, "window.emolinkStudy.sent === 1", what="saved")
            assert page.emolink_errors == []
    run(main())
    assert ",sadness," in out.read_text(encoding="utf-8")


def test_the_class_notices_and_the_teachers_controls_speak_the_pages_language() -> None:
    """The recorded line, the expiry warning (the hub's "your link expires in N minutes" said
    again with CLDR plurals), the removed sentence and the teacher's remove/readmit words."""
    words = """(async () => {
      const n = await import('/app/classnotices.js');
      const c = await import('/app/classcontrols.js');
      return [n.WORDS.recorded('先生').join(''), n.WORDS.expiring('your link expires in 1 minute'),
              n.WORDS.expiring('your link expires in 5 minutes'), n.WORDS.removed,
              c.WORDS.remove, c.WORDS.readmit, c.WORDS.confirm('\\u2068Aiko\\u2069')];
    })()"""

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            got = {}
            for lang in ("en", "ja", "ar"):
                page = await open_page(ctx, f"{base}/?lang={lang}")
                await js_until(page, f"document.documentElement.lang === '{lang}'", what=lang)
                got[lang] = await page.evaluate(words)
                await page.close()
            assert got["en"][:3] == ["This class is recorded by 先生.",
                                     "Your link expires in 1 minute: ask your teacher for a new "
                                     "link before then.",
                                     "Your link expires in 5 minutes: ask your teacher for a new "
                                     "link before then."]
            assert got["ja"][1:3] == [
                "リンクの有効期限まであと1分です。それまでに先生に新しいリンクをもらってください。",
                "リンクの有効期限まであと5分です。それまでに先生に新しいリンクをもらってください。"]
            assert got["ja"][0] == "この授業は記録されています（記録: 先生）。"
            assert got["ja"][4:6] == ["授業から外す", "戻す"]
            assert got["ar"][1].startswith("تنتهي صلاحية رابطك بعد دقيقة واحدة")
            assert got["ar"][2].startswith("تنتهي صلاحية رابطك بعد 5 دقائق")
            for lang in ("ja", "ar"):
                assert not LATIN_WORD.search("".join(got[lang]).replace("Aiko", "")), got[lang]
    run(main())
