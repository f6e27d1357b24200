"""The hub's asyncio shell: moves bytes between websockets and the pure ``Room`` logic."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import secrets
import socket
import ssl
import time
from collections.abc import AsyncIterator
from dataclasses import replace
from typing import TYPE_CHECKING
from urllib.parse import parse_qs

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.http11 import Request, Response

from ..errors import AuthError, LimitError, ProtocolError
from ..model import EmotionModel
from ..protocol import (
    MAX_CLIENT_MESSAGE_BYTES,
    CloseCode,
    ErrorCode,
    ErrorMsg,
    Hello,
)
from ..web import serve_static
from .auth import Claims, admit, check_class_seats, verify_token
from .config import (
    CLOSE_TIMEOUT_S,
    LISTEN_BACKLOG,
    HubConfig,
    HubStats,
    raise_open_file_limit,
)
from .connection import HubConnection
from .logs import fields
from .metrics import HubMetrics
from .ops import HubOps, http_response, split_target
from .room import Room
from .session import Session

if TYPE_CHECKING:
    from .cluster.backplane import Backplane

log = logging.getLogger("emolink.hub")



class Hub:
    """Rooms keyed by name, one model, one epoch; ``serve()`` runs it on a socket."""

    def __init__(self, config: HubConfig | None = None, model: EmotionModel | None = None) -> None:
        self.config = config or HubConfig()
        self.model = model or EmotionModel.builtin()
        self.epoch = secrets.randbits(32)
        self.rooms: dict[str, Room] = {}
        self.stats = HubStats()
        self.by_token: dict[str, Session] = {}
        self.server: Server | None = None
        self.health_problem: str | None = None  # set (e.g. by a cluster hub): /healthz is 503
        self.metrics = HubMetrics(self)
        self.ops = HubOps(self)
        self.cluster: Backplane | None = None   # set while running with ``config.redis``

    # -- connections -----------------------------------------------------------------------------

    def room_for(self, name: str) -> Room:
        """The room called ``name``, made if new (LimitError FULL over ``max_rooms``)."""
        room = self.rooms.get(name)
        if room is None:
            if len(self.rooms) >= self.config.max_rooms:
                raise LimitError(f"hub holds at most {self.config.max_rooms} rooms",
                                 ErrorCode.FULL)
            room = self.rooms[name] = Room(
                name, model_id=self.model.id, model_data=self.model.data, dims=self.model.dims,
                epoch=self.epoch, tick_hz=self.config.tick_hz,
                stale_after=self.config.stale_after, slow_close=self.config.slow_close,
                max_participants=self.config.max_participants)
        return room

    def release_room(self, room: Room) -> None:
        """Forget ``room`` once nobody is in it."""
        if room.empty and self.rooms.get(room.name) is room:
            if self.cluster is not None:
                self.cluster.released(room)
            del self.rooms[room.name]

    def claim_token(self, session: Session) -> None:
        """One connection per token: a second one replaces the first, like a reconnection."""
        assert session.token
        old = self.by_token.get(session.token)
        self.by_token[session.token] = session
        if old is not None and old is not session:
            log.info("token reused: replacing %s", old.who,
                     extra=fields("replaced", old.room.name if old.room else None, old.pid))
            old.close(CloseCode.POLICY, "replaced",
                      ErrorMsg(ErrorCode.AUTH, "replaced by a newer connection with this token"))

    def release_token(self, session: Session) -> None:
        if session.token and self.by_token.get(session.token) is session:
            del self.by_token[session.token]

    def process_request(self, ws: ServerConnection, request: Request) -> Response | None:
        """Before the upgrade: refuse over the connection cap (503) or with a bad token (401);
        answer a plain GET with the web app (``/healthz`` and ``/metrics``: ``ops.py``)."""
        answer = self.ops.http(ws, request)
        if answer is not None:
            return answer
        server = self.server
        if server is not None and len(server.connections) >= self.config.max_connections:
            return http_response(503, "hub full, try again later")
        static = serve_static(request, self.model.data)    # a plain GET: the web app
        if static is not None:
            return static
        token = url_token(request.path)
        if self.config.secret and token is not None:
            try:
                verify_token(self.config.secret, token)
            except AuthError as exc:
                return http_response(401, str(exc))
        return None

    def authorise(self, ws: ServerConnection, hello: Hello) -> tuple[Hello, Claims | None]:
        """On a private hub, the token decides the room, the name and the roles."""
        if not self.config.secret:
            return hello, None
        token = hello.token or url_token(ws.request.path if ws.request else "")
        claims = verify_token(self.config.secret, token)
        admit(claims, hello.room, hello.roles)
        claims = claims.for_name(hello.name)        # a class token: the student's name, seat
        check_class_seats(claims, self.by_token)
        return replace(hello, name=claims.name, token=None), claims

    async def handler(self, ws: HubConnection) -> None:  # type: ignore[override]
        """One connection's life; everything it does is in ``Session``."""
        ws.ping_rate, ws.ping_burst = self.config.ping_rate, self.config.ping_burst
        sock = ws.transport.get_extra_info("socket")
        if sock is not None and self.config.socket_send_buffer:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF,
                                self.config.socket_send_buffer)
        await Session(self, ws).run()

    def kick(self, room: Room, pid: int) -> None:
        """A host removes a participant: its connection is closed with 1008 (no ERROR: it is not
        refused for good, and may join again)."""
        target = room.kick(pid)
        if not isinstance(target, HubConnection):
            raise ProtocolError(f"participant {pid} is on another hub", ErrorCode.BAD_FIELD)
        log.info("kick room=%r id=%d", room.name, pid, extra=fields("kick", room.name, pid))
        if target.sink is not None:
            target.sink.close(CloseCode.POLICY, "removed by the host")

    def forward(self, room: Room) -> None:
        """Per-update forwarding (benchmark mode): this point to every viewer now."""
        data = room.encode(room.delta)
        room.delta.points.clear()
        viewers = [k for k in room.viewers if not self._blocked(k)]
        self._send(viewers, data)

    # -- ticks -----------------------------------------------------------------------------------

    def _send(self, recipients: list[object], data: bytes) -> None:
        for conn in recipients:
            assert isinstance(conn, HubConnection)
            conn.write_message(data)
        self.stats.frames_out += len(recipients)
        self.stats.bytes_out += len(data) * len(recipients)

    def _blocked(self, ws: object) -> bool:
        assert isinstance(ws, HubConnection)
        transport = ws.transport
        return transport is None or (transport.get_write_buffer_size()
                                     > self.config.write_buffer_limit)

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
        out = room.tick(now, self._blocked)
        for data, recipients in out.sends:
            self._send(recipients, data)
        for conn in out.close:
            assert isinstance(conn, HubConnection)
            log.warning("closing stuck viewer in room=%r (write buffer %d bytes)",
                        room.name, conn.transport.get_write_buffer_size(),
                        extra=fields("dropped", room.name, reason="stuck viewer"))
            self.stats.closed_slow += 1
            room.leave(conn)
            if conn.sink is not None:
                conn.sink.abort()
            else:
                conn.abort()   # its buffer is the problem: drop it, not flush it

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

    async def _stats_logger(self) -> None:
        self.stats.rate(time.monotonic())
        while True:
            await asyncio.sleep(self.config.stats_interval)
            pin, bout = self.stats.rate(time.monotonic())
            n = sum(len(r.participants) for r in self.rooms.values())
            v = sum(len(r.viewers) for r in self.rooms.values())
            log.info("stats rooms=%d participants=%d viewers=%d points_in/s=%.0f "
                     "bytes_out/s=%.0f bad=%d points_total=%d", len(self.rooms), n, v, pin,
                     bout, self.stats.bad_messages, self.stats.points_in,
                     extra=fields("stats", rooms=len(self.rooms), participants=n, viewers=v,
                                  points_in_per_s=round(pin), bytes_out_per_s=round(bout),
                                  bad=self.stats.bad_messages,
                                  points_total=self.stats.points_in))

    @contextlib.asynccontextmanager
    async def running(self) -> AsyncIterator[Hub]:
        """Serve on ``config.host:config.port`` (0 picks a free port, see ``.port``)."""
        if self.config.redis:
            from .cluster.backplane import Backplane

            self.cluster = Backplane(self, self.config.redis)
            await self.cluster.start()
        self.server = await serve(
            self.handler, self.config.host, self.config.port, compression=None,  # type: ignore
            create_connection=HubConnection, process_request=self.process_request,
            origins=self.allowed_origins(), ssl=self.ssl_context(),  # type: ignore[arg-type]
            max_size=MAX_CLIENT_MESSAGE_BYTES, ping_interval=self.config.ping_interval,
            ping_timeout=self.config.ping_timeout, close_timeout=CLOSE_TIMEOUT_S, max_queue=64,
            backlog=LISTEN_BACKLOG, reuse_port=self.config.reuse_port or None)
        tasks = [asyncio.create_task(self._ticker()), asyncio.create_task(self._stats_logger())]
        try:
            await self.ops.start()
            yield self
        finally:
            for t in tasks:
                t.cancel()
            await self.ops.stop()
            self.server.close()     # closes every connection with 1001 going away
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
