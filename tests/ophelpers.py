"""Helpers for the operator tests: a plain HTTP GET, and Prometheus text read back."""

from __future__ import annotations

import asyncio

from prometheus_client.parser import text_string_to_metric_families

HTTP_TIMEOUT_S = 5.0


async def http_get(port: int, path: str, headers: dict[str, str] | None = None,
                   host: str = "127.0.0.1") -> tuple[int, dict[str, str], str]:
    """(status, headers, body) of ``GET path`` on ``host:port`` (the hub closes after it)."""
    async def get() -> tuple[int, dict[str, str], str]:
        reader, writer = await asyncio.open_connection(host, port)
        extra = "".join(f"{k}: {v}\r\n" for k, v in (headers or {}).items())
        writer.write(f"GET {path} HTTP/1.1\r\nHost: {host}\r\n{extra}\r\n".encode())
        data = await reader.read(-1)
        writer.close()
        head, _, body = data.partition(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        status = int(lines[0].split()[1])
        hdrs = {k.strip().lower(): v.strip() for k, _, v in (ln.partition(":") for ln in lines[1:])}
        return status, hdrs, body.decode()
    return await asyncio.wait_for(get(), HTTP_TIMEOUT_S)


def samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """Every sample of a Prometheus exposition: (name, sorted labels) -> value."""
    out = {}
    for family in text_string_to_metric_families(text):
        for s in family.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return out


def value(text: str, name: str, **labels: str) -> float:
    """One sample's value (0 when absent: a labelled counter that never moved)."""
    return samples(text).get((name, tuple(sorted(labels.items()))), 0.0)


def percentile(values: list[float], q: float) -> float:
    """The ``q`` (0..100) percentile, nearest rank."""
    ordered = sorted(values)
    k = max(0, min(len(ordered) - 1, round(q / 100 * (len(ordered) - 1))))
    return ordered[k]
