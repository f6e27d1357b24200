"""``emolink token``: a token or a link for a private room, a class link, or a roster's links.

The hub's address for links defaults to the one ``emolink hub`` would use with the same
configuration (``--config``/``EMOLINK_CONFIG``, ``EMOLINK_HOST``, ``EMOLINK_PORT``), so a link
names the hub's real port.
"""

from __future__ import annotations

import argparse
import csv
import html
import os
import sys
import unicodedata
from pathlib import Path

from ..errors import AuthError, EmolinkError
from ..hub.auth import DEFAULT_TTL_S, ROLES, SECRET_ENV, mint_class_token, mint_token
from .args import (
    SubParsers,
    add_class_length,
    add_command,
    class_length,
    positive_float,
    positive_int,
)

MAX_ROSTER = 5000
CLASS_SLACK_S = 900.0       # a class's links are made before it starts
TEACHER_SLACK_S = 1800.0    # the teacher's grid and the recording outlast the students' links


def register(sub: SubParsers) -> None:
    p = add_command(sub, "token", f"mint a token for a private room (reads {SECRET_ENV})",
                    run_token)
    p.add_argument("--room", required=True, help="the room the token admits to")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--name", help="the name the holder appears under")
    what.add_argument("--class", dest="class_seats", type=positive_int, metavar="N",
                      help="one link for a class of at most N students, each choosing a name")
    what.add_argument("--roster", metavar="NAMES.txt",
                      help="a link for each name in the file (one a line): writes CSV and a "
                           "printable HTML page with a QR code per student")
    p.add_argument("--role", choices=sorted(ROLES), default=None,
                   help="with --name: sender sends a point; viewer watches; host: both, and "
                        "may kick (default sender)")
    p.add_argument("--ttl", type=positive_float, default=None,
                   help=f"seconds it stays valid (default: from --class-length, else "
                        f"{DEFAULT_TTL_S})")
    add_class_length(p, f"the students' links last it and {CLASS_SLACK_S // 60:.0f} min "
                        f"(made before the class starts), the teacher's (host, viewer) and "
                        f"{TEACHER_SLACK_S // 60:.0f} min, so it outlasts theirs")
    p.add_argument("--secret", default=None,
                   help=f"the hub's secret; prefer setting {SECRET_ENV}, since a command line "
                        "shows in ps")
    p.add_argument("--link", action="store_true",
                   help="print a browser link with the token (the map for a sender, the grid "
                        "for a viewer or host) instead of the bare token")
    p.add_argument("--hub-url", default=None,
                   help="the hub's address for links (default: the address and port "
                        "emolink hub takes from the same configuration)")
    p.add_argument("--lang", default=None, metavar="LANG",
                   help="the links' language (ja, ar, en, ...): their pages open in it, and a "
                        "roster's cards are written in it (default: the browser's own; the "
                        "cards: the locale)")
    p.add_argument("--out", default=None,
                   help="with --roster: the files' path without suffix (default: the roster's)")


def default_hub_url(config_path: str | None = None) -> str:
    """``http://HOST:PORT`` of the hub this machine's configuration describes."""
    from ..hub.config import HubConfig
    from ..hub.options import ConfigError, resolve
    from ..web.links import hub_base

    try:
        values = resolve(HubConfig, {}, os.environ, config_path).values
    except ConfigError as exc:
        raise EmolinkError(f"cannot read the hub's configuration: {exc}") from None
    return hub_base(str(values["host"]), int(values["port"]), bool(values.get("certfile")))


def read_roster(path: str) -> list[str]:
    """Names, one a line (blank lines and # comments skipped); each within the HELLO rules,
    none twice. A roster with any bad line makes nothing: the error lists every bad line at
    once, with its line number (and its bytes when too long), so one run shows all there is to
    fix; a partial set of cards would leave a student without one and nobody would notice."""
    from ..errors import ProtocolError
    from ..protocol import MAX_NAME_BYTES, check_name, name_key

    try:
        lines = Path(path).read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise EmolinkError(f"--roster {path}: {exc}") from None
    names: list[str] = []
    problems: list[str] = []
    first: dict[str, int] = {}          # name_key -> the line that gave it first
    for number, line in enumerate(lines, 1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        shown = repr(text if len(text) <= 20 else text[:19] + "…")
        size = len(unicodedata.normalize("NFC", text).encode("utf-8", "surrogatepass"))
        try:
            name = check_name(text)
        except ProtocolError as exc:
            why = f"{size} bytes (at most {MAX_NAME_BYTES})" if size > MAX_NAME_BYTES \
                else str(exc)
            problems.append(f"line {number} {shown}: {why}")
            continue
        key = name_key(name)         # "Aiko" and "aiko" are one name (the hub's)
        if key in first:
            problems.append(f"line {number} {shown}: the name of line {first[key]} again")
            continue
        first[key] = number
        names.append(name)
    if problems:
        raise EmolinkError(f"--roster {path}: {len(problems)} line(s) to fix, nothing written: "
                           + "; ".join(problems))
    if not names or len(names) > MAX_ROSTER:
        raise EmolinkError(f"--roster {path}: give 1 to {MAX_ROSTER} names, one a line")
    return names


def qr_svg(link: str) -> str | None:
    """The link as an inline SVG QR code (segno, the ``roster`` extra) that scales to its box
    (a viewBox, no fixed size); None without segno."""
    try:
        import segno
    except ImportError:
        return None
    qr = segno.make(link, error="m")
    return str(qr.svg_inline(scale=1, omitsize=True, dark="#000", light="#fff"))


# Cards to cut out: 3 a row and 4 rows on an A4 page (12 a page, 10 mm margins), each with the
# room, the name, its QR code (the space left) and its link; on screen the same grid.
ROSTER_CSS = """
@page { size: A4; margin: 10mm }
* { box-sizing: border-box }
body { font: 14px sans-serif; margin: 0 auto; max-width: 190mm; color: #000; background: #fff }
h1 { font-size: 18px; margin: 8px 0 }
.cards { display: grid; grid-template-columns: repeat(3, 1fr); grid-auto-rows: 66mm;
         gap: 4mm }
.card { display: flex; flex-direction: column; align-items: center; min-width: 0;
        overflow: hidden; padding: 3mm; border: 1px dashed #777; break-inside: avoid }
.card .room { font-size: 8pt; color: #444; align-self: stretch; margin: 0 }
.card h2 { font-size: 13pt; line-height: 1.15; margin: 1mm 0; text-align: center;
           overflow-wrap: anywhere }
.card svg { flex: 1 1 0; min-height: 0; width: 100%; margin: 1mm 0 }
.card .link { font-size: 5.5pt; line-height: 1.2; margin: 0; overflow-wrap: anywhere;
              align-self: stretch }
.card .link a { color: #000; text-decoration: none }
@media print { h1 { display: none } }
"""


def write_roster(names: list[str], links: list[str], room: str, out: Path,
                 lang: str | None = None) -> list[str]:
    """``out``.csv (name, link) and ``out``.html (a card per student, with a QR code when
    segno is installed, in ``lang``); returns what was written, and a line if the QR codes
    are left out."""
    from ..i18n import isolate, translator

    t = translator(lang)
    csv_path, html_path = out.with_suffix(".csv"), out.with_suffix(".html")
    with open(csv_path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["name", "link"])
        w.writerows(zip(names, links, strict=True))
    cards, missing = [], False
    esc_room = f"<bdi>{html.escape(room)}</bdi>"
    for n, link in zip(names, links, strict=True):
        svg = qr_svg(link)
        missing = missing or svg is None
        cards.append(f"<div class=card><p class=room>{t('roster.card', room=esc_room)}</p>"
                     f"<h2 dir=auto>{html.escape(n)}</h2>{svg or ''}"
                     f"<p class=link><a href='{html.escape(link)}'>{html.escape(link)}</a>"
                     "</p></div>")
    html_path.write_text(
        f"<!doctype html><html lang={t.lang} dir={t.dir}><meta charset=utf-8>"
        f"<title>emolink: {html.escape(isolate(room))}</title><style>{ROSTER_CSS}</style>"
        f"<h1>{t('roster.title', room=esc_room)}</h1>"
        "<div class=cards>" + "".join(cards) + "</div>", encoding="utf-8")
    wrote = [str(csv_path), str(html_path)]
    if missing:
        wrote.append("(no QR codes: pip install 'emolink[roster]' adds them)")
    return wrote


def token_ttl(args: argparse.Namespace, role: str) -> float:
    """``--ttl``, else the class's length and its slack (more for the teacher's roles), else
    the default."""
    if args.ttl is not None:
        return float(args.ttl)
    length = class_length(args)
    if length is None:
        return float(DEFAULT_TTL_S)
    return length + (CLASS_SLACK_S if role in ("sender", "class") else TEACHER_SLACK_S)


def run_token(args: argparse.Namespace) -> int:
    from ..web.links import class_url, join_url

    secret = args.secret or os.environ.get(SECRET_ENV)
    if not secret:
        print(f"emolink token: error: give --secret or set {SECRET_ENV}", file=sys.stderr)
        return 2
    if args.role and args.name is None:
        raise EmolinkError("--role goes with --name")
    from ..i18n import choose

    try:
        lang = choose(args.lang) if args.lang else None
    except ValueError as exc:
        raise EmolinkError(f"--lang: {exc}") from None
    try:
        hub_url = args.hub_url or (default_hub_url() if args.link or args.roster else "")
        if args.class_seats:
            token = mint_class_token(secret, args.room, args.class_seats,
                                     token_ttl(args, "class"))
            print(class_url(hub_url, args.room, token, lang) if args.link else token)
        elif args.roster:
            names = read_roster(args.roster)
            ttl = token_ttl(args, "sender")
            links = [join_url(hub_url, args.room, n, "sender",
                              mint_token(secret, args.room, n, "sender", ttl), lang)
                     for n in names]
            out = Path(args.out) if args.out else Path(args.roster).with_suffix("")
            print(f"{len(names)} links: wrote " + ", ".join(write_roster(names, links,
                                                                            args.room, out, lang)))
        else:
            role = args.role or "sender"
            token = mint_token(secret, args.room, args.name, role, token_ttl(args, role))
            print(join_url(hub_url, args.room, args.name, role, token, lang) if args.link
                  else token)
    except (AuthError, ValueError) as exc:
        raise EmolinkError(str(exc)) from None
    return 0


def given_or_minted(given: str | None, room: str, name: str, role: str, ttl: float
                    ) -> str | None:
    """``given`` (a ``--token``), else a token for ``name`` as ``role`` in ``room`` minted with
    the hub's secret from the environment, else None (an open hub: no token needed)."""
    if given:
        return str(given)
    secret = os.environ.get(SECRET_ENV)
    if not secret:
        return None
    try:
        return mint_token(secret, room, name, role, ttl)
    except AuthError as exc:
        raise EmolinkError(f"cannot mint the {name}'s token: {exc}") from None
