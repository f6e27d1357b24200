"""Text in the windows: a font that has the room's scripts, names cut to their cell, a status
line that fits.

Names in a room are often Japanese, Chinese or Korean; pyglet's default font draws those as
boxes. ``ui_font()`` picks the first installed font of ``CJK_FONTS`` (on Debian and Ubuntu:
``fonts-noto-cjk`` gives "Noto Sans CJK JP"), which also covers Latin, Greek and Cyrillic; with
none installed it falls back to pyglet's default font. Names in other scripts (Arabic, Hebrew,
Devanagari, Thai, ...) go in a ``script_label``: each run of the name in a font that has its
script, Arabic joined and right to left in display order (``scripts.py``), as browsers draw it.
"""

from __future__ import annotations

import functools
import re
from typing import Any

# Tried in order; the first installed is used for every label. Noto Sans CJK (Linux, any OS with
# it installed), then the system CJK fonts of macOS and Windows, then common Linux fallbacks.
CJK_FONTS = ("Noto Sans CJK JP", "Noto Sans CJK SC", "Source Han Sans JP", "Source Han Sans",
             "Hiragino Sans", "Hiragino Kaku Gothic ProN", "Yu Gothic UI", "Meiryo",
             "Microsoft YaHei", "WenQuanYi Micro Hei", "Droid Sans Fallback")
ELLIPSIS = "\u2026"
STATUS_SEPARATOR = "  |  "


@functools.cache
def ui_font() -> str | None:
    """The font family for names and status lines: the first installed CJK-capable font."""
    import pyglet

    return next((name for name in CJK_FONTS if pyglet.font.have_font(name)), None)


def script_label(font: str | None, font_size: float, color: tuple[int, int, int, int],
                 **kw: Any) -> Any:
    """A label for text in any script (a pyglet ``DocumentLabel`` over a formatted document):
    set its text with ``set_text`` (or ``fit_text``), which picks a font per run."""
    import pyglet

    label: Any = pyglet.text.DocumentLabel(pyglet.text.document.FormattedDocument(""), **kw)
    label.emolink_style = (font, font_size, color)
    return label


def set_text(label: Any, text: str) -> None:
    """``label``'s text: a plain label's as it is; a ``script_label``'s shaped, in display
    order, each script's run in a font that has it (one document, laid out once)."""
    style = getattr(label, "emolink_style", None)
    if style is None:
        label.text = text
        return
    import pyglet

    from .scripts import font_for, runs

    font, size, color = style
    pieces = runs(text)
    shown = "".join(piece for piece, _ in pieces)
    doc = pyglet.text.document.FormattedDocument(shown)
    if shown:
        doc.set_style(0, len(shown), {"font_name": font, "font_size": size, "color": color})
        pos = 0
        for piece, script in pieces:
            f = font_for(script, font)
            if f != font:
                doc.set_style(pos, pos + len(piece), {"font_name": f})
            pos += len(piece)
    label.emolink_text = text
    label.document = doc


def text_of(label: Any) -> str:
    """What was set on ``label`` (a ``script_label`` shows it in display order)."""
    return str(getattr(label, "emolink_text", label.text))


def fit_text(label: Any, text: str, max_width: float) -> str:
    """Set ``label``'s text to ``text``, cut with an ellipsis to at most ``max_width`` pixels;
    return what was set. Binary search on the length: a few layouts per name, once per re-flow."""
    set_text(label, text)
    if label.content_width <= max_width or not text:
        return text
    lo, hi = 0, len(text)            # the longest prefix that fits, with its ellipsis
    while lo < hi:
        mid = (lo + hi + 1) // 2
        set_text(label, text[:mid].rstrip() + ELLIPSIS)
        if label.content_width <= max_width:
            lo = mid
        else:
            hi = mid - 1
    cut = text[:lo].rstrip() + ELLIPSIS
    set_text(label, cut)
    return cut


def fit_status(label: Any, text: str, max_width: float) -> str:
    """A status line of ``"a  |  b  |  c"`` parts that fits ``max_width``: drop whole parts
    from the end (the least important), then cut the first with an ellipsis if it alone is
    too wide. A narrow window shows less, never a line cut off at its edge."""
    parts = text.split(STATUS_SEPARATOR)
    while len(parts) > 1:
        set_text(label, STATUS_SEPARATOR.join(parts))
        if label.content_width <= max_width:
            return text if len(parts) == len(text.split(STATUS_SEPARATOR)) else text_of(label)
        parts.pop()
    return fit_text(label, parts[0], max_width)


def connection_words(client: Any) -> str:
    """A client that is not (or not well) joined, in words: refused or failed for good, stalled,
    or retrying, and why."""
    from ..reconnect import ClientState

    reason = client.reason
    if client.state is ClientState.REFUSED:
        return f"refused: {reason or 'by the hub'}"
    if client.state is ClientState.FAILED:
        return f"failed: {reason or 'unexpected error'}"
    if client.state is ClientState.STALLED:
        return "link stalled"
    if reason:
        return f"reconnecting ({reason})"
    return "connecting..."


NO_LINE_START = set("、。，．,.」』）)！？!?:：；;ー・")    # kept with what comes before


def _units(text: str) -> list[str]:
    """Where a line may break: after a space, and between two characters of a script written
    without spaces (CJK), never before closing punctuation."""
    out: list[str] = []
    for m in re.finditer(r"\S+\s*", text):
        word = m.group()
        pieces = list(word) if any(_SPACELESS.match(c) for c in word) else [word]
        for p in pieces:
            if out and (p[0] in NO_LINE_START or p.isspace()):
                out[-1] += p
            else:
                out.append(p)
    return out


_SPACELESS = re.compile("[\u3000-\u30ff\u3400-\u9fff\uf900-\ufaff\uff00-\uffef]")


def wrap(label: Any, text: str, max_width: float) -> list[str]:
    """``text`` cut into lines of at most ``max_width`` pixels (at spaces; in Japanese or
    Chinese between characters), measured with ``label`` (a ``script_label``: each line is
    laid out in display order by itself, so a right-to-left sentence wraps in reading order);
    a word alone wider than that is cut with an ellipsis."""
    lines, line = [], ""
    for unit in _units(text):
        set_text(label, (line + unit).rstrip())
        if label.content_width <= max_width or not line:
            line += unit
        else:
            lines.append(line.rstrip())
            line = unit
    if line.strip():
        lines.append(line.rstrip())
    return [fit_text(label, ln, max_width) for ln in lines]


class LineBox:
    """Sentences shown one under another from a top-left corner, each wrapped to ``width``: the
    class's lines of a window (recorded, the link expiring, removed). ``show(lines)`` re-lays
    only when they changed and says whether it did; ``text`` is what it shows ("\\n"-joined);
    ``height`` the pixels it takes; ``rtl``: lines flush right (a right-to-left language)."""

    def __init__(self, font: str | None, size: float, color: tuple[int, int, int, int],
                 batch: Any, x: float, top: float, width: float, line_px: float,
                 rtl: bool = False) -> None:
        self.style, self.batch, self.rtl = (font, size, color), batch, rtl
        self.x, self.top, self.width, self.line_px = x, top, width, line_px
        self.labels: list[Any] = []
        self.text = ""
        self.rows = 0
        self._shown: list[str] = []
        self._key: tuple[Any, ...] = ()

    @property
    def height(self) -> float:
        return self.rows * self.line_px

    def show(self, lines: list[str], x: float | None = None, top: float | None = None,
             width: float | None = None) -> bool:
        self.x = self.x if x is None else x
        self.top = self.top if top is None else top
        self.width = self.width if width is None else width
        key = (tuple(lines), self.x, self.top, self.width)
        if key == self._key:
            return False
        self._key = key
        self.text = "\n".join(lines)
        for label in self.labels:
            label.delete()
        self.labels = []
        font, size, color = self.style
        for sentence in lines:
            scratch = script_label(font, size, color, x=0, y=0)
            for row in wrap(scratch, sentence, self.width):
                label = script_label(font, size, color,
                                     x=self.x + self.width if self.rtl else self.x,
                                     y=self.top - len(self.labels) * self.line_px,
                                     anchor_x="right" if self.rtl else "left",
                                     anchor_y="top", batch=self.batch)
                set_text(label, row)
                self.labels.append(label)
            scratch.delete()
        self.rows = len(self.labels)
        return True
