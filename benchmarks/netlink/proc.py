"""A benchmark's child process, run here or in a network namespace, told when to go by a line on
its stdin and read line by line from its stdout (the netlink and lecture benchmarks' children)."""

from __future__ import annotations

import queue
import subprocess
import threading
import time
from typing import IO

from benchmarks.report import ROOT

from . import netns


class Proc:
    """A child process (in namespace ``ns``, or here), its stdout lines read by a thread."""

    def __init__(self, argv: list[str], log: IO[str], ns: str | None = None) -> None:
        cmd = netns.in_ns(ns, *argv) if ns else argv
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=log, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.strip())
        self.lines.put("")

    def expect(self, word: str, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                raise TimeoutError(f"{word!r} not said in {timeout:.0f} s") from None
            if line.startswith(word):
                return line[len(word):].strip()
            if line == "" and self.proc.poll() is not None:
                raise RuntimeError(f"child exited ({self.proc.returncode}) before {word!r}")

    def go(self, t0: float) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"go {t0!r}\n")
        self.proc.stdin.flush()

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


__all__ = ("Proc",)
