"""SIGINT and SIGTERM end a window's pyglet loop, in the background too (the grid viewer, the
map, the demo): ``exit_on_signals``."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
from collections.abc import Iterator
from typing import Any

log = logging.getLogger("emolink.viewer")


class _Wakeup:
    """A pipe the C signal handler writes to (``signal.set_wakeup_fd``), as a device of
    pyglet's X event loop: a signal that lands on another thread (the network's) still wakes
    the main thread's select, which then runs the Python handler."""

    def __init__(self) -> None:
        self.r, self.w = os.pipe()
        os.set_blocking(self.r, False)
        os.set_blocking(self.w, False)

    def fileno(self) -> int:
        return self.r

    def poll(self) -> bool:
        return False

    def select(self) -> None:
        with contextlib.suppress(BlockingIOError):
            os.read(self.r, 512)

    def close(self) -> None:
        os.close(self.r)
        os.close(self.w)


@contextlib.contextmanager
def exit_on_signals() -> Iterator[None]:
    """SIGINT and SIGTERM end pyglet's loop (``pyglet.app.exit``; the caller closes its windows
    after ``pyglet.app.run`` returns), for the block; the handlers before are restored after.
    A program started in the background by a shell has SIGINT ignored, and Python leaves it
    so: set here, it is not. The loop may be asleep in select with no timeout while the signal
    lands on the network's thread: a wakeup pipe in its devices wakes it (elsewhere than X, a
    quarter-second tick on the clock)."""
    import pyglet

    stopped: list[int] = []

    def stop(signum: int, frame: Any) -> None:
        log.info("%s: closing", signal.Signals(signum).name)
        stopped.append(signum)
        pyglet.app.exit()

    def tick(dt: float) -> None:
        pass

    def early(dt: float) -> None:       # a signal before pyglet.app.run (which clears has_exit)
        if stopped:
            pyglet.app.exit()
    pyglet.clock.schedule_once(early, 0)
    wake = _Wakeup()
    devices = getattr(pyglet.app.platform_event_loop, "select_devices", None)
    if isinstance(devices, set):
        devices.add(wake)
    else:
        pyglet.clock.schedule_interval(tick, 0.25)
    before_fd = signal.set_wakeup_fd(wake.w)
    before = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)
        signal.set_wakeup_fd(before_fd)
        if isinstance(devices, set):
            devices.discard(wake)
        pyglet.clock.unschedule(tick)
        pyglet.clock.unschedule(early)
        wake.close()
