"""What a connection's link carries, measured, and what follows from it. Pure: samples in.

The shell samples each connection's socket (``TCP_INFO`` on Linux: bytes the peer has
acknowledged and their segments, bytes the kernel has not sent yet) at most twice a second;
``LinkMeter`` turns the samples into a drain rate (bytes on the wire, TCP/IP headers counted,
so that a frame's cost is its bytes plus one segment's headers) and answers three questions:

* ``backlog_seconds`` — how long what is queued for the peer would take to drain at that rate.
  A viewer over ``max_backlog_s`` is *blocked*: it gets nothing new until it drains, and then
  one coalesced frame with the latest state (a backlog bounded in time, not bytes).
* ``frame_hz`` — how many frames a second its link carries: 20, 10, 5, 2 or 1, so that the
  per-frame headers shrink with the link instead of filling it.
* ``acking`` — whether the link moves at all: bytes acknowledged recently. Slow is not dead;
  only a blocked viewer whose link acknowledged nothing for the dead timeout is cut, whatever
  it sends meanwhile (``progressing``, the keepalive's question, counts hearing from it too).

A rate is read only while bytes wait on the link itself (queued at both readings, with a queue
in front of a slow hop or in our own kernel: bytes merely in flight on a long path say nothing),
over at least a second and a few segments of it; a clear link is probed upwards a little past
its last read, further only when it carried most of what was allowed or sat mostly idle.

Where the platform has no ``TCP_INFO`` the meter sees no samples and assumes a fast link (the
write-buffer limit still holds).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

RATE_LADDER_HZ = (20.0, 10.0, 5.0, 2.0, 1.0)
SEGMENT_HEADER_B = 52        # TCP/IP headers a data segment adds on the wire (IPv4, timestamps)
LINK_SHARE = 0.7             # frames may use this share of the measured rate
EWMA = 0.3                   # weight of the newest rate sample
FAST_B_PER_S = 1e7           # the rate assumed before any sample: no pacing
PROBE_STEP = 1.15            # a clear queue raises the estimate this much per sample ...
PROBE_CAP = 1.25             # ... up to this much over the last rate the link was seen to carry
QUEUE_RTT_FACTOR = 1.5       # a round trip this much over the least ...
QUEUE_RTT_SLACK_S = 0.02     # ... plus this means a queue on the path
CARRIED_WINDOW_S = 2.0       # what a clear link carried is read over this long ...
LIFT_SHARE = 0.8             # ... and lifts the ceiling when this share of the frames' budget
IDLE_SHARE = 0.5             # ... or when the link was busy less than this share of the time
QUEUE_DELAY_S = 0.1          # round trips this much over the least: our bytes wait in a queue
GREW_B = 1500                # a window's queue grew by more than a segment: the link held it
WINDOW_S = 1.0               # a rate is read over at least this long of backlogged link ...
MIN_READ_B = 3000            # ... and this many bytes acknowledged (or twice as long): on a slow
                             # link one segment takes ~0.5 s, so shorter reads see 0 or 2 of them
UNMEASURED_QUEUE_B = 4096    # before any rate is read, this much queued means wait for one
MSS_B = 1448                 # a full segment's payload (Ethernet MTU, timestamps)
SAMPLE_AFTER_B = 256         # written since the last reading: the link is worth reading again


@dataclass
class LinkSample:
    """One reading of a socket: totals since the connection began, and its queues now."""

    at: float                # monotonic seconds
    acked: int               # bytes the peer acknowledged (tcpi_bytes_acked)
    kernel: int              # bytes in the kernel's send queue, unsent or unacknowledged
    user: int = 0            # bytes in our own write buffer
    unsent: int = 0          # of ``kernel``, bytes TCP has not sent yet (tcpi_notsent_bytes)
    delivery: int = 0        # the kernel's per-ACK delivery-rate estimate, bytes/s (0: none)
    busy: float = -1.0       # seconds with data unacknowledged or unsent (-1: not known)
    rtt: float = 0.0         # smoothed round trip, s (0: not known)
    min_rtt: float = 0.0     # the least round trip seen: the path without its queues
    delivered: int = 0       # data segments acknowledged (tcpi_delivered; 0: not known)
    header: int = SEGMENT_HEADER_B    # TCP/IP header bytes per segment on this connection

    def wire_bytes(self, since: LinkSample) -> int:
        """Bytes the link carried for the payload acknowledged since ``since``, TCP/IP headers
        included where segments are known: a small frame costs as much again in headers, so a
        rate of payload alone reads a saturated link at half its rate."""
        moved = self.acked - since.acked
        segments = max(self.delivered - since.delivered, 0)
        return moved + self.header * segments if moved else 0

    def queueing(self) -> bool:
        """Whether the link, not the round trip, holds our bytes back: data waits in our
        kernel (the peer's window or the congestion window is full), or round trips run well
        over the path's least (a queue in front of a slow hop). Bytes merely in flight on a
        long path with neither say nothing of its rate."""
        if self.unsent > 0 or self.user > 0 or self.min_rtt <= 0:
            return True
        return self.rtt > QUEUE_RTT_FACTOR * self.min_rtt + QUEUE_RTT_SLACK_S


class LinkMeter:
    """The drain rate of one connection's link and what follows from it."""

    def __init__(self, max_backlog_s: float = 0.5, tick_hz: float = 20.0) -> None:
        self.max_backlog_s = max_backlog_s
        self.tick_hz = tick_hz
        self.rate = FAST_B_PER_S          # bytes/s the link carries, smoothed (headers in)
        self.measured = False
        self.last: LinkSample | None = None
        self.last_progress = float("-inf")   # when acked bytes last moved
        self.kernel_queued = 0               # unsent + in flight at the last sample
        self.written = 0                     # bytes handed to the kernel since that sample
        self.frame_bytes = 64.0              # smoothed payload size of this peer's frames
        self.header = SEGMENT_HEADER_B       # TCP/IP bytes per segment (from the samples)
        self.window = [0.0, 0.0]             # backlogged bytes acknowledged, over seconds
        self.ceiling = FAST_B_PER_S          # probing goes no higher than this
        self.window_queue = 0                # bytes queued when the window began
        self.held_back = False               # frames waited for the link in this window
        self.carried = [0.0, 0.0, 0.0]       # with the queue clear: bytes acknowledged, over
                                             # seconds, of which the link was busy

    def sample(self, s: LinkSample) -> None:
        last, self.last = self.last, s
        self.kernel_queued, self.written, self.header = s.kernel, 0, s.header
        if last is None:
            self.last_progress = s.at
            return
        dt = s.at - last.at
        moved = s.wire_bytes(last)
        if moved > 0:
            self.last_progress = s.at
        if dt <= 0.05:
            return
        # The kernel's busy time leaves out a gap in which the queue emptied (and filled again).
        busy = min(dt, max(s.busy - last.busy, 0.0)) if s.busy >= 0 and last.busy >= 0 else dt
        if last.kernel + last.user > 0 and s.kernel + s.user > 0 and last.queueing() \
                and s.queueing():
            # Bytes queued from start to end (waiting in the kernel, or in flight through a
            # shaper's queue, as on a mobile link): the link set the pace.
            if not self.window[1]:
                self.window_queue = last.kernel + last.user
            self.window[0] += moved
            self.window[1] += busy
            if self.window[1] >= WINDOW_S and self.window[0] >= MIN_READ_B \
                    or self.window[1] >= 2 * WINDOW_S:
                # Only a window in which the link held us back says what it carries: the
                # queue grew, stood longer than the backlog bound, round trips waited over
                # 100 ms behind a queue, or frames waited for it. Otherwise the link took all
                # we gave (a long or jittery path keeps bytes in flight, no more): a lower
                # bound, and a reason to probe on.
                read = self.window[0] / self.window[1]
                queued = s.kernel + s.user
                grew = queued - self.window_queue > GREW_B
                standing = (self.wire(queued) / max(read, 1.0) - s.min_rtt > self.max_backlog_s
                            or s.rtt - s.min_rtt > QUEUE_DELAY_S)
                self._measure(read, grew or standing or self.held_back)
                self.window, self.held_back = [0.0, 0.0], False
        elif not self.measured:
            if s.kernel + s.user == 0 and s.acked - last.acked >= UNMEASURED_QUEUE_B:
                self.measured = True        # it took that much at once: fast until read slower
        else:
            self.carried = [self.carried[0] + moved, self.carried[1] + dt, self.carried[2] + busy]
            if self.carried[1] >= CARRIED_WINDOW_S:
                self._lift(self.carried[0] / self.carried[1], self.carried[2] / self.carried[1])
                self.carried, self.window = [0.0, 0.0, 0.0], [0.0, 0.0]
            self._probe(s)

    def _measure(self, rate: float, limited: bool = True) -> None:
        """A rate read while backlogged: taken at once when lower (an estimate above the link's
        rate is what lets a backlog grow), smoothed when higher; only a lower bound unless the
        link ``limited`` what was sent (a spiral otherwise: frames fit 70% of the estimate, so
        an estimate equal to what was sent takes a rung off, and the next read is lower)."""
        if not limited:
            if self.measured:
                self.rate = max(self.rate, rate)
                self.ceiling = max(self.ceiling, self.rate * PROBE_CAP)
                self.rate = min(FAST_B_PER_S, self.ceiling, self.rate * PROBE_STEP)
            return
        if not self.measured or rate < self.rate:
            self.rate = max(rate, 1.0)
        else:
            self.rate = EWMA * rate + (1 - EWMA) * self.rate
        self.measured = True
        self.ceiling = self.rate * PROBE_CAP

    def _lift(self, carried: float, busy: float) -> None:
        """The link carried ``carried`` bytes/s with its queue clear, busy a ``busy`` share of
        the time: it carries at least that (after a stall, the backlog's drain says so at once);
        and if that is most of what the estimate lets frames use, or the link sat mostly idle,
        the estimate may be short of the link: probe on."""
        self.rate = max(self.rate, carried)
        if carried >= LIFT_SHARE * LINK_SHARE * self.rate or busy < IDLE_SHARE:
            self.ceiling = max(self.ceiling, self.rate * PROBE_CAP)

    def _probe(self, s: LinkSample) -> None:
        """The queue cleared: the link carried all we gave it. Probe upwards, gently (a
        doubling takes ~2.5 s), never past the kernel's per-ACK delivery rate nor far past the
        last rate read: an estimate well over the link's lets a backlog build before the next
        read (a slow link's frames then wait seconds)."""
        up = min(self.rate * PROBE_STEP, self.ceiling)
        if s.delivery:
            up = min(up, max(self.rate, float(s.delivery)))
        self.rate = min(FAST_B_PER_S, max(self.rate, up))

    def due(self) -> bool:
        """Whether a new reading could tell anything: never read yet, bytes in flight at the
        last reading, or more than a heartbeat's worth written since. An idle link (a second's
        empty FRAME, acknowledged at once) is read again only every few minutes."""
        return self.last is None or self.kernel_queued > 0 or self.written >= SAMPLE_AFTER_B

    def sent(self, payload_bytes: int, frame: bool = True) -> None:
        """``payload_bytes`` more went to the peer (a frame of the room's, if ``frame``)."""
        self.written += payload_bytes
        if frame:
            self.frame_bytes = 0.8 * self.frame_bytes + 0.2 * payload_bytes

    def backlog_seconds(self, user_queued: int, now: float) -> float:
        """Seconds to drain what is queued (ours plus the kernel's, estimated since the last
        sample from what was written and the rate) at the measured rate."""
        if self.last is None:
            return 0.0
        if not self.measured:
            # Before any rate is known, a few KiB in the kernel are enough: a slow link's
            # shaper holds about a second and drops the rest (a retransmission costs seconds).
            queued = user_queued + self.kernel_queued + self.written
            return self.max_backlog_s * 2 if queued > UNMEASURED_QUEUE_B else 0.0
        rate = max(self.rate, 1.0)
        kernel = max(0.0, self.wire(self.kernel_queued + self.written)
                     - rate * (now - self.last.at))
        return (self.wire(user_queued) + kernel) / rate

    def wire(self, payload: float) -> float:
        """The link's bytes for ``payload`` bytes queued for this peer (the rate is in the
        link's bytes). Queued bytes leave as full segments (the kernel appends what waits to
        the segment at its tail), so their headers are one segment's per MSS, not one per
        frame: small frames pay a header each only while nothing waits."""
        return payload * (1.0 + self.header / MSS_B)

    def blocked(self, user_queued: int, now: float) -> bool:
        if self.backlog_seconds(user_queued, now) > self.max_backlog_s:
            self.held_back = True
            return True
        return False

    def frame_hz(self) -> float:
        """The highest rung of the ladder whose frames fit the link's share."""
        if not self.measured:
            return self.tick_hz
        budget = self.rate * LINK_SHARE
        for hz in RATE_LADDER_HZ:
            if hz <= self.tick_hz and hz * (self.frame_bytes + self.header) <= budget:
                return hz
        return RATE_LADDER_HZ[-1]

    def progressing(self, now: float, heard: float, dead_after: float) -> bool:
        """Whether the peer was heard from or acknowledged bytes within ``dead_after`` s (or
        nothing was waiting for it to acknowledge): the keepalive's question, is anyone
        there."""
        return now - heard <= dead_after or self.acking(now, dead_after)

    def acking(self, now: float, dead_after: float) -> bool:
        """Whether the peer acknowledged bytes within ``dead_after`` s (or nothing was waiting
        for it to acknowledge): a blocked viewer's question, does its link move. What the peer
        sends says nothing of that: a viewer whose window is shut may pong for ever."""
        if now - self.last_progress <= dead_after:
            return True
        return self.last is not None and self.kernel_queued == 0


# struct tcp_info (linux/tcp.h): __u64 tcpi_bytes_acked (Linux >= 4.1), __u32
# tcpi_notsent_bytes (>= 4.6), __u64 tcpi_delivery_rate (>= 4.9).
TCPI_BYTES_ACKED = slice(120, 128)
TCPI_NOTSENT_BYTES = slice(144, 148)
TCPI_DELIVERY_RATE = slice(160, 168)
TCPI_RTT = slice(68, 72)                  # microseconds, smoothed
TCPI_MIN_RTT = slice(148, 152)
TCPI_BUSY = slice(168, 176)               # microseconds busy, rwnd- and sndbuf-limited included
TCPI_DELIVERED = slice(192, 196)          # data segments acknowledged (Linux >= 4.18)
TCPI_OPTIONS = 5                          # a byte: bit 0, TCP timestamps are on
TCP_INFO_BYTES = 232                      # as much of the struct as is read


def link_sample(now: float, info: bytes, kernel: int, user: int, ipv6: bool = False
                ) -> LinkSample:
    """A ``LinkSample`` from Linux's ``struct tcp_info`` (fields past the end of an older
    kernel's struct read as unknown)."""
    def field(at: slice) -> int:
        return int.from_bytes(info[at], sys.byteorder) if len(info) >= at.stop else 0
    busy = field(TCPI_BUSY) / 1e6 if len(info) >= TCPI_BUSY.stop else -1.0
    stamps = len(info) > TCPI_OPTIONS and info[TCPI_OPTIONS] & 1
    header = (40 if ipv6 else 20) + 20 + (12 if stamps else 0)
    return LinkSample(now, field(TCPI_BYTES_ACKED), kernel, user, field(TCPI_NOTSENT_BYTES),
                      field(TCPI_DELIVERY_RATE), busy, field(TCPI_RTT) / 1e6,
                      field(TCPI_MIN_RTT) / 1e6, field(TCPI_DELIVERED), header)
