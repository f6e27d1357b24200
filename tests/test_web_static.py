"""The web client's static side: the pure path -> response module, the hub serving it over
real HTTP on 127.0.0.1, join links, and the JS codec run in node on protocol.md's examples."""

from __future__ import annotations

import asyncio
import json
import re
import socket
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import pytest

from emolink.model import EmotionModel
from emolink.model.params import FACE_PARAMS
from emolink.web import respond
from emolink.web.links import base_url, grid_url, join_url, map_url
from emolink.web.static import CSP, SITE, etag, file_for

from .helpers import running_hub
from .test_protocol_spec import spec_examples

STATIC = Path(resources.files("emolink.web").joinpath("static"))  # type: ignore[arg-type]
ROOT = Path(__file__).resolve().parent.parent
TRAVERSALS = [
    "/app/../static.py", "/app/..%2fstatic.py", "/app/%2e%2e/static.py",
    "/app/../../pyproject.toml",
    "/../pyproject.toml", "/app//etc/passwd", "/app/%2Fetc%2Fpasswd", "/app/..\\static.py",
    "/app/index.html%00.js", "/app/.hidden.js", "/app/static.py", "/app/__init__.py",
    "//etc/passwd", "/etc/passwd", "/view/../../pyproject.toml", "/app/", "/app",
    "/index.html", "/app/map.js/", "/app/MAP.JS", "/app/%ff.js", "/model/../pyproject.toml",
    "/app/" + "a" * 5000 + ".js",
]


def test_routes_content_types_and_security_headers() -> None:
    for target, ctype, name in (("/", "text/html", "index.html"),
                                ("/?room=r&name=n&token=x.y.z", "text/html", "index.html"),
                                ("/view?room=r", "text/html", "view.html"),
                                ("/app/map.js", "text/javascript", "map.js"),
                                ("/app/style.css", "text/css", "style.css")):
        r = respond(target)
        assert r.status == 200, target
        assert (r.header("Content-Type") or "").startswith(ctype), target
        assert r.body == (STATIC / name).read_bytes()
        assert r.header("Content-Length") == str(len(r.body))
        assert r.header("Content-Security-Policy") == CSP
        assert r.header("X-Content-Type-Options") == "nosniff"
        assert r.header("Referrer-Policy") == "no-referrer"       # the token is in the URL
        assert r.header("Cache-Control") == "no-cache" and r.header("ETag") == etag(r.body)
    assert "script-src 'self'" in CSP and "unsafe-inline" not in CSP and "default-src 'none'" in CSP


def test_etag_revalidation_gives_304() -> None:
    tag = respond("/app/client.js").header("ETag")
    r = respond("/app/client.js", if_none_match=f'"nope", {tag}')
    assert r.status == 304 and r.body == b"" and r.header("ETag") == tag
    assert respond("/app/client.js", if_none_match='"other"').status == 200


def test_model_route_serves_the_hubs_weights_only_when_given() -> None:
    model = EmotionModel.builtin()
    r = respond("/model", model=model.data)
    assert r.status == 200 and r.body == model.data
    assert r.header("Content-Type") == "application/octet-stream"
    assert respond("/model").status == 404


@pytest.mark.parametrize("target", TRAVERSALS)
def test_path_traversal_and_unknown_paths_get_404(target: str) -> None:
    r = respond(target)
    assert r.status == 404 and r.body == b"not found\n", target
    assert r.header("Cache-Control") == "no-store"
    assert file_for(target) is None


def test_only_files_of_the_web_folder_are_servable() -> None:
    names = {p.name for p in STATIC.iterdir() if p.is_file()}
    assert set(SITE) <= names
    assert {"index.html", "view.html", "map.js", "view.js", "msgpack.js", "style.css"} <= set(SITE)
    assert not any(n.endswith(".py") for n in SITE)


def test_pages_load_nothing_from_elsewhere_and_no_inline_script() -> None:
    for name in ("index.html", "view.html", "embed-map.html", "embed-grid.html"):
        html = (STATIC / name).read_text()
        for ref in re.findall(r'(?:src|href)="([^"]*)"', html):
            assert ref.startswith("/app/") or ref.startswith("data:"), (name, ref)
        assert re.search(r"<script(?![^>]*\bsrc=)", html) is None      # CSP forbids inline
        assert "style=" not in html
    for name in SITE:
        text = SITE[name].decode()
        assert "http://" not in text, name
        assert "https://" not in text


def _http(port: int, target: str, extra: str = "") -> tuple[int, dict[str, str], bytes]:
    """One raw GET (no client-side path normalisation), bounded by a 5 s timeout."""
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1\r\n{extra}\r\n".encode())
        data = b""
        for _ in range(10000):
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode().split("\r\n")
    headers = {k.lower(): v.strip() for k, _, v in (ln.partition(":") for ln in lines[1:])}
    return int(lines[0].split()[1]), headers, body


def test_the_hub_serves_the_app_over_http_and_refuses_traversal() -> None:
    async def main() -> None:
        async with running_hub() as hub:
            port = hub.port
            loop = asyncio.get_running_loop()

            def get(target: str, extra: str = "") -> tuple[int, dict[str, str], bytes]:
                return _http(port, target, extra)

            status, headers, body = await loop.run_in_executor(None, get, "/view?room=a")
            assert status == 200 and body == (STATIC / "view.html").read_bytes()
            assert headers["content-type"] == "text/html; charset=utf-8"
            assert headers["content-security-policy"] == CSP
            status, headers, body = await loop.run_in_executor(None, get, "/app/msgpack.js")
            assert status == 200 and headers["content-type"].startswith("text/javascript")
            status, _, body = await loop.run_in_executor(None, get, "/model")
            assert status == 200 and body == hub.model.data
            tag = headers["etag"]
            status, _, body = await loop.run_in_executor(
                None, get, "/app/msgpack.js", f"If-None-Match: {tag}\r\n")
            assert status == 304 and body == b""
            for target in TRAVERSALS[:12]:
                status, _, body = await loop.run_in_executor(None, get, target)
                assert status == 404 and b"import" not in body, target
    asyncio.run(asyncio.wait_for(main(), 30))


def test_teaching_faces_in_js_equal_the_toml_files() -> None:
    text = (STATIC / "teach.js").read_text()
    for name in ("paper", "ekman3d"):
        t = tomllib.loads(resources.files("emolink.model").joinpath(f"data/{name}.toml")
                          .read_text())
        faces = ", ".join(f'[{json.dumps(f["label"])}, {json.dumps(f["at"])}]' for f in t["face"])
        assert f"name: {json.dumps(name)}, axes: {json.dumps(t['axes'])}" in text
        assert f"faces: [{faces}]" in text


def node(script: str) -> str:
    r = subprocess.run(["node", "--input-type=module", "-e", script], capture_output=True,
                       text=True, timeout=30, cwd=STATIC)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


def test_js_face_ranges_equal_the_python_ones() -> None:
    out = json.loads(node("import { FACE_PARAMS } from './model.js';"
                          "console.log(JSON.stringify(FACE_PARAMS));"))
    assert out == [[p.name, p.lo, p.hi] for p in FACE_PARAMS]


# What each protocol.md example decodes to, as JSON (bytes as {"bin": hex}).
DECODED = {
    "point_2d": {"bin": "fe7f"},
    "point_3d": {"bin": "00be7f"},
    "hello": [1, 1, "class-7b", "Aiko", 3, "8a8c7e4ed973", None],
    "kick": [2, 5],
    "notice_end": [5, "end", ""],
    "hub_notice_end": [24, "end", "the class has ended"],
    "notice_readmit": [5, "readmit", "Aiko"],
    "hub_notice_removed": [24, "removed", "Aiko"],
    "hub_notice_recorded": [24, "recorded", "recorder"],
    "hub_notice_unrecorded": [24, "unrecorded", ""],
    "hub_notice_expiring": [24, "expiring", "your link expires in 5 minutes"],
    "welcome": [16, 1, 0x1234ABCD, 5, "8a8c7e4ed973", 2, {"f64": 20.0}, {"f64": 12.0}],
    "frame": [17, 42, 0, {"bin": "0005fe7f0009007f"}, [9, "Ben"], [3], [], 2],
    "snapshot": [17, 1, 1, {"bin": "0005fe7f"}, [5, "Aiko"], [], [5], 1],
    "model": [18, "8a8c7e4ed973", {"bin": b"EMOW...".hex()}],
    "status": [19, 2, 31],
    "error": [20, 10, "this connection has no send role"],
    "rate": [21, {"f64": 5.0}],
    "heartbeat": [17, 43, 0, {"bin": ""}, [], [], [], 2],
}
SECRET_HEX = "00112233445566778899aabbccddeeff"
DECODED |= {    # the options maps: a JS Map both ways
    "hello_resume": [1, 1, "class-7b", "Aiko", 3, "8a8c7e4ed973", None,
                     {"map": {"resume": None}}],
    "hello_presenting": [1, 1, "class-7b", "Aiko", 1, None, None,
                         {"map": {"resume": {"bin": SECRET_HEX}}}],
    "welcome_resume": [16, 1, 0x1234ABCD, 5, "8a8c7e4ed973", 2, {"f64": 20.0}, {"f64": 12.0},
                       {"map": {"resume": {"bin": SECRET_HEX}, "grace": {"f64": 30.0}}}],
    "welcome_resumed": [16, 1, 0x5678EF01, 5, "8a8c7e4ed973", 2, {"f64": 20.0}, {"f64": 12.0},
                        {"map": {"resume": {"bin": "ffeeddccbbaa99887766554433221100"},
                                 "grace": {"f64": 30.0}, "resumed": True}}],
    "hello_rate": [1, 1, "class-7b", "Ben", 2, "8a8c7e4ed973", None, {"map": {"rate": True}}],
    "hello_records": [1, 1, "class-7b", "recorder", 2, None, None, {"map": {"records": True}}],
    "hello_entered": [1, 1, "class-7b", "T", 2, None, None,
                      {"map": {"rate": True, "entered": True}}],
    "entered": [25, [5, 42, 9, 0]],
}
DECODED |= {    # a lecture's subscriptions and the room's summary (protocol.md, *Subscriptions*)
    "subscribe": [3, 0, 30, []],
    "subscribe_ids": [3, 0, 0, [5, 9]],
    "subscribe_none": [3, 0, 0, []],
    "members_ask": [4, 1, 0, 50],
    "summary": [22, 40, 31, 1, ["happy", "sad"], [20, 10], {"bin": "9678"}, {"bin": "3c28"},
                {"bin": "00" * 36 + "ff" + "00" * 27}],
    "members": [23, 1, 0, 2, [5, "Aiko", 9, "Ben"]],
}

NODE_CODEC = """
import { decode, encode, Float64 } from './msgpack.js';
import { parseHub, hello, point, kick, notice } from './protocol.js';
const vectors = JSON.parse(process.argv[1]);
const hex = (b) => Buffer.from(b).toString('hex');
const toJson = (v) => v instanceof Uint8Array ? { bin: hex(v) }
  : v instanceof Map ? { map: Object.fromEntries([...v].map(([k, x]) => [k, toJson(x)])) }
  : Array.isArray(v) ? v.map(toJson) : (typeof v === 'number' && !Number.isInteger(v))
  ? { f64: v } : v;
const fromJson = (v) => v === null ? null : Array.isArray(v) ? v.map(fromJson)
  : typeof v === 'object' ? ('bin' in v ? Uint8Array.from(Buffer.from(v.bin, 'hex'))
  : 'map' in v ? new Map(Object.entries(v.map).map(([k, x]) => [k, fromJson(x)]))
  : new Float64(v.f64)) : v;
const out = {};
for (const [name, [h, want]] of Object.entries(vectors)) {
  const bytes = Uint8Array.from(Buffer.from(h, 'hex'));
  let got = toJson(decode(bytes));
  // 20.0 decodes to a whole number; say it was a float64 as the bytes do
  if (name.startsWith('welcome')) got = got.map((x, i) => (i === 6 || i === 7 ? { f64: x } : x));
  if (name.startsWith('welcome_resume')) got[8].map.grace = { f64: got[8].map.grace };
  if (name === 'rate') got = got.map((x, i) => (i === 1 ? { f64: x } : x));
  out[name] = { decoded: got, encoded: hex(encode(fromJson(want))) };
  if (Array.isArray(want) && want[0] >= 16) out[name].parsed = parseHub(bytes, 2).type;
}
out.builders = {
  hello: hex(hello({ room: 'class-7b', name: 'Aiko', roles: 3, modelId: '8a8c7e4ed973' })),
  point_2d: hex(point([1.0, 0.0])), point_3d: hex(point([-1.0, 0.5, 0.0])), kick: hex(kick(5)),
  notice_end: hex(notice('end')), notice_readmit: hex(notice('readmit', 'Aiko')),
};
const bad = {};
for (const [name, h] of Object.entries(JSON.parse(process.argv[2]))) {
  try { decode(Uint8Array.from(Buffer.from(h, 'hex'))); bad[name] = 'accepted'; }
  catch (e) { bad[name] = e.constructor.name; }
}
out.bad = bad;
console.log(JSON.stringify(out));
"""

MALFORMED = {"trailing": "9302050000", "truncated_array": "9302", "truncated_str": "a54169",
             "map_int_key": "810102", "big_map": "de0001a161a162", "ext": "d40100",
             "bad_utf8": "a2c328", "empty": "", "huge_array": "ddffffffff"}


def test_js_codec_on_every_protocol_md_example() -> None:
    found = spec_examples()
    assert set(found) == set(DECODED)
    vectors = {name: [found[name].hex(), DECODED[name]] for name in found}
    r = subprocess.run(["node", "--input-type=module", "-e", NODE_CODEC, json.dumps(vectors),
                        json.dumps(MALFORMED)], capture_output=True, text=True,
                       timeout=30, cwd=STATIC)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    for name, data in found.items():
        assert out[name]["decoded"] == DECODED[name], name
        assert out[name]["encoded"] == data.hex(), name          # byte for byte
    for name in ("welcome", "frame", "snapshot", "model", "status", "error", "rate", "heartbeat",
                 "welcome_resume", "welcome_resumed", "hub_notice_end", "hub_notice_removed",
                 "hub_notice_recorded", "hub_notice_unrecorded", "hub_notice_expiring",
                 "entered"):
        assert out[name]["parsed"] == {"snapshot": "frame", "heartbeat": "frame",
                                       "hub_notice_end": "notice",
                                       "hub_notice_removed": "notice",
                                       "hub_notice_recorded": "notice",
                                       "hub_notice_unrecorded": "notice",
                                       "hub_notice_expiring": "notice",
                                       "welcome_resume": "welcome",
                                       "welcome_resumed": "welcome"}.get(name, name)
    for name, h in out["builders"].items():
        assert h == found[name].hex(), name
    assert out["bad"] == dict.fromkeys(MALFORMED, "MsgpackError")


def test_join_links() -> None:
    assert base_url("ws://127.0.0.1:8765") == "http://127.0.0.1:8765"
    assert base_url("https://hub.example/") == "https://hub.example"
    with pytest.raises(ValueError):
        base_url("ftp://x")
    assert map_url("http://h:1", "class 7b", "Aiko") == "http://h:1/?room=class+7b&name=Aiko"
    assert grid_url("http://h:1", "r", "T") == "http://h:1/view?room=r&token=T"
    assert join_url("http://h:1", "r", "A", "sender", "T") == "http://h:1/?room=r&name=A&token=T"
    assert join_url("http://h:1", "r", "A", "viewer", "T") == "http://h:1/view?room=r&token=T"
    # The teacher (a host) gets the grid with the mood overview open.
    assert join_url("http://h:1", "r", "A", "host", "T") == \
        "http://h:1/view?room=r&mood=1&token=T"


def test_token_link_command() -> None:
    secret = "s" * 40
    r = subprocess.run([sys.executable, "-m", "emolink", "token", "--room", "r", "--name",
                        "Aiko", "--role", "sender", "--secret", secret, "--link", "--hub-url",
                        "http://127.0.0.1:9"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    url = r.stdout.strip()
    assert url.startswith("http://127.0.0.1:9/?room=r&name=Aiko&token=ey")
    from emolink.hub.auth import verify_token

    claims = verify_token(secret, url.split("token=")[1])
    assert (claims.room, claims.name) == ("r", "Aiko")


def test_embed_pages_are_framed_only_by_the_listed_origins() -> None:
    for target, name in (("/embed/map?room=r&name=n&parent=https://chat.example", "embed-map.html"),
                         ("/embed/grid?room=r", "embed-grid.html")):
        r = respond(target)
        assert r.status == 200 and r.body == (STATIC / name).read_bytes()
        assert r.header("Content-Security-Policy") == CSP          # by default: nobody
        assert "frame-ancestors 'none'" in CSP and r.header("X-Frame-Options") == "DENY"
        origins = ("https://chat.example", "http://127.0.0.1:8000")
        r = respond(target, embed_origins=origins)
        csp = r.header("Content-Security-Policy") or ""
        assert "frame-ancestors https://chat.example http://127.0.0.1:8000" in csp
        assert csp.replace("frame-ancestors https://chat.example http://127.0.0.1:8000",
                           "frame-ancestors 'none'") == CSP         # nothing else loosened
        assert r.header("X-Frame-Options") is None
    for target in ("/", "/view?room=r", "/app/emolink.js"):            # the rest stays unframed
        r = respond(target, embed_origins=("https://chat.example",))
        assert r.header("Content-Security-Policy") == CSP and r.header("X-Frame-Options") == "DENY"
    for bad in ("https://a.example; script-src *", "'self'", "https://a.example\r\nX: y"):
        with pytest.raises(ValueError):
            respond("/embed/map", embed_origins=(bad,))


def test_scripts_and_the_model_are_readable_from_other_origins_pages_are_not() -> None:
    model = EmotionModel.builtin().data
    for target in ("/app/emolink.js", "/app/components.js", "/model"):
        assert respond(target, model=model).header("Access-Control-Allow-Origin") == "*", target
    for target in ("/", "/view", "/embed/map", "/app/style.css"):
        assert respond(target, model=model).header("Access-Control-Allow-Origin") is None


def test_embed_origins_option_takes_origins_only() -> None:
    from emolink.hub import HubConfig
    from emolink.hub.options import ConfigError, resolve

    ok = resolve(HubConfig, {}, env={"EMOLINK_EMBED_ORIGINS":
                                     "https://chat.example, http://127.0.0.1:8000,"
                                     "https://*.school.example,http://[::1]:9000"})
    assert ok.values["embed_origins"] == ["https://chat.example", "http://127.0.0.1:8000",
                                          "https://*.school.example", "http://[::1]:9000"]
    assert resolve(HubConfig, {}, env={}).values["embed_origins"] is None
    for bad in ("https://chat.example/", "https://chat.example/path", "*", "'self'",
                "chat.example", "ftp://chat.example", "https://a.example;b"):
        with pytest.raises(ConfigError, match="embed-origins"):
            resolve(HubConfig, {}, env={"EMOLINK_EMBED_ORIGINS": bad})
    out = subprocess.run([sys.executable, "-m", "emolink", "hub", "--embed-origins",
                          "https://chat.example/x"], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "embed-origins" in out.stderr
    assert "Traceback" not in out.stderr


def test_the_npm_package_lists_every_file_the_module_imports() -> None:
    package = json.loads((STATIC / "package.json").read_text())
    files = set(package["files"])
    todo, seen = ["emolink.js", "components.js"], set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        todo += re.findall(r'(?:from|import) "\./([a-z0-9_-]+\.js)"', SITE[name].decode())
    assert seen <= files, seen - files
    for name in files:
        assert (STATIC / name).is_file(), name
    assert package["exports"]["."]["default"] == "./emolink.js"
    assert package["types"] == "./emolink.d.ts" and "private" not in package


def test_the_modules_built_in_weights_are_the_packages_default_model() -> None:
    import base64

    text = SITE["weights.js"].decode()
    b64 = "".join(re.findall(r'"([A-Za-z0-9+/=]+)"',
                             text.split("DEFAULT_WEIGHTS_B64 =")[1].split(";")[0]))
    model = EmotionModel.builtin()
    assert base64.b64decode(b64) == model.data and model.face == 2
    assert f'DEFAULT_ID = "{model.id}"' in text
    # emolink.js imports the built-in model by its old names: they are the default's.
    assert "PAPER_ID = DEFAULT_ID;" in text and "PAPER_WEIGHTS_B64 = DEFAULT_WEIGHTS_B64;" in text
