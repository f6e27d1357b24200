"""Recording a real room: read back equals what a receiver saw; replay converges; SIGKILL and
hub restarts leave a readable file."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from emolink.hub import Hub, HubConfig
from emolink.protocol import Frame, quantise
from emolink.receiver import Receiver
from emolink.record.mcapio import read_recording
from emolink.record.recorder import Recorder
from emolink.record.replay import replay
from emolink.record.timeline import build_timeline
from emolink.sender import Sender
from emolink.sender.motion import Wander

from .helpers import MODEL, running_hub, until

N = 10
WANDER_S = 3.0


async def wander_then_rest(senders: list[Sender], seconds: float) -> dict[str, bytes]:
    """Wander for ``seconds`` at 25 Hz, then rest each sender on a known point."""
    walks = [Wander(seed=i) for i in range(len(senders))]
    t0 = time.monotonic()
    for _ in range(int(seconds * 25)):
        t = time.monotonic() - t0
        for s, w in zip(senders, walks, strict=True):
            s.set_point(*w.at(t))
        await asyncio.sleep(0.04)
    final = {}
    for i, s in enumerate(senders):
        p = (round(-0.9 + 0.18 * i, 2), 0.5 if i % 2 else -0.6)
        s.set_point(*p)
        final[s.name] = quantise(p)
    return final


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A real room (hub on port 0, wandering senders) recorded while a Receiver watches."""
    path = tmp_path_factory.mktemp("rec") / "class.mcap"
    seen: list[tuple[float, Frame]] = []

    async def main() -> dict[str, Any]:
        async with running_hub() as hub:
            rec = Recorder(hub.url, "class", path)
            rec.start()
            await rec.wait_connected()
            async with Receiver(hub.url, "class",
                                on_frame=lambda f, now: seen.append((time.time(), f))) as r:
                await r.wait_connected()
                senders = [Sender(hub.url, "class", f"pupil {i}") for i in range(N)]
                for s in senders:
                    s.start()
                await asyncio.gather(*(s.wait_connected() for s in senders))
                final = await wander_then_rest(senders, WANDER_S)
                names = lambda: {n: r.table.point_of(int(i))  # noqa: E731
                                 for i, n in zip(r.table.ids[:r.table.n], r.table.names,
                                                 strict=True)}
                await until(lambda: names() == final, timeout=10, what="receiver converged")
                await until(lambda: rec.table.snapshot() == r.table.snapshot(), timeout=5)
                await asyncio.sleep(0.3)
                received = names()
                epoch = r.epoch
                # The recording ends with the room as the receiver saw it: closed before the
                # senders leave (their leaves reached it first now and then, once the hub's
                # closes waited for their peers' acknowledgements: a race, not a rule).
                await rec.close()
                await asyncio.gather(*(s.close() for s in senders))
        return {"path": path, "final": final, "received": received, "epoch": epoch,
                "seen": list(seen)}
    return asyncio.run(main())


def test_recording_read_back_equals_what_the_receiver_saw(recorded: dict[str, Any]) -> None:
    rec = read_recording(recorded["path"])
    assert rec.complete and rec.metadata["room"] == "class"
    assert rec.epochs == [recorded["epoch"]]
    assert rec.model is not None and rec.model.weights == MODEL.data
    frames = {f.tick: (t, f) for t, f in rec.frames()}
    seen = [(t, f) for t, f in recorded["seen"] if not f.full]
    assert len(seen) > WANDER_S * 10                  # the room really moved
    # The hub encodes a tick once for every viewer in sync: the same frames, tick by tick.
    matched = 0
    for t, f in seen:
        if f.tick in frames:
            t_rec, f_rec = frames[f.tick]
            assert f_rec.serialize() == f.serialize(), f"tick {f.tick} differs"
            assert abs(t_rec - t) < 0.5                 # receive times, both wall clock
            matched += 1
    assert matched >= 0.95 * len(seen)
    # Rebuilt from the file, the room ends exactly as the receiver's table did.
    tl = build_timeline(rec)
    assert tl.final_by_name() == recorded["received"] == recorded["final"]
    assert sorted(tl.names) == sorted(recorded["final"])
    assert len(tl.t) > N * WANDER_S * 3                # many point updates recorded
    assert len(tl.samples) >= WANDER_S


def test_replay_into_a_fresh_hub_converges_a_receiver(recorded: dict[str, Any]) -> None:
    tl = build_timeline(read_recording(recorded["path"]))

    async def main() -> float:
        async with running_hub() as hub, Receiver(hub.url, "again") as r:
            task = asyncio.create_task(replay(tl, hub.url, "again", speed=4.0, linger_s=20))
            got = lambda: {n: r.table.point_of(int(i))  # noqa: E731
                           for i, n in zip(r.table.ids[:r.table.n], r.table.names, strict=True)}
            took = await until(lambda: got() == recorded["final"], timeout=20,
                               what="replayed state")
            assert set(r.table.names) == set(recorded["final"])     # the original names
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
            await until(lambda: len(r.table) == 0, timeout=10, what="replayers left")
            return took
    took = asyncio.run(main())
    # Four times faster than the recording (which spanned WANDER_S and more).
    span = tl.samples[-1].t - tl.samples[0].t
    assert took < span / 4 + 5


def test_a_killed_recorder_leaves_a_readable_file(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"

    async def main() -> tuple[float, int]:
        async with running_hub() as hub:
            senders = [Sender(hub.url, "k", f"kid {i}") for i in range(5)]
            for s in senders:
                s.start()
            await asyncio.gather(*(s.wait_connected() for s in senders))
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "record", "--url", hub.url, "--room", "k",
                "--out", str(path), "--anonymise", stderr=asyncio.subprocess.DEVNULL)
            walk = asyncio.create_task(wander_then_rest(senders, 30.0))
            await until(lambda: path.exists() and path.stat().st_size > 2000, timeout=20,
                        what="recorder writing chunks")
            await asyncio.sleep(2.5)
            killed_at = time.time()
            os.kill(proc.pid, signal.SIGKILL)
            code = await asyncio.wait_for(proc.wait(), 10)
            walk.cancel()
            await asyncio.gather(*(s.close() for s in senders))
            return killed_at, code
    killed_at, code = asyncio.run(main())
    assert code == -signal.SIGKILL
    rec = read_recording(path)
    assert not rec.complete                           # no footer: it really was cut short
    assert rec.model is not None and len(rec.epochs) == 1
    times = [t for t, _ in rec.frames()]
    assert len(times) > 20
    assert killed_at - times[-1] < 3.0                # at most the open chunk (1 s) is lost
    tl = build_timeline(rec)
    assert sorted(tl.names) == [f"P00{i}" for i in range(1, 6)]   # --anonymise: pseudonyms
    assert rec.metadata["anonymised"] == "yes"


def test_recording_survives_a_hub_restart(tmp_path: Path) -> None:
    path = tmp_path / "restart.mcap"

    async def main() -> None:
        rec: Recorder | None = None
        sender: Sender | None = None
        async with running_hub() as hub:
            port = hub.port
            rec = Recorder(hub.url, "r", path)
            sender = Sender(hub.url, "r", "Aiko")
            rec.start()
            sender.start()
            sender.set_point(0.5, 0.5)
            await until(lambda: rec.table.snapshot() != {} and rec.table.point_of(
                int(rec.table.ids[0])) == quantise((0.5, 0.5)), what="first hub recorded")
        async with Hub(HubConfig(host="127.0.0.1", port=port)).running():
            sender.set_point(-0.5, 0.25)
            await until(lambda: len(rec.epochs) == 2 and rec.table.n == 1 and
                        rec.table.point_of(int(rec.table.ids[0])) == quantise((-0.5, 0.25)),
                        timeout=20, what="second hub recorded")
            await rec.close()                   # (before the sender leaves: its last point)
            await sender.close()
    asyncio.run(main())
    rec = read_recording(path)
    assert rec.complete and len(rec.epochs) == 2 and rec.epochs[0] != rec.epochs[1]
    tl = build_timeline(rec)
    assert tl.names == ["Aiko", "Aiko"]                # one key per epoch
    assert tl.final_by_name() == {"Aiko": quantise((-0.5, 0.25))}
    assert tl.left[0] > tl.joined[0] and tl.joined[1] >= tl.left[0]


SECRET = "a-test-secret-that-is-long-enough-0123456789"


def test_replay_into_a_private_hub_mints_a_token_per_participant(recorded: dict[str, Any]
                                                                   ) -> None:
    """One token is one seat: a shared one made every join replace the last (29 of 30)."""
    from emolink.hub.auth import mint_token

    env = {**os.environ, "EMOLINK_SECRET": SECRET}

    async def main() -> None:
        async with running_hub(secret=SECRET) as hub, \
                Receiver(hub.url, "class", token=mint_token(SECRET, "class", "t", "host")) as r:
            await r.wait_connected()
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "replay", str(recorded["path"]), "--url",
                hub.url, "--room", "class", "--speed", "4", "--linger", "3", env=env,
                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            got = lambda: {n: r.table.point_of(int(i))  # noqa: E731
                           for i, n in zip(r.table.ids[:r.table.n], r.table.names, strict=True)}
            await until(lambda: got() == recorded["final"], timeout=30, what="replayed state")
            out, err = await asyncio.wait_for(proc.communicate(), 60)
            assert proc.returncode == 0, err.decode()
            assert f"replayed {N} participants" in out.decode()
            assert "replaced" not in err.decode() and "error" not in err.decode().lower()
    asyncio.run(main())
    # One --token for a room of ten, and no secret to mint more: one line, exit 2.
    token = mint_token(SECRET, "class", "pupil 0", "sender")
    env.pop("EMOLINK_SECRET")
    r = subprocess.run(
        [sys.executable, "-m", "emolink", "replay", str(recorded["path"]), "--url",
         "ws://127.0.0.1:9", "--room", "class", "--token", token], capture_output=True,
        text=True, timeout=60, env=env)
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "EMOLINK_SECRET" in r.stderr and "10 participants" in r.stderr


def test_replay_from_to_plays_that_part_of_the_lesson(recorded: dict[str, Any]) -> None:
    from emolink.record.timeline import parse_offset, window

    assert [parse_offset(t) for t in ("90", "1:30", "1:02:03", "0.5")] == [90, 90, 3723, 0.5]
    for bad in ("", "a", "1:-2", "1:2:3:4"):
        with pytest.raises(ValueError):
            parse_offset(bad)
    tl = build_timeline(read_recording(recorded["path"]))
    t0 = float(tl.joined.min())
    part = window(tl, 1.0, 2.0)
    want = {}
    for t, k, q in zip(tl.t, tl.key, tl.q, strict=True):
        if t <= t0 + 2.0:
            want[tl.names[int(k)]] = bytes(q)               # the last point by 2 s in
    assert part.final_by_name() == want and len(want) == N
    assert part.t.min() >= t0 + 1.0 and part.t.max() <= t0 + 2.0
    assert want != recorded["final"]                          # not the end of the lesson

    async def main() -> None:
        async with running_hub() as hub, Receiver(hub.url, "part") as r:
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "emolink", "replay", str(recorded["path"]), "--url",
                hub.url, "--room", "part", "--from", "1", "--to", "0:02", "--linger", "3",
                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            got = lambda: {n: r.table.point_of(int(i))  # noqa: E731
                           for i, n in zip(r.table.ids[:r.table.n], r.table.names, strict=True)}
            await until(lambda: got() == want, timeout=20, what="the state 2 s in")
            _, err = await asyncio.wait_for(proc.communicate(), 30)
            assert proc.returncode == 0, err.decode()
    asyncio.run(main())
    r = subprocess.run([sys.executable, "-m", "emolink", "replay", str(recorded["path"]),
                        "--url", "ws://127.0.0.1:9", "--room", "x", "--from", "5", "--to", "2"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "--to must come after --from" in r.stderr
