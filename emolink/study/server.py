"""The researcher's study server: the study page, and the answers appended to their CSV file.

It runs in the researcher's own process (``emolink study run``), on loopback unless told
otherwise, so the answers reach one place only: the file it was given. The page and its scripts
are the web folder's, answered by ``emolink.web.static.respond`` with the hub's headers (its CSP:
scripts from this origin only, connections back to it only). Routes::

    GET  /                 the study page (study.html)
    GET  /app/NAME         the web folder's files (the renderer, the model, the map)
    GET  /model            the study's weights file
    POST /study/start      a new participant: an id and their plan (points and sizes only)
    POST /study/answer     {"participant", "trial", "word", "placed", "ms"}: one CSV row

Bounds: a request head of at most ``MAX_HEAD`` bytes, a body of at most ``MAX_BODY``, one
request per connection, ``REQUEST_S`` for all of it, ``MAX_CONNECTIONS`` at once,
``max_participants`` plans, and per participant one row per trial of the plan, in order, each
once (so at most the plan's length). A POST must be ``Content-Type: application/json``, which a
page of another origin cannot send without a CORS preflight this server never grants.
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import json
import logging
import secrets
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..model.teaching import TeachingSet
from ..web.static import SECURITY_HEADERS, StaticResponse, respond
from .plan import COLUMNS, StudyError, Trial, answer_from_page, make_plan, words

log = logging.getLogger(__name__)

MAX_HEAD = 8192
MAX_BODY = 2048
REQUEST_S = 10.0
MAX_CONNECTIONS = 256
MAX_PARTICIPANTS = 1000
PAGE = "/app/study.html"


def json_response(status: int, reason: str, data: Any) -> StaticResponse:
    body = json.dumps(data, separators=(",", ":")).encode()
    return StaticResponse(status, reason, (
        ("Content-Type", "application/json"), ("Content-Length", str(len(body))),
        ("Cache-Control", "no-store")) + SECURITY_HEADERS, body)


def refusal(status: int, reason: str, why: str) -> StaticResponse:
    return json_response(status, reason, {"error": why})


@dataclass
class Participant:
    plan: tuple[Trial, ...]
    answered: int = 0


@dataclass
class Study:
    """What a study serves and keeps, without sockets: ``handle`` answers one request."""

    teaching: TeachingSet
    set_name: str
    model: bytes
    sizes: tuple[int, ...]
    out: Path
    max_participants: int = MAX_PARTICIPANTS
    participants: dict[str, Participant] = field(default_factory=dict)
    rows: int = 0

    def __post_init__(self) -> None:
        self.words = words(self.teaching)
        make_plan(self.teaching, self.sizes, 0)             # the sizes, checked at start
        self.check_file()

    def check_file(self) -> None:
        """A file that exists must be a study CSV (its header ours): answers are appended."""
        if self.out.exists() and self.out.stat().st_size > 0:
            with self.out.open(newline="", encoding="utf-8") as f:
                header = next(csv.reader(f), [])
            if tuple(header) != COLUMNS:
                raise StudyError(f"{self.out} exists and is not a study's answers file; "
                                 "give a new --out")
        else:
            with self.out.open("w", newline="", encoding="utf-8") as f:
                csv.writer(f).writerow(COLUMNS)

    def start(self) -> StaticResponse:
        if len(self.participants) >= self.max_participants:
            return refusal(503, "Service Unavailable", "the study is full")
        pid = secrets.token_urlsafe(9)
        plan = make_plan(self.teaching, self.sizes, secrets.randbits(64))
        self.participants[pid] = Participant(plan)
        faces = [[lb, [float(v) for v in self.teaching.points[i]]]
                 for i, lb in enumerate(self.teaching.labels)]
        return json_response(200, "OK", {
            "participant": pid, "set": self.set_name, "dims": self.teaching.dims,
            "axes": list(self.teaching.axes), "faces": faces, "words": list(self.words),
            "trials": [{"point": list(t.stimulus.point), "size": t.size} for t in plan]})

    def answer(self, body: bytes) -> StaticResponse:
        try:
            data = json.loads(body)
        except (ValueError, UnicodeDecodeError):
            return refusal(400, "Bad Request", "the body is not JSON")
        if not isinstance(data, dict):
            return refusal(400, "Bad Request", "the body is not a JSON object")
        who = self.participants.get(data.get("participant"))  # type: ignore[arg-type]
        if who is None:
            return refusal(404, "Not Found", "no such participant: reload the page")
        if data.get("trial") != who.answered or who.answered >= len(who.plan):
            return refusal(409, "Conflict", f"the next trial is {who.answered}")
        try:
            a = answer_from_page(data, str(data["participant"]), self.set_name,
                                 who.plan[who.answered], self.words)
        except StudyError as exc:
            return refusal(400, "Bad Request", str(exc))
        try:
            with self.out.open("a", newline="", encoding="utf-8") as f:
                csv.writer(f).writerow(a.row())
        except OSError as exc:                          # the researcher's to see, not the page's
            log.error("cannot write %s: %s", self.out, exc)
            return refusal(500, "Internal Server Error", "the answer could not be kept")
        who.answered += 1
        self.rows += 1
        return json_response(200, "OK", {"next": who.answered, "of": len(who.plan)})

    def handle(self, method: str, target: str, headers: dict[str, str],
               body: bytes) -> StaticResponse:
        path = target.split("?", 1)[0]
        if method == "GET":
            if path == "/":
                return respond(PAGE, headers.get("if-none-match"))
            return respond(target, headers.get("if-none-match"), model=self.model)
        if method != "POST":
            return refusal(405, "Method Not Allowed", "GET or POST only")
        if headers.get("content-type", "").split(";")[0].strip() != "application/json":
            return refusal(415, "Unsupported Media Type", "the body must be application/json")
        if path == "/study/start":
            return self.start()
        if path == "/study/answer":
            return self.answer(body)
        return refusal(404, "Not Found", "not found")


class BadRequest(Exception):
    def __init__(self, status: int, reason: str, why: str) -> None:
        super().__init__(why)
        self.response = refusal(status, reason, why)


async def read_request(reader: asyncio.StreamReader) -> tuple[str, str, dict[str, str], bytes]:
    """One HTTP/1.1 request: method, target, headers (lower-case names, the last of each),
    body; BadRequest past the bounds or for what is not HTTP/1.x."""
    try:
        head = await reader.readuntil(b"\r\n\r\n")
    except asyncio.LimitOverrunError:
        raise BadRequest(431, "Request Header Fields Too Large", "the head is too long") from None
    except asyncio.IncompleteReadError:
        raise BadRequest(400, "Bad Request", "the head is incomplete") from None
    try:
        lines = head[:-4].decode("ascii").split("\r\n")
    except UnicodeDecodeError:
        raise BadRequest(400, "Bad Request", "the head is not ASCII") from None
    parts = lines[0].split(" ")
    if len(parts) != 3 or not parts[2].startswith("HTTP/1.") or not parts[1].startswith("/"):
        raise BadRequest(400, "Bad Request", "not an HTTP/1.x request line")
    headers: dict[str, str] = {}
    for line in lines[1:]:
        name, colon, value = line.partition(":")
        if not colon or not name or name != name.strip():
            raise BadRequest(400, "Bad Request", "a malformed header line")
        headers[name.lower()] = value.strip()
    if "transfer-encoding" in headers:
        raise BadRequest(400, "Bad Request", "no Transfer-Encoding, a Content-Length")
    try:
        length = int(headers.get("content-length", "0"))
    except ValueError:
        raise BadRequest(400, "Bad Request", "Content-Length is not a number") from None
    if not 0 <= length <= MAX_BODY:
        raise BadRequest(413, "Content Too Large", f"a body is at most {MAX_BODY} bytes")
    try:
        body = await reader.readexactly(length)
    except asyncio.IncompleteReadError:
        raise BadRequest(400, "Bad Request", "the body is shorter than its length") from None
    return parts[0], parts[1], headers, body


def encode(response: StaticResponse) -> bytes:
    lines = [f"HTTP/1.1 {response.status} {response.reason}"]
    lines += [f"{k}: {v}" for k, v in response.headers] + ["Connection: close", "", ""]
    return "\r\n".join(lines).encode("latin-1") + response.body


class StudyServer:
    """``Study`` on a socket: ``async with StudyServer(study).running(host, port)``."""

    def __init__(self, study: Study) -> None:
        self.study = study
        self.connections = 0
        self.port = 0

    async def serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self.connections >= MAX_CONNECTIONS:
            writer.close()
            return
        self.connections += 1
        try:
            try:
                async with asyncio.timeout(REQUEST_S):
                    method, target, headers, body = await read_request(reader)
                response = self.study.handle(method, target, headers, body)
            except TimeoutError:
                return
            except BadRequest as exc:
                response = exc.response
            except OSError:                             # the peer went away
                return
            writer.write(encode(response))
            with contextlib.suppress(OSError, TimeoutError):
                async with asyncio.timeout(REQUEST_S):
                    await writer.drain()
        finally:
            self.connections -= 1
            writer.close()

    @contextlib.asynccontextmanager
    async def running(self, host: str = "127.0.0.1", port: int = 0) -> Any:
        server = await asyncio.start_server(self.serve, host, port, limit=MAX_HEAD)
        self.port = server.sockets[0].getsockname()[1]
        try:
            yield self
        finally:
            server.close()
            await server.wait_closed()


def parse_sizes(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise StudyError(f"sizes are whole pixels separated by commas, not {text!r}") from None


__all__: Sequence[str] = ("Study", "StudyServer", "parse_sizes", "read_request")
