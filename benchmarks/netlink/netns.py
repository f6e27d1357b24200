"""Two network namespaces joined by a veth pair, impaired with tc and iptables; removed after.

Everything lives inside namespaces this module creates: the veth pair is created directly in
them, addresses (10.77.0.0/24) exist only on its ends, and the host's own interfaces, routes
and firewall are never touched. Deleting a namespace removes its veth end, qdiscs and iptables
rules with it, so cleanup is: stop the processes we started in it, then delete it. A run that
crashed leaves namespaces behind under the same names; ``cleanup()`` at start removes them.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass

HUB_NS, CLIENT_NS = "emolink-nl-hub", "emolink-nl-client"
HUB_IF, CLIENT_IF = "nlhub0", "nlcli0"
HUB_ADDR, CLIENT_ADDR = "10.77.0.1", "10.77.0.2"
ETHERNET_HEADER = 14          # veth counters count whole Ethernet frames; IP bytes are less this
CHAIN_IN, CHAIN_OUT = "NETLINK_IN", "NETLINK_OUT"
LOCK_PATH = "/tmp/emolink-netlink.lock"


class NetnsError(RuntimeError):
    """The namespaces, veth pair or impairments could not be made (not root, no iptables...)."""


def _run(*cmd: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    try:
        done = subprocess.run(cmd, text=True, capture_output=True, timeout=20)
    except (OSError, subprocess.SubprocessError) as exc:
        raise NetnsError(f"{' '.join(cmd)}: {exc}") from exc
    if check and done.returncode != 0:
        raise NetnsError(f"{' '.join(cmd)}: {done.stderr.strip() or done.returncode}")
    return done


def in_ns(ns: str, *cmd: str) -> list[str]:
    """A command line that runs ``cmd`` inside namespace ``ns``."""
    return ["ip", "netns", "exec", ns, *cmd]


def ensure_tools() -> None:
    """Root, ``ip``, ``tc`` and ``iptables``; iptables is installed with apt-get when missing."""
    if os.geteuid() != 0:
        raise NetnsError("the poor-link bench needs root (network namespaces, tc, iptables)")
    for tool in ("ip", "tc"):
        if shutil.which(tool) is None:
            raise NetnsError(f"{tool} is missing (apt-get install iproute2)")
    if shutil.which("iptables") is None:
        if shutil.which("apt-get") is None:
            raise NetnsError("iptables is missing and there is no apt-get to install it")
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        subprocess.run(["apt-get", "update", "-qq"], capture_output=True, env=env, timeout=300)
        done = subprocess.run(["apt-get", "install", "-y", "-qq", "iptables"],
                              capture_output=True, text=True, env=env, timeout=300)
        if done.returncode != 0 or shutil.which("iptables") is None:
            raise NetnsError(f"apt-get install iptables failed: {done.stderr.strip()[-200:]}")


@contextlib.contextmanager
def exclusive(timeout: float = 120.0) -> Iterator[None]:
    """One run at a time on this machine: the namespaces have fixed names, and a second run's
    cleanup would remove the first's."""
    with open(LOCK_PATH, "w") as f:
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise NetnsError(f"another poor-link run held {LOCK_PATH} for "
                                     f"{timeout:.0f} s") from None
                time.sleep(0.2)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _namespaces() -> set[str]:
    out = _run("ip", "netns", "list", check=False).stdout
    return {line.split()[0] for line in out.splitlines() if line.strip()}


def cleanup() -> None:
    """Remove this bench's namespaces (and so everything in them), stopping their processes."""
    for ns in (HUB_NS, CLIENT_NS):
        if ns not in _namespaces():
            continue
        # Processes left in a namespace by a crashed run of this bench keep it alive.
        pids = _run("ip", "netns", "pids", ns, check=False).stdout.split()
        for pid in pids:
            try:
                os.kill(int(pid), signal.SIGKILL)
            except (ProcessLookupError, ValueError):
                pass
        _run("ip", "netns", "del", ns, check=False)
    deadline = time.monotonic() + 5.0
    while _namespaces() & {HUB_NS, CLIENT_NS} and time.monotonic() < deadline:
        time.sleep(0.05)


@dataclass(frozen=True)
class Shape:
    """The link's impairments: rate both ways (tc tbf) and random loss both ways (iptables)."""

    rate_kbit: float | None = None
    loss: float = 0.0


def create(shape: Shape) -> None:
    """Namespaces, the veth pair between them, addresses, loopback, and the link's shape."""
    cleanup()
    for ns in (HUB_NS, CLIENT_NS):
        _run("ip", "netns", "add", ns)
        _run("ip", "-n", ns, "link", "set", "lo", "up")
    _run("ip", "link", "add", HUB_IF, "netns", HUB_NS, "type", "veth",
         "peer", "name", CLIENT_IF, "netns", CLIENT_NS)
    for ns, dev, addr in ((HUB_NS, HUB_IF, HUB_ADDR), (CLIENT_NS, CLIENT_IF, CLIENT_ADDR)):
        # No IPv6 on the link: its neighbour discovery would count as traffic.
        _run(*in_ns(ns, "sysctl", "-q", "-w", f"net.ipv6.conf.{dev}.disable_ipv6=1"),
             check=False)
        _run("ip", "-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
        _run("ip", "-n", ns, "link", "set", dev, "up")
        if shape.rate_kbit is not None:
            # Egress shaping on both ends: the hub's end shapes the downlink, ours the uplink.
            # A queue of about a second, as a cellular modem keeps.
            _run("tc", "-n", ns, "qdisc", "add", "dev", dev, "root", "tbf",
                 "rate", f"{shape.rate_kbit:g}kbit", "burst", "3000", "latency", "1s")
    ipt = in_ns(CLIENT_NS, "iptables", "-w")
    for chain, hook, flag in ((CHAIN_IN, "INPUT", "-i"), (CHAIN_OUT, "OUTPUT", "-o")):
        _run(*ipt, "-N", chain)
        _run(*ipt, "-A", hook, flag, CLIENT_IF, "-j", chain)
        if shape.loss > 0:
            _run(*ipt, "-A", chain, "-m", "statistic", "--mode", "random",
                 "--probability", f"{shape.loss:g}", "-j", "DROP")


def stall(direction: str, on: bool) -> None:
    """Drop everything on the client's link (``down``, ``up`` or ``both``) or stop doing so."""
    chains = {"down": (CHAIN_IN,), "up": (CHAIN_OUT,), "both": (CHAIN_IN, CHAIN_OUT)}[direction]
    for chain in chains:
        _run(*in_ns(CLIENT_NS, "iptables", "-w"), "-I" if on else "-D", chain, "-j", "DROP")


@dataclass(frozen=True)
class Counters:
    """The client's veth end: bytes and packets received (down) and sent (up), at ``t``."""

    t: float
    rx_bytes: int
    rx_packets: int
    tx_bytes: int
    tx_packets: int

    def ip_rates(self, later: Counters) -> tuple[float, float]:
        """(down, up) IP-layer bytes per second between this reading and a later one."""
        dt = max(later.t - self.t, 1e-9)
        down = (later.rx_bytes - self.rx_bytes
                - ETHERNET_HEADER * (later.rx_packets - self.rx_packets))
        up = (later.tx_bytes - self.tx_bytes
              - ETHERNET_HEADER * (later.tx_packets - self.tx_packets))
        return down / dt, up / dt


def counters() -> Counters:
    """Read the client veth's counters (from inside its namespace)."""
    base = f"/sys/class/net/{CLIENT_IF}/statistics/"
    names = ("rx_bytes", "rx_packets", "tx_bytes", "tx_packets")
    out = _run(*in_ns(CLIENT_NS, "cat", *(base + n for n in names))).stdout.split()
    return Counters(time.monotonic(), *(int(v) for v in out))
