"""The end of a class (issue 32, item 14), over a real hub: the teacher's grid in Chromium (its
End class button), `emolink class end`, a student's map page, a Python Receiver, `emolink
record`; and the student's Leave button."""

from __future__ import annotations

import asyncio
import os
import sys
import time
from pathlib import Path

from benchmarks.browser import chromium
from emolink.clientcore import ClientState
from emolink.hub.auth import mint_token
from emolink.protocol import Frame
from emolink.receiver import Receiver
from emolink.reconnect import RefusedError
from emolink.record.mcapio import read_recording
from emolink.sender import Sender

from .helpers import running_hub, until
from .test_web_browser import SECRET, js_until, open_page, run

ENDED = "the class has ended"


def _token(name: str, role: str) -> str:
    return mint_token(SECRET, "c", name, role)


def test_the_end_class_button_ends_it_for_every_page_and_client_and_closes_the_room() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium() as ctx, \
                Receiver(hub.url, "c", token=mint_token(SECRET, "c", "rx", "viewer")) as rx:
            await rx.wait_connected()
            base = f"http://127.0.0.1:{hub.port}"
            student = await open_page(ctx, f"{base}/?token={_token('Aiko', 'sender')}")
            viewer = await open_page(ctx, f"{base}/view?token={_token('V', 'viewer')}")
            teacher = await open_page(ctx, f"{base}/view?token={_token('T', 'host')}")
            await until(lambda: "Aiko" in rx.table.names, what="the student joins")
            await js_until(teacher, "window.emolinkView.state === 'joined'", what="grid joined")
            await js_until(viewer, "window.emolinkView.state === 'joined'", what="viewer joined")
            assert await viewer.evaluate("document.getElementById('end-class').hidden"), \
                "a viewer's grid offers to end the class"
            assert not await teacher.evaluate("document.getElementById('end-class').hidden")
            teacher.on("dialog", lambda d: asyncio.ensure_future(d.accept()))
            await teacher.click("#end-class")
            await js_until(student, "window.emolinkMap.state === 'closed'", what="student stops")
            assert await student.evaluate("window.emolinkMap.reason") == ENDED
            banner = await student.evaluate("document.getElementById('banner').textContent")
            assert banner == "The class has ended: you can close this page.", banner
            assert await student.evaluate("document.getElementById('leave').disabled")
            for page in (teacher, viewer):
                await js_until(page, "window.emolinkView.state === 'closed'", what="grid stops")
            await until(lambda: rx.closed, what="the Receiver stops")
            assert rx.reason == ENDED and rx.core.state is ClientState.CLOSED
            assert not hub.directory.rooms, "the room is still open"
            connects = await student.evaluate("window.emolinkMap.connects")
            await asyncio.sleep(1.5)                     # nobody comes back by themselves
            assert await student.evaluate("window.emolinkMap.connects") == connects
            assert not hub.directory.rooms
            late = Sender(hub.url, "c", "Ben", token=mint_token(SECRET, "c", "Ben", "sender"))
            try:
                late.start()
                try:
                    await late.wait_connected(5)
                    raise AssertionError("a HELLO to an ended class was let in")
                except RefusedError as exc:
                    assert ENDED in str(exc)
            finally:
                await late.close()
            for page in (student, teacher, viewer):
                assert not page.emolink_errors, page.emolink_errors
    run(main())


def test_emolink_class_end_stops_a_recording_which_finishes_its_file(tmp_path: Path) -> None:
    env = {**os.environ, "EMOLINK_SECRET": SECRET}
    out = tmp_path / "class.mcap"

    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, \
                Sender(hub.url, "c", "Aiko", token=mint_token(SECRET, "c", "Aiko", "sender")) as s:
            await s.wait_connected()
            rec = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "record", "--url", hub.url, "--room", "c",
                "--out", str(out), env=env, stdout=asyncio.subprocess.PIPE,
                stderr=asyncio.subprocess.PIPE)
            await until(lambda: "c" in hub.directory.rooms
                        and len(hub.directory.rooms["c"].viewers) == 1, timeout=20,
                        what="the recorder joins")
            await asyncio.sleep(0.5)
            t0 = time.monotonic()
            end = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "class", "end", "--url", hub.url, "--room",
                "c", env=env, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            said, err = await asyncio.wait_for(end.communicate(), 30)
            assert end.returncode == 0, err.decode()
            assert "the class in room c has ended" in said.decode()
            rec_out, rec_err = await asyncio.wait_for(rec.communicate(), 15)
            assert rec.returncode == 0, rec_err.decode()
            assert ENDED in rec_err.decode() and "wrote" in rec_out.decode()
            assert time.monotonic() - t0 < 15
            await until(lambda: s.core.state is ClientState.CLOSED, what="the sender stops")
            assert s.reason == ENDED
    run(main())
    recording = read_recording(out)                     # a finished file, read back whole
    assert any(isinstance(m, Frame) and (pid_name := dict(m.joins)) and "Aiko" in
               pid_name.values() for _, m in recording.messages)


def test_the_leave_button_is_a_clean_leave() -> None:
    async def main() -> None:
        async with running_hub(resume_grace=30.0) as hub, chromium() as ctx, \
                Receiver(hub.url, "r") as rx:
            await rx.wait_connected()
            page = await open_page(ctx, f"http://127.0.0.1:{hub.port}/?room=r&name=Aiko")
            await until(lambda: "Aiko" in rx.table.names, what="the student joins")
            await page.click("#leave")
            await js_until(page, "window.emolinkMap.state === 'closed'", what="left")
            await until(lambda: "Aiko" not in rx.table.names, what="the face goes at once")
            assert not hub.directory.holding, "a Leave held the seat as if the link was lost"
            banner = await page.evaluate("document.getElementById('banner').textContent")
            assert "left the class" in banner, banner
            assert not page.emolink_errors, page.emolink_errors
    run(main())


def test_a_notice_from_the_grid_shows_on_every_students_map() -> None:
    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, chromium() as ctx:
            base = f"http://127.0.0.1:{hub.port}"
            student = await open_page(ctx, f"{base}/?token={_token('Aiko', 'sender')}")
            viewer = await open_page(ctx, f"{base}/view?token={_token('V', 'viewer')}")
            teacher = await open_page(ctx, f"{base}/view?token={_token('T', 'host')}")
            await js_until(student, "window.emolinkMap.state === 'joined'", what="joined")
            await js_until(teacher, "window.emolinkView.state === 'joined'", what="grid")
            await js_until(viewer, "window.emolinkView.state === 'joined'", what="viewer")
            assert await viewer.evaluate("document.getElementById('notice-form').hidden")
            assert await student.evaluate("document.getElementById('notice').hidden")
            await teacher.fill("#notice-text", "Look at slide 3, please")
            await teacher.press("#notice-text", "Enter")
            await js_until(student, "window.emolinkMap.notice", what="the notice arrives")
            shown = await student.evaluate("""(() => {
              const n = document.getElementById('notice');
              return { hidden: n.hidden, text: n.textContent };
            })()""")
            assert not shown["hidden"] and shown["text"] == \
                "From your teacher: Look at slide 3, please", shown
            assert await teacher.evaluate("document.getElementById('notice-text').value") == ""
            for page in (student, teacher, viewer):
                assert not page.emolink_errors, page.emolink_errors
    run(main())
