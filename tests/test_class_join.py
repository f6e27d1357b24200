"""Joining a class: a class token (one link, each student types a name, at most N), a roster's
links with QR codes, and the links a hub prints at start."""

from __future__ import annotations

import asyncio
import csv
import os
import subprocess
import sys
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from benchmarks.browser import chromium
from emolink.errors import AuthError
from emolink.hub.auth import (
    mint_class_token,
    mint_token,
    verify_token,
)
from emolink.receiver import Receiver
from emolink.sender import Sender
from emolink.web.links import start_lines

from .helpers import running_hub, until
from .test_web_browser import SECRET, js_until, open_page, run


def token_cmd(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "emolink", "token", *args],
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, "EMOLINK_SECRET": SECRET, **(env or {})})


def test_a_class_token_lets_each_student_choose_a_name() -> None:
    claims = verify_token(SECRET, mint_class_token(SECRET, "7b", 2))
    assert claims.chooses_name and claims.name == "" and claims.max_seats == 2
    aiko, ben = claims.for_name("Aiko"), claims.for_name("Ben")
    assert (aiko.name, ben.name) == ("Aiko", "Ben") and aiko.token != ben.token
    for bad in ("", "   ", "x" * 65, "a\x00b"):
        with pytest.raises(AuthError):
            claims.for_name(bad)
    named = verify_token(SECRET, mint_token(SECRET, "7b", "Dana", "sender"))
    assert named.for_name("Someone else").name == "Dana"         # a named token keeps its name
    # The seats themselves (at most N, held ones too; a name once) are the directory's:
    # test_attacks4_seats.py.


def test_one_class_link_lets_students_type_their_names_and_stops_at_its_limit() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium() as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            r = token_cmd("--room", "7b", "--class", "2", "--link", "--hub-url", base)
            assert r.returncode == 0, r.stderr
            link = r.stdout.strip()
            assert link.startswith(f"{base}/?room=7b&token=")
            host = mint_token(SECRET, "7b", "teacher", "host")
            async with Receiver(hub.url, "7b", token=host) as rx:
                await rx.wait_connected()
                pages = []
                for name in ("Aiko", "Ben", "Chloé"):
                    page = await open_page(ctx, link, 390, 844)
                    assert await page.evaluate("document.getElementById('room').readOnly")
                    await page.fill("#name", name)
                    await page.click("button[type=submit]")
                    await page.wait_for_url("**name=*")
                    pages.append(page)
                await js_until(pages[0], "window.emolinkMap.state === 'joined'", what="A")
                await js_until(pages[1], "window.emolinkMap.state === 'joined'", what="B")
                await until(lambda: sorted(rx.table.names) == ["Aiko", "Ben"], what="names")
                await js_until(pages[2], "window.emolinkMap.state === 'refused'", what="full")
                assert await pages[2].text_content("#banner") == \
                    "The class is full: ask your teacher."
    run(main())


def test_a_roster_writes_a_link_and_a_qr_code_per_student(tmp_path: Path) -> None:
    roster = tmp_path / "names.txt"
    roster.write_text("# class 7b\nAiko\n山田 花子\n\nValentina Schwarzenberger-Hohenlohe\n",
                      encoding="utf-8")

    async def main() -> None:
        async with running_hub(secret=SECRET) as hub:
            r = token_cmd("--room", "7b", "--roster", str(roster), "--hub-url",
                          f"http://127.0.0.1:{hub.port}")
            assert r.returncode == 0, r.stderr
            assert r.stdout.startswith("3 links: wrote ")
            rows = list(csv.reader((tmp_path / "names.csv").open(encoding="utf-8")))
            assert rows[0] == ["name", "link"] and [r[0] for r in rows[1:]] == [
                "Aiko", "山田 花子", "Valentina Schwarzenberger-Hohenlohe"]
            page = (tmp_path / "names.html").read_text(encoding="utf-8")
            assert page.count("<svg") == 3 and "山田 花子" in page
            # A student's link admits exactly that student, under the roster's name.
            token = parse_qs(urlsplit(rows[2][1]).query)["token"][0]
            host = mint_token(SECRET, "7b", "teacher", "host")
            async with Receiver(hub.url, "7b", token=host) as rx, \
                    Sender(hub.url, "7b", "ignored", token=token) as s:
                await s.wait_connected()
                await until(lambda: rx.table.names == ["山田 花子"], what="the roster's name")
    asyncio.run(main())
    bad = tmp_path / "bad.txt"
    bad.write_text("Aiko\nAiko\n", encoding="utf-8")
    r = token_cmd("--room", "7b", "--roster", str(bad))
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1
    assert "line 2 'Aiko': the name of line 1 again" in r.stderr


def test_a_roster_with_bad_lines_lists_every_one_and_writes_nothing(tmp_path: Path) -> None:
    roster = tmp_path / "names.txt"
    long = "Valentina Schwarzenberger-Hohenlohe-Waldenburg und Schillingsfürst"
    assert len(long.encode()) == 67
    roster.write_text(f"# class 7b\nAiko\n\n{long}\nBen\naiko\nAi\u200bko\n{'x' * 64}\n"
                      f"{'é' * 33}\n", encoding="utf-8-sig")        # a spreadsheet's BOM too
    r = token_cmd("--room", "7b", "--roster", str(roster))
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "4 line(s) to fix, nothing written" in r.stderr
    assert "line 4 'Valentina Schwarzen…': 67 bytes (at most 64)" in r.stderr
    assert "line 6 'aiko': the name of line 2 again" in r.stderr
    assert "line 7 'Ai\\u200bko': a name may not contain invisible" in r.stderr
    assert "line 9 " in r.stderr and "66 bytes (at most 64)" in r.stderr      # 33 x 2 bytes
    assert "line 8" not in r.stderr and "line 2 " not in r.stderr.split("again")[-1]
    assert not (tmp_path / "names.csv").exists() and not (tmp_path / "names.html").exists()


def test_a_rosters_cards_fill_printed_a4_pages_three_a_row(tmp_path: Path) -> None:
    """names.html printed by Chromium to PDF, the pages drawn by pdftoppm: 30 cards are 3
    pages of 3 columns and 4 rows, the cards reaching the bottom of each full page."""
    names = ["Aiko", "山田 花子", "سارا أحمد", "Valentina Schwarzenberger-Hohenlohe"] + [
        f"Student {i}" for i in range(26)]
    roster = tmp_path / "names.txt"
    roster.write_text("\n".join(names) + "\n", encoding="utf-8")
    r = token_cmd("--room", "7b", "--roster", str(roster), "--hub-url", "http://192.0.2.7:8765")
    assert r.returncode == 0, r.stderr

    async def main() -> None:
        async with chromium() as ctx:
            page = await ctx.new_page()
            await page.goto((tmp_path / "names.html").as_uri())
            await page.pdf(path=str(tmp_path / "names.pdf"), prefer_css_page_size=True)
    run(main())
    dpi = 50
    subprocess.run(["pdftoppm", "-r", str(dpi), "-png", str(tmp_path / "names.pdf"),
                    str(tmp_path / "page")], check=True, timeout=60)
    pages = sorted(tmp_path.glob("page-*.png"))
    assert len(pages) == 3
    mm = dpi / 25.4
    for i, path in enumerate(pages):
        ink = np.asarray(Image.open(path).convert("L")) < 200
        assert abs(ink.shape[0] - 297 * mm) < 3 and abs(ink.shape[1] - 210 * mm) < 3
        rows = runs(ink.any(axis=1))
        cards = 12 if i < 2 else 6
        assert len(rows) == cards // 3, (path, rows)
        for top, bottom in rows:
            assert 60 * mm < bottom - top < 70 * mm, (path, rows)     # each row of cards
            wide = [r for r in runs(ink[top:bottom].any(axis=0)) if r[1] - r[0] > 30 * mm]
            assert len(wide) == 3, (path, wide)                 # three cards' contents a row
        if cards == 12:                      # a full page: the cards reach its bottom margin
            assert ink.shape[0] - rows[-1][1] < 13 * mm, (path, rows)


def runs(flags: NDArray[np.bool_], bridge: float = 5) -> list[tuple[int, int]]:
    """The [start, end) runs of True in ``flags``, across gaps shorter than ``bridge`` (a
    dashed border's)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(np.int8), [0]])))
    out: list[tuple[int, int]] = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if out and a - out[-1][1] < bridge:
            out[-1] = (out[-1][0], int(b))
        else:
            out.append((int(a), int(b)))
    return out


def test_links_name_the_hubs_real_port() -> None:
    r = token_cmd("--room", "7b", "--name", "Aiko", "--link", env={"EMOLINK_PORT": "9123"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("http://127.0.0.1:9123/?room=7b&name=Aiko&token="), r.stdout
    lines = start_lines("127.0.0.1", 9123, private=False, room="7b")
    assert lines[0].startswith("students: http://127.0.0.1:9123/")
    assert "http://127.0.0.1:9123/view?room=7b&mood=1" in lines[1]
    lines = start_lines("0.0.0.0", 8765, private=True)
    assert "--class" in lines[0] and "0.0.0.0" not in " ".join(lines)
