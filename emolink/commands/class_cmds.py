"""``emolink class end``: a host ends a class (protocol.md, NOTICE)."""

from __future__ import annotations

import argparse
from ssl import SSLContext

from ..errors import EmolinkError
from ..hub.auth import SECRET_ENV
from .args import SubParsers, add_command
from .wire_cmds import ROOM_HELP, add_client_options, client_ssl

HOST_TTL_S = 300.0              # the command's own host token: long enough for one message
ANSWER_TIMEOUT_S = 10.0         # for the WELCOME, then for the hub's NOTICE "end"


def register(sub: SubParsers) -> None:
    p = add_command(sub, "class", "end a class: every student sees that it has ended",
                    run_class)
    p.add_argument("action", choices=["end"], help="end: every connection of the room is "
                   "told \"the class has ended\" and closed; a recording stops and finishes "
                   "its file; the room takes no one for a minute")
    p.add_argument("--url", default=None,
                   help="the hub's address (default: the one emolink record uses)")
    p.add_argument("--room", required=True, help=ROOM_HELP)
    add_client_options(p)
    p.epilog = (f"On a private hub, set {SECRET_ENV} (the hub's secret) and it mints its own "
                "host token; or give --token (one with the host role).")


def host_token(args: argparse.Namespace) -> str | None:
    """``--token``, else a host token minted with ``EMOLINK_SECRET``, else None (open hub)."""
    from .token_cmds import given_or_minted

    return given_or_minted(args.token, args.room, "teacher", "host", HOST_TTL_S)


async def end_class(url: str, room: str, token: str | None,
                    ssl: SSLContext | None = None) -> None:
    """Join ``room`` as a host viewer, send NOTICE "end", and wait for the hub's own."""
    import asyncio

    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    from ..protocol import (
        MAX_HUB_MESSAGE_BYTES,
        ROLE_VIEW,
        ErrorMsg,
        Hello,
        HubNotice,
        Notice,
        Welcome,
        parse_hub,
    )

    async with connect(url, compression=None, max_size=MAX_HUB_MESSAGE_BYTES,
                       ssl=ssl) as ws:
        await ws.send(Hello(room, "teacher", ROLE_VIEW, None, token).serialize())
        try:
            async with asyncio.timeout(ANSWER_TIMEOUT_S):
                async for data in ws:
                    msg = parse_hub(data) if isinstance(data, bytes) else None
                    if isinstance(msg, Welcome):
                        await ws.send(Notice("end").serialize())
                    elif isinstance(msg, ErrorMsg):
                        raise EmolinkError(f"the hub refused: {msg.text}")
                    elif isinstance(msg, HubNotice) and msg.kind == "end":
                        return
        except ConnectionClosed:
            pass
        except TimeoutError:
            raise EmolinkError("the hub did not answer in time") from None
        raise EmolinkError(f"the hub closed the connection ({ws.close_code} "
                           f"{ws.close_reason or ''})".strip())


def run_class(args: argparse.Namespace) -> int:
    from ..aio import run
    from .record_cmds import record_url

    url = record_url(args)

    async def main() -> int:
        await end_class(url, args.room, host_token(args), client_ssl(args))
        print(f"the class in room {args.room} has ended")
        return 0

    return run(main())
