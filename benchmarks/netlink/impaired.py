"""The impaired side (run in the client's namespace): the delay proxy, a Receiver, a Sender.

Both clients are the project's own (``emolink.receiver.Receiver``, ``emolink.sender.Sender``)
and reach the hub through the delay proxy, whose upstream leg crosses the shaped veth. Logged:
every point the receiver is shown (frames, snapshots included), every leave it sees, every
point the sender sends, the receiver's whole table ten times a second, and both clients' state,
reconnect count and participant id (WELCOME) twenty times a second.

``python -m benchmarks.netlink.impaired '{"hub": ["10.77.0.1", 8765], ...}'``
"""

from __future__ import annotations

import asyncio
import json
import sys
import time
from typing import Any

import numpy as np

from emolink.protocol import Frame
from emolink.receiver import Receiver
from emolink.reconnect import ClientState, ReconnectingClient
from emolink.sender import Sender
from emolink.sender.motion import Wander

from .child import Log, qcode, ready_then_go, save, sleep_until
from .proxy import DelayProxy

STATE_EVERY_S = 0.05
TABLE_EVERY_S = 0.1
MOVE_EVERY_S = 0.02


class Seen:
    """What the impaired receiver is shown: points and leaves, with arrival times."""

    def __init__(self) -> None:
        self.points = Log()
        self.leaves = Log()

    def on_frame(self, frame: Frame, now: float) -> None:
        for pid in frame.leaves:
            self.leaves.add(pid, 0, now)
        rec = frame.records(2)
        for pid, q in zip(rec["id"].tolist(), rec["q"], strict=True):
            self.points.add(pid, qcode(q), now)


def stalled(client: ReconnectingClient) -> bool:
    """Whether the client says it has noticed its link is gone: not joined, or (once clients
    have a liveness check of their own) a ``stalled`` flag."""
    return client.state is not ClientState.JOINED or bool(getattr(client, "stalled", False))


class States:
    """Both clients' state over time (a row every ``STATE_EVERY_S``): t, then stalled,
    reconnects and participant id per client, then the frames the receiver has had."""

    def __init__(self, clients: list[ReconnectingClient]) -> None:
        self.clients = clients
        self.rows: list[list[float]] = []

    def sample(self, now: float) -> None:
        row = [now]
        for c in self.clients:
            pid = c.welcome.participant_id if getattr(c, "welcome", None) else 0  # type: ignore
            row += [float(stalled(c)), float(c.reconnects), float(pid)]
        receiver = self.clients[0]
        assert isinstance(receiver, Receiver)
        self.rows.append([*row, float(receiver.frames)])


async def sample(receiver: Receiver, states: States, tables: list[tuple[float, Any, Any]],
                 until: float) -> None:
    next_table = 0.0
    while (now := time.monotonic()) < until:
        states.sample(now)
        if now >= next_table:
            ids, _, _, _, _ = receiver.copy_state()
            with receiver.lock:
                q = receiver.table.q[:receiver.table.n].copy()
            tables.append((now, np.array(ids, dtype=np.int32),
                           (q[:, 0].astype(np.int32) << 8) | q[:, 1]))
            next_table = now + TABLE_EVERY_S
        await asyncio.sleep(STATE_EVERY_S)


async def move(sender: Sender, t0: float, until: float) -> None:
    walk = Wander(seed=7)
    while (now := time.monotonic()) < until:
        sender.set_point(*walk.at(now - t0))
        await asyncio.sleep(MOVE_EVERY_S)


async def main(cfg: dict[str, Any]) -> None:
    proxy = DelayProxy((cfg["hub"][0], cfg["hub"][1]), cfg["delay_s"], cfg["jitter_s"])
    await proxy.start()
    url = f"ws://127.0.0.1:{proxy.port}"
    seen = Seen()
    receiver = Receiver(url, cfg["room"], name="impaired viewer", on_frame=seen.on_frame)
    sends = Log()
    sender = Sender(url, cfg["room"], "impaired sender",
                    on_sent=lambda q, t: sends.add(sender.participant_id, qcode(q), t))
    clients: list[ReconnectingClient] = [receiver] + ([sender] if cfg["sender"] else [])
    for c in clients:
        c.start()
    if cfg["sender"]:
        sender.set_point(0.0, 0.0)
    await asyncio.gather(*(c.wait_connected(60.0) for c in clients))
    t0 = await ready_then_go({"sender": sender.participant_id if cfg["sender"] else 0})
    states = States(clients)
    tables: list[tuple[float, Any, Any]] = []
    end = t0 + cfg["move_s"] + cfg["settle_s"]
    jobs = [sample(receiver, states, tables, end)]
    if cfg["sender"]:
        jobs.append(move(sender, t0, t0 + cfg["move_s"]))
    await asyncio.gather(*jobs)
    await sleep_until(end)
    ids = np.concatenate([ids for _, ids, _ in tables]) if tables else np.zeros(0, np.int32)
    qs = np.concatenate([q for _, _, q in tables]) if tables else np.zeros(0, np.int32)
    save(cfg["out"], {"t0": t0, "proxy_connections": proxy.connections,
                      "hub_closed_at": proxy.hub_closed_at,
                      "sender_reason": sender.reason, "receiver_reason": receiver.reason},
         **seen.points.arrays("seen"), **seen.leaves.arrays("seenleave"),
         **sends.arrays("send"), states=np.array(states.rows),
         table_t=np.array([t for t, _, _ in tables]),
         table_n=np.array([len(i) for _, i, _ in tables]), table_id=ids, table_q=qs)
    for c in clients:
        await c.close()
    await proxy.close()
    print("done", flush=True)


if __name__ == "__main__":
    asyncio.run(main(json.loads(sys.argv[1])))
