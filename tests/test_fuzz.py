"""Hostile input at a real hub: counted, answered, never crashing it or reaching anyone."""

from __future__ import annotations

import asyncio
import logging

from benchmarks.fuzz import fuzz

from .helpers import running_hub


class Errors(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


def test_mutation_fuzz_while_a_normal_room_keeps_working() -> None:
    errors = Errors()
    for name in ("websockets", "emolink"):
        logging.getLogger(name).addHandler(errors)

    async def main() -> None:
        async with running_hub(point_rate=1000.0) as hub:
            report = await fuzz("127.0.0.1", hub.port, frames=16000, seconds=20, peers=6)
            s = report.summary()
            assert s["frames_thrown"] >= 16000
            assert s["invalid_values_forwarded"] == 0
            assert s["normal_point_wrong"] == 0 and s["ghosts_left"] == 0
            assert hub.stats.bad_messages > 100 and s["errors_answered"] > 100
            assert s["normal_latency_samples"] > 10 and s["normal_latency_ms_p99"] < 500
            assert len(hub.rooms) <= 1 + 6        # nothing leaked once peers are gone
    try:
        asyncio.run(asyncio.wait_for(main(), 90))
    finally:
        for name in ("websockets", "emolink"):
            logging.getLogger(name).removeHandler(errors)
    assert [r.getMessage() for r in errors.records] == []      # no handler ever crashed
