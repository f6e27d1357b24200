"""A real Redis Cluster of three masters on free loopback ports, for the cluster-mode tests.

Each node is ``redis-server --cluster-enabled yes`` without persistence, in its own temporary
directory (its ``nodes.conf`` stays there, so a node stopped and started again rejoins with its
slots, but empty, as a restarted cache node does); ``redis-cli --cluster create ...
--cluster-replicas 0 --cluster-yes`` assigns the 16384 slots. ``cluster-require-full-coverage
no`` is what a deployment that wants the other shards to go on while one is down sets, and the
short node timeout makes the cluster notice a stopped node in about a second.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import redis
from redis.cluster import RedisCluster

from .redis_server import free_port

START_TIMEOUT_S = 20.0
NODE_TIMEOUT_MS = 1000
CLUSTER_SLOTS = 16384
BUS_OFFSET = 10000              # a node's cluster bus listens on its port + 10000


def free_cluster_port() -> int:
    """A free port whose cluster bus port (+10000) is free too, both below the ephemeral range."""
    return free_port((0, BUS_OFFSET))


def _ping(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), 0.2) as s:
            s.sendall(b"PING\r\n")
            return s.recv(16).startswith(b"+PONG")
    except OSError:
        return False


class RedisClusterServer:
    """Three master nodes; ``stop(i)`` and ``start(i)`` one again on the same port."""

    def __init__(self, masters: int = 3) -> None:
        exe, cli = shutil.which("redis-server"), shutil.which("redis-cli")
        assert exe and cli, "redis-server and redis-cli are missing: scripts/test installs them"
        self.exe, self.cli = exe, cli
        self.dir = Path(tempfile.mkdtemp(prefix="emolink-cluster-"))
        self.ports: list[int] = []
        for _ in range(masters):
            port = free_cluster_port()
            while port in self.ports:
                port = free_cluster_port()
            self.ports.append(port)
        self.procs: list[subprocess.Popen[bytes] | None] = [None] * masters

    @property
    def url(self) -> str:
        """What ``emolink hub --redis`` takes for this cluster: every node as a seed."""
        return "redis+cluster://" + ",".join(f"127.0.0.1:{p}" for p in self.ports)

    def start(self, i: int | None = None) -> None:
        """Start node ``i`` (every node when None) and wait until it answers."""
        for n in range(len(self.ports)) if i is None else [i]:
            port = self.ports[n]
            node_dir = self.dir / str(port)
            node_dir.mkdir(exist_ok=True)
            with (node_dir / "log").open("ab") as log:
                self.procs[n] = subprocess.Popen(
                    [self.exe, "--port", str(port), "--bind", "127.0.0.1", "--save", "",
                     "--appendonly", "no", "--protected-mode", "yes", "--cluster-enabled",
                     "yes", "--cluster-config-file", "nodes.conf", "--dir", str(node_dir),
                     "--cluster-node-timeout", str(NODE_TIMEOUT_MS),
                     "--cluster-require-full-coverage", "no"],
                    stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + START_TIMEOUT_S
        for n in range(len(self.ports)) if i is None else [i]:
            while not _ping(self.ports[n]):
                if time.monotonic() > deadline:
                    said = (self.dir / str(self.ports[n]) / "log").read_text(errors="replace")
                    raise AssertionError(f"cluster node on port {self.ports[n]} did not start; "
                                         f"its last words: {said[-600:]}")
                time.sleep(0.05)

    def create(self) -> None:
        """Assign every slot to the three masters and wait until the cluster says ok."""
        nodes = [f"127.0.0.1:{p}" for p in self.ports]
        subprocess.run([self.cli, "--cluster", "create", *nodes, "--cluster-replicas", "0",
                        "--cluster-yes"], check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=START_TIMEOUT_S)
        self.wait_ok()

    def wait_ok(self) -> None:
        """Until every running node reports ``cluster_state:ok`` and knows all slots."""
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            if all(self._ok(p) for n, p in enumerate(self.ports) if self.procs[n] is not None):
                return
            if time.monotonic() > deadline:
                raise AssertionError("the cluster did not reach cluster_state:ok")
            time.sleep(0.1)

    def _ok(self, port: int) -> bool:
        try:
            info = redis.Redis(port=port, socket_timeout=1.0).cluster("INFO")
        except redis.RedisError:
            return False
        return bool(info.get("cluster_state") == "ok"
                    and info.get("cluster_slots_ok") == str(CLUSTER_SLOTS))

    def stop(self, i: int | None = None) -> None:
        for n in range(len(self.ports)) if i is None else [i]:
            proc = self.procs[n]
            if proc is not None and proc.poll() is None:
                proc.terminate()
                proc.wait(10)
            self.procs[n] = None

    def node_of(self, key: str) -> int:
        """The index of the node that serves ``key``'s slot."""
        client = self.client()
        try:
            node = client.get_node_from_key(key)
            assert node is not None
            return self.ports.index(int(node.port))
        finally:
            client.close()

    def begin_migration(self, slot: int, src: int, dst: int) -> None:
        """Mark ``slot`` as moving from node ``src`` to ``dst`` (clients now get ASK for its
        keys already moved), and move half its keys."""
        a, b = self._node(src), self._node(dst)
        a_id, b_id = a.cluster("MYID"), b.cluster("MYID")
        b.execute_command("CLUSTER", "SETSLOT", slot, "IMPORTING", a_id)
        a.execute_command("CLUSTER", "SETSLOT", slot, "MIGRATING", b_id)
        keys = a.execute_command("CLUSTER", "GETKEYSINSLOT", slot, 1000)
        if keys[:len(keys) // 2 or 1]:
            a.execute_command("MIGRATE", "127.0.0.1", self.ports[dst], "", 0, 5000, "KEYS",
                              *keys[:len(keys) // 2 or 1])

    def end_migration(self, slot: int, src: int, dst: int) -> None:
        """Move the rest of ``slot``'s keys and give the slot to ``dst`` (MOVED from now)."""
        a, b = self._node(src), self._node(dst)
        while keys := a.execute_command("CLUSTER", "GETKEYSINSLOT", slot, 1000):
            a.execute_command("MIGRATE", "127.0.0.1", self.ports[dst], "", 0, 5000, "KEYS",
                              *keys)
        b_id = b.cluster("MYID")
        for n in range(len(self.ports)):
            self._node(n).execute_command("CLUSTER", "SETSLOT", slot, "NODE", b_id)

    def _node(self, i: int) -> redis.Redis:
        return redis.Redis(port=self.ports[i], socket_timeout=5.0)

    def keys(self) -> list[bytes]:
        """Every key on every running node."""
        out: list[bytes] = []
        for n, port in enumerate(self.ports):
            if self.procs[n] is not None:
                out += redis.Redis(port=port, socket_timeout=2.0).keys("*")
        return out

    def client(self) -> RedisCluster:
        return RedisCluster(host="127.0.0.1", port=self.ports[0], socket_timeout=2.0,
                            require_full_coverage=False)

    def close(self) -> None:
        self.stop()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def redis_cluster() -> Iterator[RedisClusterServer]:
    cluster = RedisClusterServer()
    try:
        cluster.start()
        cluster.create()
        yield cluster
    finally:
        cluster.close()
