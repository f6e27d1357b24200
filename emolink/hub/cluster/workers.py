"""``emolink hub --workers N``: N hub processes on one port (SO_REUSEPORT), supervised.

The supervisor starts each worker as ``emolink hub ... --workers 1 --reuse-port`` on the same
port (the kernel spreads new connections over them), pins worker i to core i mod cores, and
keeps each one running: a worker that exits (or fails to start) is started again after a delay
that doubles while it keeps failing (``RESTART_DELAY_S`` up to ``RESTART_MAX_S``; back to the
first once a worker has run ``STABLE_S``). Everything a worker prints on its standard output
goes to the supervisor's log, line by line, for as long as it runs (its log lines go to the
shared standard error directly). On SIGTERM or SIGINT it stops them all, each with its own
clean shutdown (its participants leave their rooms at once).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import signal
import socket
import sys
import time

log = logging.getLogger("emolink.hub.workers")

RESTART_DELAY_S = 0.5        # a dead worker is started again after this long ...
RESTART_MAX_S = 30.0         # ... doubling up to this while it keeps failing ...
STABLE_S = 30.0              # ... and back to the first delay once it ran this long
WORKER_START_TIMEOUT_S = 20.0
STOP_TIMEOUT_S = 10.0        # a worker still running this long after SIGTERM is killed


def reserve_port(host: str, port: int) -> socket.socket:
    """A bound (not listening) SO_REUSEPORT socket holding ``port`` (0: a free one)."""
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind((host, port))
    return sock


class Worker:
    """One worker process: started, its output read into the log, restarted with backoff."""

    def __init__(self, argv: list[str], index: int) -> None:
        self.argv, self.index = argv, index
        self.proc: asyncio.subprocess.Process | None = None
        self.restarts = 0
        self._reader: asyncio.Task[None] | None = None

    async def start(self) -> None:
        """Start the process and wait for its first line (it listens); RuntimeError if not."""
        proc = self.proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "emolink", "hub", *self.argv, stdout=asyncio.subprocess.PIPE)
        with contextlib.suppress(OSError, AttributeError):
            cores = sorted(os.sched_getaffinity(0))
            os.sched_setaffinity(proc.pid, {cores[self.index % len(cores)]})
        assert proc.stdout is not None
        try:
            line = await asyncio.wait_for(proc.stdout.readline(), WORKER_START_TIMEOUT_S)
        except TimeoutError:
            line = b""
        if not line:
            await self.stop()
            raise RuntimeError(f"worker {self.index} did not start")
        log.info("worker %d pid %d: %s", self.index, proc.pid, line.decode().strip())
        self._reader = asyncio.get_running_loop().create_task(self._read(proc))

    async def _read(self, proc: asyncio.subprocess.Process) -> None:
        """Every later line of the worker's output, to the log (a full pipe would stall it)."""
        assert proc.stdout is not None
        async for line in proc.stdout:
            log.info("worker %d: %s", self.index, line.decode(errors="replace").rstrip())

    async def keep(self, stop: asyncio.Event) -> None:
        """Restart the worker whenever it exits, until ``stop`` is set."""
        delay = RESTART_DELAY_S
        while not stop.is_set():
            proc = self.proc
            started = time.monotonic()
            if proc is not None:
                code = await proc.wait()
                if stop.is_set():
                    return
                log.warning("worker %d (pid %d) exited with %s: restarting in %.1f s",
                            self.index, proc.pid, code, delay)
            if time.monotonic() - started >= STABLE_S:
                delay = RESTART_DELAY_S
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), delay)
            if stop.is_set():
                return
            delay = min(delay * 2, RESTART_MAX_S)
            try:
                await self.start()
            except (RuntimeError, OSError) as exc:
                log.error("worker %d: %s; trying again in %.1f s", self.index, exc, delay)
                self.proc = None
                continue
            self.restarts += 1
            print(f"worker {self.index} restarted as pid {self.proc.pid}",  # type: ignore
                  flush=True)

    async def stop(self) -> None:
        proc = self.proc
        if proc is not None and proc.returncode is None:
            proc.terminate()
            try:
                await asyncio.wait_for(proc.wait(), STOP_TIMEOUT_S)
            except TimeoutError:
                proc.kill()
                await proc.wait()
        if self._reader is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await asyncio.wait_for(self._reader, 1.0)
            self._reader = None


async def supervise(argv: list[str], host: str, port: int, workers: int) -> int:
    """Run ``workers`` hub processes with ``argv`` until SIGTERM/SIGINT; return the exit code."""
    holder = reserve_port(host, port)
    port = holder.getsockname()[1]
    argv = [*argv, "--host", host, "--port", str(port), "--workers", "1", "--reuse-port"]
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    pool = [Worker(argv, i) for i in range(workers)]
    keepers: list[asyncio.Task[None]] = []
    try:
        for w in pool:              # a worker that cannot start at all is a configuration error
            await w.start()
        pids = " ".join(str(w.proc.pid) for w in pool if w.proc is not None)
        print(f"emolink hub listening on ws://{host}:{port} ({workers} workers, pids {pids})",
              flush=True)
        keepers = [loop.create_task(w.keep(stop)) for w in pool]
        await stop.wait()
        return 0
    finally:
        stop.set()
        for t in keepers:
            t.cancel()
        await asyncio.gather(*keepers, return_exceptions=True)
        await asyncio.gather(*(w.stop() for w in pool), return_exceptions=True)
        holder.close()
