"""The hub: a listening socket whose connections (``shell.Conn``) feed their ``Session`` cores,
the rooms they join (``HubDirectory``), and the hub's own tasks: the ticker, the keepalive sweep,
the stats line and (in a cluster) admissions, all supervised and awaited at shutdown."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import secrets
import ssl
import time
from collections.abc import AsyncIterator, Coroutine, Mapping
from typing import TYPE_CHECKING, Any
from urllib.parse import parse_qs

from websockets.http11 import Request, Response
from websockets.server import ServerProtocol

from ..errors import AuthError, WireError
from ..model import EmotionModel
from ..protocol import RateMsg, Status, Welcome
from ..web import serve_static
from ..web.links import start_lines
from ..web.static import embed_headers
from .admission import Admission
from .auth import verify_token
from .config import (
    CLOSE_TIMEOUT_S,
    LISTEN_BACKLOG,
    MAX_WRITE_BUFFER,
    HubConfig,
    HubStats,
    raise_open_file_limit,
)
from .directory import HubDirectory, Resumable, SeatEffect
from .events import (
    Abandon,
    Admit,
    AdmitFailed,
    Deadline,
    Event,
    Forward,
    Shutdown,
    Silent,
    Stuck,
)
from .limits import SessionLimits
from .logs import fields
from .metrics import HubMetrics
from .ops import HubOps, http_response, split_target
from .options import ConfigError
from .room import Room
from .session import Session, State
from .shell import HANDSHAKE_LOG, Conn, Limits
from .wsframe import encode_binary

if TYPE_CHECKING:
    from .cluster.backplane import Backplane

log = logging.getLogger("emolink.hub")

# Headers the hub reads as one value: given twice, the request is refused (400), never a 500.
SINGLE_HEADERS = ("Host", "Authorization", "If-None-Match", "Origin", "Sec-WebSocket-Key",
                  "Sec-WebSocket-Version", "X-Forwarded-For")
DRAINED_CLOSE_S = 0.5           # after a drain, how long shutdown waits for closes to finish
SWEEP_S = 0.5                    # how often connections are looked at: links, keepalive
# The sweep is spread over its half second: every SWEEP_S / SWEEP_PARTS it looks at the
# connections of one part (a connection joins the smallest), so 10,000 of them never hold
# the event loop (and the next tick) for one long look.
SWEEP_PARTS = 10


def check_config(config: HubConfig, model: EmotionModel) -> None:
    """Refuse at start what the wire cannot carry: build the messages every join will send."""
    try:
        Welcome(epoch=0, participant_id=0, model_id=model.id, dims=model.dims,
                tick_hz=config.tick_hz, stale_after=config.stale_after)
        Status(0, config.max_participants)
    except WireError as exc:
        raise ConfigError(f"the configuration cannot go on the wire: {exc}") from None
    if config.max_participants > 65535:
        raise ConfigError("max-participants: at most 65535 (participant ids are 16-bit)")
    try:
        embed_headers(tuple(config.embed_origins or ()))
    except ValueError as exc:
        raise ConfigError(f"embed-origins: {exc}") from None


class Hub:
    """Rooms keyed by name, one model, one epoch; ``running()`` serves it on a socket."""

    def __init__(self, config: HubConfig | None = None, model: EmotionModel | None = None) -> None:
        self.config = config = config or HubConfig()
        self.model = model or EmotionModel.builtin()
        check_config(config, self.model)
        self.epoch = secrets.randbits(32)
        self.stats = HubStats()
        self.directory = HubDirectory(config, self.model, self.epoch, self.stats)
        self.connections: dict[int, Conn] = {}
        # the same connections by sweep part (each joins the smallest)
        self._sweep_parts: list[dict[int, Conn]] = [{} for _ in range(SWEEP_PARTS)]
        self.open_sessions = 0                     # websockets past the handshake, not closed
        self.server: asyncio.Server | None = None
        self.health_problem: str | None = None     # set (e.g. by a cluster hub): /healthz 503
        self.ops = HubOps(self, lambda: self.metrics.render())
        self.metrics = HubMetrics(self, lambda: self.ops.draining,
                                  lambda: self.ops.health()[0] == 200)
        self.cluster: Backplane | None = None      # set while running with ``config.redis``
        self.session_limits = SessionLimits(
            join_deadline=config.join_deadline, point_rate=config.point_rate,
            point_burst=config.point_burst, abuse_limit=config.abuse_limit,
            ping_rate=config.ping_rate, ping_burst=config.ping_burst,
            forward_each=config.forward_each)
        self.admission = Admission(
            config.per_address, config.unjoined_per_address, config.new_per_address,
            config.new_per_address * 10, config.max_handshakes,
            config.max_unauthenticated or max(1, config.max_connections // 4),
            config.ipv6_prefix)
        self.directory.addresses = self.admission
        self.trusted_proxies = frozenset(config.trusted_proxies or ())
        self.directory.on_join = self.admission.joined
        self.shell_limits = Limits(config.handshake_timeout, CLOSE_TIMEOUT_S, MAX_WRITE_BUFFER,
                                   config.socket_send_buffer, config.max_backlog,
                                   config.tick_hz)
        self._ids = itertools.count(1)
        self._tasks: set[asyncio.Task[None]] = set()

    @property
    def rooms(self) -> dict[str, Room]:
        return self.directory.rooms

    @property
    def resume_seats(self) -> Mapping[bytes, Resumable]:
        return self.directory.resumes

    def seat_effects(self) -> list[SeatEffect]:
        return self.directory.take_effects()

    @property
    def by_token(self) -> dict[str, int]:
        return self.directory.by_token

    # -- the shell's host (shell.ShellHost) ------------------------------------------------------

    def handshake(self) -> ServerProtocol:
        return ServerProtocol(origins=self.allowed_origins(), logger=HANDSHAKE_LOG)  # type: ignore[arg-type]

    def accept(self, conn: Conn, address: str) -> str | None:
        """A new TCP connection: None to serve it, "" to cut it (a flood), or why it is
        refused (answered with HTTP 503)."""
        # Held from here, where connection_lost is sure to follow: a TLS handshake that fails
        # never makes a connection (nor loses one), so a Conn held from its factory stayed.
        self.connections[conn.id] = conn
        min(self._sweep_parts, key=len)[conn.id] = conn     # the parts stay even, whoever leaves
        verdict = self.admission.admit(conn.id, address, time.monotonic(),
                                       proxy=address in self.trusted_proxies)
        for victim in verdict.evict:            # the address holding the most handshakes
            other = self.connections.get(victim)
            if other is not None:
                other.abort()
        if verdict.ok:
            return None
        self.stats.refused_connections += 1
        return "" if verdict.flood else verdict.why

    def handshake_done(self, conn: Conn) -> None:
        self.admission.handshake_done(conn.id)

    def request(self, conn: Conn, request: Request) -> Response | None:
        """Before the upgrade: refuse over the limits (503) or with a bad token (401);
        answer a plain GET with the web app (``/healthz`` and ``/metrics``: ``ops.py``)."""
        for name in SINGLE_HEADERS:
            if len(request.headers.get_all(name)) > 1:
                return http_response(400, f"the {name} header is given more than once")
        answer = self.ops.http(request)
        if answer is not None:
            return answer
        if conn.address in self.trusted_proxies:
            client = request.headers.get_all(self.config.client_address_header)
            why = self.admission.rekey(conn.id, client[-1].split(",")[-1].strip()) if client \
                else ""
            if why:
                return http_response(503, why)
        if self.open_sessions >= self.config.max_connections:
            return http_response(503, "hub full, try again later")
        static = serve_static(request, self.model.data,      # a plain GET: the web app
                              embed_origins=self.config.embed_origins)
        if static is not None:
            return static
        token = url_token(request.path)
        if self.config.secret and token is not None:
            try:
                verify_token(self.config.secret, token)
            except AuthError as exc:
                return http_response(401, str(exc))
        elif self.config.secret:          # no token yet: the small budget, oldest out first
            for victim in self.admission.mark_unauthenticated(conn.id):
                other = self.connections.get(victim)
                if other is not None:
                    other.feed(Deadline())         # closed as a connection without HELLO
                    other.abort()
        return None

    def opened(self, conn: Conn, request: Request) -> Session:
        self.open_sessions += 1
        return Session(conn.id, self.directory, self.session_limits, url_token(request.path))

    def closed(self, conn: Conn) -> None:
        self.admission.closed(conn.id)
        for part in self._sweep_parts:
            part.pop(conn.id, None)
        if self.connections.pop(conn.id, None) is not None and conn.session is not None:
            self.open_sessions -= 1

    def notify(self, conn: int, event: Event) -> None:
        target = self.connections.get(conn)
        if target is not None:
            target.feed(event)

    def admit(self, conn: Conn, action: Admit) -> None:
        self.spawn(self._admit(conn, action), "cluster admission")

    async def _admit(self, conn: Conn, action: Admit) -> None:
        from .cluster.join import cluster_admit

        assert self.cluster is not None
        try:
            admitted = await cluster_admit(self.cluster, self.directory, action.hello,
                                           self.admission.address(conn.id))
        except WireError as exc:
            conn.feed(AdmitFailed(exc))
            return
        conn.feed(admitted)

    def abandon(self, action: Abandon) -> None:
        if self.cluster is not None:
            self.cluster.abandon(action.room, action.pid)
        room = self.rooms.get(action.room)
        if room is not None:
            self.directory.release_room(room)

    def forward(self, action: Forward) -> None:
        """Per-update forwarding (benchmark mode): this point to every viewer now."""
        room = action.room
        data = room.encode(room.delta)
        room.delta.points.clear()
        self._send([c for c in room.viewers if not self.blocked(c)], data)

    def _connection(self) -> Conn:
        return Conn(self, self.shell_limits, next(self._ids))

    # -- ticks -----------------------------------------------------------------------------------

    def _send(self, recipients: list[int], data: bytes) -> None:
        conns = self.connections
        framed = encode_binary(data)         # framed once, written to every recipient
        for cid in recipients:
            conn = conns.get(cid)
            if conn is not None:
                conn.send(data, framed)
        self.stats.frames_out += len(recipients)
        self.stats.bytes_out += len(data) * len(recipients)

    def blocked(self, conn: int) -> bool:
        """Whether viewer ``conn`` is backed up: over the write-buffer limit, or more queued
        than its link drains in the backlog bound (``link.py``)."""
        c = self.connections.get(conn)
        return c is None or c.blocked(time.monotonic(), self.config.write_buffer_limit)

    def moving(self, conn: int) -> bool:
        """Whether blocked viewer ``conn``'s link acknowledged bytes within ``slow_close``
        seconds. What the viewer sends does not count (a viewer that never reads may pong for
        ever); only where the link is not measured (no ``TCP_INFO``) does hearing from it."""
        c = self.connections.get(conn)
        if c is None:
            return False
        now, patience = time.monotonic(), self.config.slow_close
        if c.meter.last is None:
            return c.meter.progressing(now, c.last_heard, patience)
        return c.meter.acking(now, patience)

    def tick_once(self, now: float) -> None:
        """Send every room's frames for this tick; close viewers stuck too long.

        A room whose tick fails is logged with its traceback and skipped: one bad room never
        stops the others."""
        cluster = self.cluster
        for room in list(self.rooms.values()):
            try:
                if cluster is not None:
                    cluster.before_tick(room, now)
                self._tick_room(room, now)
            except Exception:
                self.stats.tick_errors += 1
                log.exception("tick failed in room=%r", room.name)
        if cluster is not None:
            cluster.after_ticks()

    def _tick_room(self, room: Room, now: float) -> None:
        out = room.tick(now, self.blocked, self.moving)
        for data, recipients in out.sends:
            self._send(recipients, data)
        for cid in out.close:
            log.warning("closing stuck viewer in room=%r", room.name,
                        extra=fields("dropped", room.name, reason="stuck viewer"))
            self.stats.closed_slow += 1
            self.notify(cid, Stuck())

    async def _ticker(self) -> None:
        period = 1.0 / self.config.tick_hz
        next_at = time.monotonic()
        while True:
            next_at += period
            await asyncio.sleep(max(0.0, next_at - time.monotonic()))
            now = time.monotonic()
            if now - next_at > period:      # fell behind: skip ticks rather than burst
                next_at = now
            try:
                t0 = time.perf_counter()
                self.tick_once(now)
                self.metrics.tick_seconds.observe(time.perf_counter() - t0)
            except Exception:               # never let the ticker die: every room would freeze
                log.exception("tick failed")

    async def _sweep(self) -> None:
        """Every ``SWEEP_S``: read the links worth reading (bytes in flight or queued, or
        written since: a viewer's frame rate follows its link), ping a connection silent for
        ``ping_interval``, and drop one that leaves the ping unanswered ``ping_timeout`` after
        its link delivered it (slow is not dead), or whose link made no progress at all for
        ``ping_interval + ping_timeout``."""
        part = 0
        while True:
            await asyncio.sleep(SWEEP_S / SWEEP_PARTS)
            self._sweep_part(self._sweep_parts[part], time.monotonic())
            part = (part + 1) % SWEEP_PARTS
            if part:
                continue
            self._even_parts()
            try:
                self.directory.expire(time.monotonic())
                self._release_snapshots()
            except Exception:
                log.exception("expiring held seats failed")

    def _even_parts(self) -> None:
        """Deal the connections out again when leaves made a part twice its share (a client
        keeping every tenth connection it opened filled one part): O(connections), once a
        round at most, and only then."""
        parts = self._sweep_parts
        if max(map(len, parts)) <= 2 * len(self.connections) // SWEEP_PARTS + SWEEP_PARTS:
            return
        every = [c for part in parts for c in part.values()]
        for k, part in enumerate(parts):
            part.clear()
            part.update((c.id, c) for c in every[k::SWEEP_PARTS])

    def _sweep_part(self, conns: dict[int, Conn], now: float) -> None:
        # A connection heard from lately, with no ping out and an idle link (nothing in
        # flight, a heartbeat's worth written), has nothing to look at: skipped cheaply
        # (thousands of them, twice a second).
        heard_after = now - self.config.ping_interval
        for conn in list(conns.values()):
            if conn.last_heard >= heard_after and conn.ping_sent is None \
                    and not conn.link_due():
                continue
            try:
                self._look_at(conn, now)
            except Exception:
                log.exception("sweep failed for connection %d", conn.id)

    def _release_snapshots(self) -> None:
        """A snapshot counts against the budget until its viewer's queue has taken it in."""
        budget = self.directory.snapshots
        for cid, size in list(budget.pending.items()):
            conn = self.connections.get(cid)
            if conn is None or conn.buffered() <= size // 2:
                budget.release(cid)

    def _look_at(self, conn: Conn, now: float) -> None:
        cfg = self.config
        session = conn.session
        if session is None or session.state not in (State.CONNECTED, State.ADMITTING,
                                                    State.JOINED):
            return
        room = session.room
        silent = now - conn.last_heard
        if not (conn.link_due() or silent > cfg.ping_interval or conn.ping_sent is not None):
            return
        conn.sample_link(now)
        if room is not None and conn.id in room.viewers:
            hz = conn.meter.frame_hz()
            if room.pace(conn.id, hz) and session.hello is not None and session.hello.options \
                    and session.hello.options.rate:
                conn.send(RateMsg(hz).serialize())     # it asked to be told its rate
        if conn.unanswered(now, cfg.ping_timeout, cfg.ping_interval + cfg.ping_timeout):
            log.info("dropping connection %d: silent for %.0f s", conn.id, silent)
            conn.feed(Silent())         # close 4000, a seat held; reset if it is not taken
        elif silent > cfg.ping_interval and conn.ping_sent is None:
            conn.ping()

    async def _stats_logger(self) -> None:
        self.stats.rate(time.monotonic())
        while True:
            await asyncio.sleep(self.config.stats_interval)
            pin, bout = self.stats.rate(time.monotonic())
            rooms = self.rooms.values()
            n = sum(len(r.participants) for r in rooms)
            v = sum(len(r.viewers) for r in rooms)
            log.info("stats rooms=%d participants=%d viewers=%d points_in/s=%.0f "
                     "bytes_out/s=%.0f bad=%d points_total=%d", len(self.rooms), n, v, pin,
                     bout, self.stats.bad_messages, self.stats.points_in,
                     extra=fields("stats", rooms=len(self.rooms), participants=n, viewers=v,
                                  points_in_per_s=round(pin), bytes_out_per_s=round(bout),
                                  bad=self.stats.bad_messages,
                                  points_total=self.stats.points_in))

    # -- the hub's own tasks ---------------------------------------------------------------------

    def spawn(self, coro: Coroutine[Any, Any, None], what: str) -> None:
        """Run ``coro`` under the hub: its failure is logged; shutdown cancels and awaits it."""
        task = asyncio.get_running_loop().create_task(coro)
        self._tasks.add(task)

        def done(t: asyncio.Task[None]) -> None:
            self._tasks.discard(t)
            if not t.cancelled() and t.exception() is not None:
                log.error("%s failed", what, exc_info=t.exception())

        task.add_done_callback(done)

    async def _stop_tasks(self) -> None:
        tasks = list(self._tasks)
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    @contextlib.asynccontextmanager
    async def running(self) -> AsyncIterator[Hub]:
        """Serve on ``config.host:config.port`` (0 picks a free port, see ``.port``)."""
        cfg = self.config
        if cfg.redis:
            from .cluster.backplane import Backplane

            self.cluster = Backplane(self, cfg.redis)
            self.directory.clustered = True
            self.directory.on_release = self.cluster.released
            await self.cluster.start()
        loop = asyncio.get_running_loop()
        # A snapshot queued for many viewers is one buffer only where the transports keep it.
        self.directory.snapshots.shared = type(loop).__module__.startswith("uvloop")
        self.server = await loop.create_server(
            self._connection, cfg.host, cfg.port, ssl=self.ssl_context(), backlog=LISTEN_BACKLOG,
            reuse_port=cfg.reuse_port or None)
        self.spawn(self._ticker(), "the ticker")
        self.spawn(self._sweep(), "the connection sweep")
        self.spawn(self._stats_logger(), "the stats logger")
        try:
            await self.ops.start()
            yield self
        finally:
            await self._shutdown()

    async def _shutdown(self) -> None:
        """Stop listening, close every connection with 1001, then stop the hub's tasks."""
        assert self.server is not None
        self.server.close()
        for conn in list(self.connections.values()):
            if conn.session is not None:
                conn.feed(Shutdown())
            else:
                conn.abort()
        # After a drain every client has had its 1012: exit within a second of the window.
        end = time.monotonic() + (DRAINED_CLOSE_S if self.ops.drained else CLOSE_TIMEOUT_S)
        while self.connections and time.monotonic() < end:
            await asyncio.sleep(0.02)
        for conn in list(self.connections.values()):
            conn.abort()
        await self.ops.stop()
        await self._stop_tasks()
        await self.server.wait_closed()
        if self.cluster is not None:
            await self.cluster.stop()

    @property
    def port(self) -> int:
        assert self.server is not None
        return int(self.server.sockets[0].getsockname()[1])

    @property
    def url(self) -> str:
        scheme = "wss" if self.config.certfile else "ws"
        return f"{scheme}://{self.config.host}:{self.port}"

    def allowed_origins(self) -> list[str | None] | None:
        """The Origin allowlist for the handshake. Native clients send no Origin: they are let in
        unless ``require_origin`` (browsers always send one, so the list still guards them)."""
        if self.config.origins is None:
            return None
        extra: list[str | None] = [] if self.config.require_origin else [None]
        return [*self.config.origins, *extra]

    def ssl_context(self) -> ssl.SSLContext | None:
        if not self.config.certfile:
            return None
        ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
        ctx.load_cert_chain(self.config.certfile, self.config.keyfile)
        return ctx

    async def serve_forever(self, ready: asyncio.Event | None = None) -> None:
        """Run until SIGINT, or SIGTERM and a drain (``ops.py``), then close every connection."""
        raise_open_file_limit()
        async with self.running():
            print(f"emolink hub listening on {self.url} (model {self.model.id}, "
                  f"tick {self.config.tick_hz:g} Hz, epoch {self.epoch:08x})", flush=True)
            for line in start_lines(self.config.host, self.port, bool(self.config.secret),
                                    tls=bool(self.config.certfile)):
                print(line, flush=True)
            if self.config.secret:
                log.info("private rooms: every connection needs a token (emolink token)")
            elif is_loopback(self.config.host):
                log.info("open rooms (no --secret): listening on loopback only")
            else:
                log.warning("open rooms (no --secret) on %s: anyone who can reach this port "
                            "may join any room", self.config.host)
            if ready is not None:
                ready.set()
            await self.ops.run_until_signalled()
            log.info("shutting down", extra=fields("shutdown"))


def url_token(path: str) -> str | None:
    """The ``token`` query parameter of a request path, if any."""
    target = split_target(path)
    values = parse_qs(target.query).get("token") if target is not None else None
    return values[0] if values else None


def is_loopback(host: str) -> bool:
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
