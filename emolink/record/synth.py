"""A made-up class, recorded without a network: the hub's own ``Room`` logic on a fake clock.

Wandering participants send points at the sender library's rate, the room ticks at 20 Hz, and a
recorder-viewer's messages go straight into a ``RecordingWriter`` with the fake receive times.
Optionally a share of the room drifts into one region for a while (a mood turn), so reports and
alerts have something to show. Used by the recording-size benchmark, tests and the README's
report picture.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..hub import Room
from ..model import EmotionModel
from ..protocol import ROLE_SEND, ROLE_VIEW, Hello, quantise
from ..sender.motion import Wander
from .mcapio import FLUSH_S, RecordingWriter

T0_NS = 1_700_000_000 * 10**9          # the fake clock's start, ns since the Unix epoch


@dataclass(frozen=True)
class MoodTurn:
    """From ``start`` to ``end`` s, ``share`` of the participants glide toward ``point``."""

    start: float
    end: float
    share: float
    point: tuple[float, float] = (-0.7, -0.7)
    ramp_s: float = 20.0


def synth_recording(path: str | Path, participants: int, seconds: float, *,
                    rate_hz: float = 10.0, tick_hz: float = 20.0, turn: MoodTurn | None = None,
                    seed: int = 0, names: list[str] | None = None,
                    flush_s: float = FLUSH_S) -> RecordingWriter:
    """Write a recording of ``participants`` wanderers for ``seconds`` (fake time); return the
    closed writer (``frames``, ``messages``). Chunks close every ``flush_s`` of fake time, as
    the live recorder's do."""
    model = EmotionModel.builtin()
    room = Room("synth", model_id=model.id, model_data=model.data, dims=2, epoch=seed + 1,
                tick_hz=tick_hz)
    writer = RecordingWriter(path, {"room": "synth", "url": "synthetic"}, flush_s=float("inf"))
    recorder = participants + 1      # a connection id no sender has (senders are 0..N-1)
    for data in room.join(recorder, Hello("synth", "recorder", ROLE_VIEW, None), 0.0):
        writer.add(data, T0_NS)
    walks = [Wander(seed=seed * 100_003 + i) for i in range(participants)]
    for i in range(participants):
        name = names[i] if names and i < len(names) else f"student {i + 1}"
        room.join(i, Hello("synth", name, ROLE_SEND, None), 0.0)
    turned = np.random.default_rng(seed).random(participants) < (turn.share if turn else 0.0)
    # Senders send at rate_hz each, in phase-shifted slots; the room ticks in between.
    phase = np.random.default_rng(seed + 1).random(participants) / rate_hz
    next_send = phase.copy()
    dt_tick = 1.0 / tick_hz
    t = 0.0
    next_flush = flush_s
    while t < seconds:
        t += dt_tick
        due = np.flatnonzero(next_send <= t)
        for j in due:
            x, y = walks[j].at(float(next_send[j]))
            if turn is not None and turned[j] and turn.start <= t <= turn.end + turn.ramp_s:
                a = min(1.0, (t - turn.start) / turn.ramp_s,
                        max(0.0, (turn.end + turn.ramp_s - t) / turn.ramp_s))
                x = (1 - a) * x + a * turn.point[0]
                y = (1 - a) * y + a * turn.point[1]
            room.point(int(j), quantise((x, y)), t)
        next_send[due] += 1.0 / rate_hz
        for data, keys in room.tick(t, lambda k: False).sends:
            if recorder in keys:
                writer.add(data, T0_NS + int(t * 1e9))
        if t >= next_flush:
            writer.flush()
            next_flush += flush_s
    writer.close()
    return writer
