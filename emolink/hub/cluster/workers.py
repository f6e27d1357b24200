"""``emolink hub --workers N``: N hub processes on one port (SO_REUSEPORT), supervised.

The supervisor starts each worker as ``emolink hub ... --workers 1 --reuse-port`` on the same
port (the kernel spreads new connections over them), pins worker i to core i mod cores, restarts
a worker that dies (after ``RESTART_DELAY_S``), and on SIGTERM or SIGINT stops them all, each
with its own clean shutdown (its participants leave their rooms at once).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import signal
import socket
import sys

log = logging.getLogger("emolink.hub.workers")

RESTART_DELAY_S = 1.0        # a dead worker is restarted after this long
WORKER_START_TIMEOUT_S = 20.0
STOP_TIMEOUT_S = 10.0        # a worker still running this long after SIGTERM is killed


def reserve_port(host: str, port: int) -> socket.socket:
    """A bound (not listening) SO_REUSEPORT socket holding ``port`` (0: a free one)."""
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind((host, port))
    return sock


async def _start(argv: list[str], index: int) -> asyncio.subprocess.Process:
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "emolink", "hub", *argv, stdout=asyncio.subprocess.PIPE)
    with contextlib.suppress(OSError, AttributeError):
        cores = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(proc.pid, {cores[index % len(cores)]})
    assert proc.stdout is not None
    line = await asyncio.wait_for(proc.stdout.readline(), WORKER_START_TIMEOUT_S)
    if not line:
        raise RuntimeError(f"worker {index} did not start")
    log.info("worker %d pid %d: %s", index, proc.pid, line.decode().strip())
    return proc


async def supervise(argv: list[str], host: str, port: int, workers: int) -> int:
    """Run ``workers`` hub processes with ``argv`` until SIGTERM/SIGINT; return the exit code."""
    holder = reserve_port(host, port)
    port = holder.getsockname()[1]
    argv = [*argv, "--host", host, "--port", str(port), "--workers", "1", "--reuse-port"]
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    procs: list[asyncio.subprocess.Process | None] = [None] * workers
    try:
        for i in range(workers):
            procs[i] = await _start(argv, i)
        pids = " ".join(str(p.pid) for p in procs if p is not None)
        print(f"emolink hub listening on ws://{host}:{port} ({workers} workers, pids {pids})",
              flush=True)
        while not stop.is_set():
            waits = {asyncio.ensure_future(p.wait()): i for i, p in enumerate(procs)
                     if p is not None}
            stopper = asyncio.ensure_future(stop.wait())
            done, _ = await asyncio.wait([*waits, stopper], return_when=asyncio.FIRST_COMPLETED)
            for t in [*waits, stopper]:
                if t not in done:
                    t.cancel()
            for t in done:
                if t in waits and not stop.is_set():
                    i = waits[t]
                    old = procs[i]
                    log.warning("worker %d (pid %d) exited with %s: restarting", i,
                                old.pid if old else 0, t.result())
                    await asyncio.sleep(RESTART_DELAY_S)
                    procs[i] = await _start(argv, i)
                    print(f"worker {i} restarted as pid {procs[i].pid}",  # type: ignore[union-attr]
                          flush=True)
        return 0
    finally:
        for p in procs:
            if p is not None and p.returncode is None:
                p.terminate()
        for p in procs:
            if p is None:
                continue
            try:
                await asyncio.wait_for(p.wait(), STOP_TIMEOUT_S)
            except TimeoutError:
                p.kill()
                await p.wait()
        holder.close()
