"""The example chat's own server: its static page, and its messages (kept in memory, the last
200, no accounts). emolink is not involved here: the page gets the emotion points from the hub.

    python examples/chat/server.py --port 8000
    # then open http://127.0.0.1:8000/?hub=http://127.0.0.1:8765&room=class-7b&name=Aiko

GET /messages?after=N   the messages after number N, as JSON [{n, name, text}, ...]
POST /messages          a JSON {name, text}; names up to 64 characters, texts up to 500
"""

from __future__ import annotations

import argparse
import json
import threading
from collections import deque
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

HERE = Path(__file__).resolve().parent
KEEP = 200
MAX_BODY = 4096


class Messages:
    """The last KEEP messages, numbered from 1."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.items: deque[dict[str, Any]] = deque(maxlen=KEEP)
        self.count = 0

    def add(self, name: str, text: str) -> dict[str, Any]:
        with self.lock:
            self.count += 1
            item = {"n": self.count, "name": name, "text": text}
            self.items.append(item)
            return item

    def after(self, n: int) -> list[dict[str, Any]]:
        with self.lock:
            return [m for m in self.items if m["n"] > n]


class Handler(SimpleHTTPRequestHandler):
    messages: Messages

    def log_message(self, format: str, *args: Any) -> None:   # quiet
        pass

    def end_headers(self) -> None:
        self.send_header("Cache-Control", "no-cache")
        super().end_headers()

    def reply(self, status: int, value: Any) -> None:
        body = json.dumps(value).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def do_GET(self) -> None:
        url = urlsplit(self.path)
        if url.path != "/messages":
            super().do_GET()
            return
        try:
            after = int(parse_qs(url.query).get("after", ["0"])[0])
        except ValueError:
            self.reply(400, {"error": "after: a number"})
            return
        self.reply(200, self.messages.after(after))

    def do_POST(self) -> None:
        if urlsplit(self.path).path != "/messages":
            self.reply(404, {"error": "not found"})
            return
        length = int(self.headers.get("Content-Length") or 0)
        if not 0 < length <= MAX_BODY:
            self.reply(413, {"error": f"a message is at most {MAX_BODY} bytes"})
            return
        try:
            value = json.loads(self.rfile.read(length))
            name, text = str(value["name"]).strip(), str(value["text"]).strip()
        except (ValueError, KeyError, TypeError):
            self.reply(400, {"error": "expected JSON {name, text}"})
            return
        if not (0 < len(name) <= 64 and 0 < len(text) <= 500):
            self.reply(400, {"error": "a name of 1-64 and a text of 1-500 characters"})
            return
        self.reply(200, self.messages.add(name, text))


def make_server(host: str, port: int) -> ThreadingHTTPServer:
    handler = type("ChatHandler", (Handler,), {"messages": Messages()})
    return ThreadingHTTPServer((host, port), partial(handler, directory=str(HERE)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    args = parser.parse_args()
    server = make_server(args.host, args.port)
    print(f"example chat on http://{args.host}:{server.server_address[1]}/", flush=True)
    server.serve_forever()


if __name__ == "__main__":
    main()
