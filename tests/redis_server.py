"""A real ``redis-server`` on a free loopback port, without persistence, for cluster tests."""

from __future__ import annotations

import random
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator

import pytest
import redis

START_TIMEOUT_S = 10.0


LOWEST_PORT = 10000


def _ephemeral_low() -> int:
    """The first port of the kernel's range for outgoing connections' local ports."""
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def _free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_port(offsets: tuple[int, ...] = (0,)) -> int:
    """A free loopback port (with ``port + offset`` free for each of ``offsets``) below the
    kernel's ephemeral range. A port from bind(0), closed again, is in that range: the kernel
    may give it at once to any outgoing connection as its local port (the tests open thousands,
    three workers at a time), and the server meant to listen on it then fails to start."""
    top = _ephemeral_low() - max(offsets)
    for _ in range(1000):
        port = random.randrange(LOWEST_PORT, top)
        if all(_free(port + o) for o in offsets):
            return port
    raise AssertionError(f"no free port between {LOWEST_PORT} and {top}")


class RedisServer:
    """``redis-server`` as a child process; ``stop()`` and ``start()`` again on the same port."""

    def __init__(self) -> None:
        exe = shutil.which("redis-server")
        assert exe, "redis-server is missing: scripts/test installs it (apt-get redis-server)"
        self.exe = exe
        self.port = free_port()
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        self.proc = subprocess.Popen(
            [self.exe, "--port", str(self.port), "--bind", "127.0.0.1", "--save", "",
             "--appendonly", "no", "--protected-mode", "yes"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            try:
                with socket.create_connection(("127.0.0.1", self.port), 0.2) as s:
                    s.sendall(b"PING\r\n")
                    if s.recv(16).startswith(b"+PONG"):
                        return
            except OSError:
                time.sleep(0.05)
        raise AssertionError("redis-server did not start")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(10)
        self.proc = None

    def client(self) -> redis.Redis:
        """A plain redis-py client, for checks in tests."""
        return redis.Redis.from_url(self.url, socket_timeout=2.0)


@pytest.fixture
def redis_server() -> Iterator[RedisServer]:
    server = RedisServer()
    server.start()
    try:
        yield server
    finally:
        server.stop()
