"""What the hub tells a class's clients (protocol.md, NOTICE hub -> client), kept for a window:
who records the room ("recorded" / "unrecorded"), this connection's link expiring soon
("expiring"), a host's one-line notice ("notice"), and, to hosts, who is removed ("removed" /
"readmitted"). Pure: no I/O, no GUI; the Sender and the Receiver feed it from their network
thread (single attribute stores), a window reads it.

``notice_lines`` says it in the window's language, as the pages do (their words are
``emolink/web/static/classnotices.js``'s, from the same catalogs): "This class is recorded by
NAME.", "Your link expires in N minutes: ask your teacher for a new link before then.", and for
a client a host removed (close 1008 "removed by the host", or a barred HELLO's ERROR AUTH in
those words) the one plain sentence of ``refusal.removed``.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from ..protocol import CLASS_ENDED, REMOVED, HubNotice

if TYPE_CHECKING:
    from ..i18n import Translator

MAX_REMOVED_SHOWN = 100         # the hub keeps at most 100 bars a room (MAX_BARS)
_MINUTES = re.compile(r"(\d+) minutes?\b")


class ClassBoard:
    """The notices a connection holds now. ``take(msg)`` a hub message (whether it was a
    notice); ``welcomed()`` on each WELCOME: the hub says it all again on a new connection."""

    def __init__(self) -> None:
        self.recorded_by: str | None = None   # the recorder's name while the room is recorded
        self.expiring: str | None = None      # the hub's words while this link expires soon
        self.notice: str | None = None        # the latest host notice
        self.removed: tuple[str, ...] = ()    # to a host: the names removed from the class
        self.notices = 0                      # NOTICEs taken

    def welcomed(self) -> None:
        self.recorded_by = self.expiring = None
        self.removed = ()

    def take(self, msg: object) -> bool:
        if not isinstance(msg, HubNotice):
            return False
        self.notices += 1
        kind, text = msg.kind, msg.text
        if kind == "recorded":
            self.recorded_by = text
        elif kind == "unrecorded":
            self.recorded_by = None
        elif kind == "expiring":
            self.expiring = text
        elif kind == "notice":
            self.notice = text
        elif kind == "removed" and text not in self.removed:
            self.removed = (*self.removed, text)[-MAX_REMOVED_SHOWN:]
        elif kind == "readmitted":
            self.removed = tuple(n for n in self.removed if n != text)
        return True


def is_removed(state: str, reason: str | None) -> bool:
    """Whether a client ``state`` ("closed", "refused") for ``reason`` was removed by a host."""
    return state in ("closed", "refused") and REMOVED in (reason or "")


def expiring_words(t: Translator, text: str) -> str:
    """The hub's "your link expires in N minutes" in ``t``'s language, with the advice."""
    m = _MINUTES.search(text)
    if m is None:                       # words this client does not know: the hub's own
        return f"{text[:1].upper()}{text[1:]}."
    return t.n("notice.expiring", int(m.group(1)))


def notice_lines(board: ClassBoard, state: str, reason: str | None, t: Translator
                 ) -> list[str]:
    """The lines a window shows, most important first: removed, or the class ended (then
    nothing else: the link is over); the link expiring, who records, the host's notice, and to
    a host who is removed. Names are direction-isolated (FSI..PDI)."""
    from ..i18n import isolate

    if is_removed(state, reason):
        return [t("refusal.removed")]
    if state == "closed" and reason == CLASS_ENDED:     # a host ended the class: that alone
        return [t("refusal.ended")]
    lines = []
    ended = state in ("closed", "refused", "failed")
    if board.expiring and not ended:
        lines.append(expiring_words(t, board.expiring))
    if board.recorded_by is not None and not ended:
        lines.append(t("notice.recorded", name=isolate(board.recorded_by)))
    if board.notice:
        lines.append(t("map.from_teacher", text=isolate(board.notice)))
    if board.removed and not ended:
        lines.append(f"{t('control.removed')} {t.list(isolate(n) for n in board.removed)}")
    return lines
