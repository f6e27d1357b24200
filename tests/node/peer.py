"""A Python peer for the Node tests: the package's own Sender or Receiver, reporting as JSON lines
on stdout until stdin closes.

    peer.py send URL ROOM NAME X Y      join, send (X, Y), print {"joined": id}
    peer.py receive URL ROOM            print {"people": [[id, name, [qx, qy], stale], ...]}
                                        whenever the room's table changes
"""

from __future__ import annotations

import asyncio
import json
import sys

from emolink.protocol import quantise
from emolink.receiver import Receiver
from emolink.sender import Sender


def say(value: object) -> None:
    print(json.dumps(value), flush=True)


async def stdin_closed() -> None:
    await asyncio.get_running_loop().run_in_executor(None, sys.stdin.read)


async def send(url: str, room: str, name: str, x: float, y: float) -> None:
    async with Sender(url, room, name) as me:
        me.set_point(x, y)
        await me.wait_connected()
        say({"joined": me.participant_id})
        await stdin_closed()


async def receive(url: str, room: str) -> None:
    async with Receiver(url, room) as r:
        async def report() -> None:
            last = None
            while True:
                ids, names, points, stale, _ = r.copy_state()
                now = [[int(i), n, list(quantise(p)), bool(s)]
                       for i, n, p, s in zip(ids, names, points, stale, strict=True)]
                if now != last:
                    say({"people": now})
                    last = now
                await asyncio.sleep(0.02)
        task = asyncio.create_task(report())
        await stdin_closed()
        task.cancel()


def main() -> None:
    mode, *args = sys.argv[1:]
    if mode == "send":
        asyncio.run(send(args[0], args[1], args[2], float(args[3]), float(args[4])))
    else:
        asyncio.run(receive(args[0], args[1]))


if __name__ == "__main__":
    main()
