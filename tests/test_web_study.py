"""The recognition study in Chromium (issue 29, item 6): a participant on a phone-sized page
answers every trial with scripted choices (right, wrong and "none of these"; the first trial by
keyboard alone, the rest by clicks at known points), the answers land in the researcher's CSV
only, and the report's confusion matrix, accuracies and placement errors equal the script's.
axe-core finds nothing on the page's three steps."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.browser import chromium
from emolink.cli import main as cli
from emolink.model import EmotionModel
from emolink.model.teaching import load_teaching
from emolink.study.plan import NONE, Trial
from emolink.study.report import read_answers
from emolink.study.server import Study, StudyServer
from emolink.study.stats import study_stats

from .test_web_browser import DOCS, js_until, open_page, run, screenshot
from .test_web_class import AXE, AXE_RUN

W, H = 375, 667
PAPER = load_teaching("paper-v2")
WORDS = (*PAPER.labels, NONE)
OFFSET = 0.2


def scripted_word(t: Trial) -> str:
    """Right at 256 px; at 48 px surprise is "none of these" and anger is read as sadness; a
    face between two is given the first one's word."""
    s = t.stimulus
    if s.kind == "between":
        return s.shown.split("+")[0]
    if t.size == 48 and s.shown == "surprise":
        return NONE
    if t.size == 48 and s.shown == "anger":
        return "sadness"
    return s.shown


def scripted_place(t: Trial) -> tuple[float, float]:
    """OFFSET map units from the truth along x, towards the centre."""
    x, y = t.stimulus.point
    return (x - OFFSET if x > 0 else x + OFFSET, y)


async def axe(page: Any, where: str) -> None:
    await page.add_script_tag(path=str(AXE))
    violations = await page.evaluate(AXE_RUN)
    assert violations == [], (where, violations)


async def by_keyboard(page: Any, t: Trial) -> None:
    """Space picks the first word, the right arrow moves along the group, Enter goes on; on
    the map the arrows move 0.05 a press, Enter sends."""
    await page.focus("#word-0")
    await page.keyboard.press("Space")
    for _ in range(WORDS.index(scripted_word(t))):
        await page.keyboard.press("ArrowRight")
    await page.keyboard.press("Enter")
    await js_until(page, "window.emolinkStudy.step === 'place' && "
                   "document.activeElement.id === 'map'", what="the map, focused")
    x, y = scripted_place(t)
    for value, plus, minus in ((x, "ArrowRight", "ArrowLeft"), (y, "ArrowUp", "ArrowDown")):
        for _ in range(round(abs(value) / 0.05)):
            await page.keyboard.press(plus if value > 0 else minus)
    await page.keyboard.press("Enter")


async def pick_word(page: Any, t: Trial) -> None:
    await page.check(f"input[name=word][value=\"{scripted_word(t)}\"]")
    await page.click("#next")
    await js_until(page, "window.emolinkStudy.step === 'place'", what="the place step")


async def place(page: Any, t: Trial) -> None:
    box = await page.evaluate("document.getElementById('map').getBoundingClientRect().toJSON()")
    pad = await page.evaluate("window.emolinkStudy.pad")
    x, y = scripted_place(t)
    cx = box["left"] + pad + (x + 1) / 2 * (box["width"] - 2 * pad)
    cy = box["top"] + pad + (1 - y) / 2 * (box["height"] - 2 * pad)
    await page.mouse.click(cx, cy)
    await page.click("#next")


def test_a_scripted_participant_on_a_phone_gets_the_report_the_script_says(
        tmp_path: Path) -> None:
    out = tmp_path / "answers.csv"
    study = Study(PAPER, "paper-v2", EmotionModel.builtin("paper-v2").data, (48, 256), out)
    requests: list[str] = []

    async def main() -> None:
        async with StudyServer(study).running() as srv, chromium(bypass_csp=True) as ctx:
            base = f"http://127.0.0.1:{srv.port}"
            page = await open_page(ctx, base + "/", W, H)
            page.on("request", lambda r: requests.append(r.url))
            await js_until(page, "window.emolinkStudy.step === 'intro'", what="the intro")
            await axe(page, "intro")
            await page.click("#begin")
            (pid,) = study.participants
            plan = study.participants[pid].plan
            for t in plan:
                await js_until(page, f"window.emolinkStudy.step === 'word' && "
                               f"window.emolinkStudy.index === {t.index}", what=f"trial {t.index}")
                shown = await page.evaluate("window.emolinkStudy.trial")
                assert shown == {"point": list(t.stimulus.point), "size": t.size}
                face = await page.evaluate("document.getElementById('face')"
                                           ".getBoundingClientRect().toJSON()")
                assert round(face["width"]) == t.size and face["right"] <= W
                if t.index == 0:
                    await axe(page, "a word")
                    await by_keyboard(page, t)
                else:
                    if t.index == 1:         # a bare Next says what is missing, sends nothing
                        await page.click("#next")
                        assert await page.text_content("#error") == "Pick a word first."
                    await pick_word(page, t)
                    if t.index == 2:
                        await axe(page, "the map")
                        assert await page.evaluate("document.documentElement.scrollWidth") <= W
                        DOCS.mkdir(parents=True, exist_ok=True)
                        img = await screenshot(page, DOCS / "study-phone.png")
                        assert img.shape[1] == W and img.std() > 10
                    await place(page, t)
                await js_until(page, f"window.emolinkStudy.sent === {t.index + 1}",
                               what=f"answer {t.index}")
            await js_until(page, "window.emolinkStudy.step === 'done'", what="the end")
            assert "Thank you" in await page.text_content("#done")
            renderer = await page.evaluate("window.emolinkStudy.renderer")
            assert renderer in ("webgl", "2d") and page.emolink_errors == []
    run(main(), 110)
    assert requests and all(u.startswith("http://127.0.0.1:") for u in requests), requests

    # The report of the file against the script.
    answers = read_answers(out)
    plan = next(iter(study.participants.values())).plan
    assert [a.trial.index for a in answers] == [t.index for t in plan]
    stats = {s.size: s for s in study_stats(answers, PAPER.labels, WORDS)}
    for size in (48, 256, None):
        trials = [t for t in plan if size is None or t.size == size]
        faces = [t for t in trials if t.stimulus.kind == "face"]
        expect = Counter((t.stimulus.shown, scripted_word(t)) for t in faces)
        s = stats[size]
        for i, lb in enumerate(PAPER.labels):
            for j, w in enumerate(WORDS):
                assert s.confusion[i, j] == expect[(lb, w)], (size, lb, w)
            right = expect[(lb, lb)]
            assert s.accuracy[i] == right / sum(expect[(lb, w)] for w in WORDS)
        # Every placement was OFFSET from the truth (clicks: within a pixel of it).
        assert math.isclose(s.error_all, OFFSET, abs_tol=0.01), (size, s.error_all)
    assert stats[256].accuracy.tolist() == [1.0] * 5
    acc48 = dict(zip(PAPER.labels, stats[48].accuracy.tolist(), strict=True))
    assert acc48 == {"happy": 1.0, "surprise": 0.0, "anger": 0.0, "sadness": 1.0,
                     "neutral": 1.0}
    assert stats[48].confusion[PAPER.labels.index("anger"),
                               WORDS.index("sadness")] == 1
    between = stats[None]
    for name, row in zip(between.between, between.between_words, strict=True):
        assert row[WORDS.index(name.split("+")[0])] == 2 == row.sum()
    first = answers[0]                                # the keyboard's: exact steps of 0.05
    assert np.allclose(first.placed, scripted_place(first.trial), atol=1e-4)

    html = tmp_path / "study.html"
    assert cli(["study", "report", str(out), "--out", str(html)]) == 0
    page = html.read_text()
    assert "teaching faces 3 of 5 right" in page and "teaching faces 5 of 5 right" in page
    assert "teaching faces 8 of 10 right" in page


def test_the_page_says_so_when_no_study_serves_it() -> None:
    from .helpers import running_hub

    async def main() -> None:
        async with running_hub() as hub, chromium() as ctx:
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/app/study.html", W, H)
            await js_until(page, "window.emolinkStudy.step === 'error'", what="the refusal")
            assert "emolink study run" in await page.text_content("#error")
    run(main(), 60)
