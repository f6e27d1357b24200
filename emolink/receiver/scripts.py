"""Names in any script for pyglet, which draws each character by itself, left to right, in the
one font a label names (a font without the glyph draws a box).

So, as a browser does for a line of text: Arabic letters take their joined forms (initial,
medial, final or isolated, and the lam-alef ligatures: the presentation forms Unicode keeps for
this, read from ``unicodedata``'s decompositions), the characters are put in display order
(the bidirectional algorithm's rules for one line without embeddings: a paragraph direction from
the first strong character, neutrals between two runs of one direction take it, digits stay
left to right, runs reversed from the highest level down, brackets mirrored), and the line is
cut into runs by script, each drawn in a font that has that script (``SCRIPT_FONTS``: Noto Sans
Arabic for Arabic, ...; the CJK font, which has Latin too, for the rest). Pure but for
``font_for``, which asks pyglet which fonts are installed.
"""

from __future__ import annotations

import functools
import unicodedata

RTL = ("R", "AL")
TRANSPARENT = ("Mn", "Me", "Cf")       # marks sit on the letter before; they join nothing
TATWEEL = "\u0640"
LAM = "\u0644"
MIRROR = str.maketrans("()[]{}<>«»", ")(][}{><»«")
# A script's fonts, tried in order; the first installed draws its runs.
SCRIPT_FONTS: dict[str, tuple[str, ...]] = {
    "arabic": ("Noto Sans Arabic", "Noto Naskh Arabic", "DejaVu Sans", "Tahoma"),
    "hebrew": ("Noto Sans Hebrew", "DejaVu Sans", "Arial"),
    "devanagari": ("Noto Sans Devanagari", "Mangal"),
    "bengali": ("Noto Sans Bengali",),
    "tamil": ("Noto Sans Tamil",),
    "thai": ("Noto Sans Thai", "Tahoma"),
    "georgian": ("Noto Sans Georgian", "DejaVu Sans"),
    "armenian": ("Noto Sans Armenian", "DejaVu Sans"),
    "ethiopic": ("Noto Sans Ethiopic",),
    "khmer": ("Noto Sans Khmer",),
}
_RANGES = (   # (first, last, script): the blocks a name may use that CJK fonts lack
    (0x0590, 0x05FF, "hebrew"), (0xFB1D, 0xFB4F, "hebrew"),
    (0x0600, 0x06FF, "arabic"), (0x0750, 0x077F, "arabic"), (0x08A0, 0x08FF, "arabic"),
    (0xFB50, 0xFDFF, "arabic"), (0xFE70, 0xFEFF, "arabic"),
    (0x0900, 0x097F, "devanagari"), (0x0980, 0x09FF, "bengali"), (0x0B80, 0x0BFF, "tamil"),
    (0x0E00, 0x0E7F, "thai"), (0x10A0, 0x10FF, "georgian"), (0x0530, 0x058F, "armenian"),
    (0x1200, 0x139F, "ethiopic"), (0x1780, 0x17FF, "khmer"),
)


def script_of(c: str) -> str | None:
    """The script of ``c`` when it is one ``SCRIPT_FONTS`` names, else None (the UI font's)."""
    cp = ord(c)
    for first, last, script in _RANGES:
        if first <= cp <= last:
            return script
    return None


@functools.cache
def _forms() -> tuple[dict[str, dict[str, str]], dict[tuple[str, str], dict[str, str]]]:
    """{letter: {form: presentation character}} and {(lam, alef): {form: ligature}}, from the
    decompositions of Arabic Presentation Forms-A and -B ("<final> 0627")."""
    letters: dict[str, dict[str, str]] = {}
    ligatures: dict[tuple[str, str], dict[str, str]] = {}
    for cp in (*range(0xFB50, 0xFE00), *range(0xFE70, 0xFF00)):
        parts = unicodedata.decomposition(chr(cp)).split()
        if not parts or parts[0] not in ("<isolated>", "<final>", "<initial>", "<medial>"):
            continue
        form, bases = parts[0][1:-1], [chr(int(p, 16)) for p in parts[1:]]
        if len(bases) == 1:
            letters.setdefault(bases[0], {}).setdefault(form, chr(cp))
        elif len(bases) == 2 and bases[0] == LAM:
            ligatures.setdefault((bases[0], bases[1]), {}).setdefault(form, chr(cp))
    return letters, ligatures


def _joins_next(c: str) -> bool:
    """Whether ``c`` connects to the letter after it (a dual-joining letter, or tatweel)."""
    f = _forms()[0].get(c, {})
    return c == TATWEEL or "initial" in f or "medial" in f


def _joins_prev(c: str) -> bool:
    return c == TATWEEL or "final" in _forms()[0].get(c, {})


def shape_arabic(text: str) -> str:
    """``text`` with each Arabic letter in its joined form and lam-alef as one ligature (in
    logical order; ``visual`` puts it in display order)."""
    letters, ligatures = _forms()
    if not any(c in letters for c in text):
        return text
    chars = list(text)
    n = len(chars)

    def neighbour(i: int, step: int) -> str | None:
        j = i + step
        while 0 <= j < n and unicodedata.category(chars[j]) in TRANSPARENT:
            j += step
        return chars[j] if 0 <= j < n else None
    out: list[str] = []
    i = 0
    while i < n:
        c = chars[i]
        forms = letters.get(c)
        if forms is None:
            out.append(c)
            i += 1
            continue
        prev, nxt = neighbour(i, -1), neighbour(i, 1)
        joined_before = prev is not None and _joins_next(prev) and _joins_prev(c)
        lig = ligatures.get((c, nxt)) if nxt is not None else None
        if lig is not None and nxt is not None:
            key = "final" if joined_before and "final" in lig else "isolated"
            if key in lig:
                j = chars.index(nxt, i + 1)
                out.extend(chars[i + 1:j])            # marks on the lam stay with it
                out.append(lig[key])
                i = j + 1
                continue
        joined_after = nxt is not None and _joins_next(c) and _joins_prev(nxt)
        form = ("medial" if joined_before and joined_after else "final" if joined_before
                else "initial" if joined_after else "isolated")
        out.append(forms.get(form, forms.get("isolated", c)))
        i += 1
    return "".join(out)


def _levels(text: str) -> list[int]:
    """Each character's embedding level on one line (UBA W7, N1-N2, I1-I2 for a line without
    explicit embeddings, the cases names have): 0 left to right, odd right to left."""
    kinds = [unicodedata.bidirectional(c) for c in text]
    base = 1 if next((k for k in kinds if k in RTL or k == "L"), "L") in RTL else 0
    cls: list[str] = []
    last_strong = "R" if base else "L"
    for k in kinds:
        if k in RTL or k == "L":
            last_strong = "R" if k in RTL else "L"
            cls.append(last_strong)
        elif k in ("EN", "AN"):
            cls.append("L" if last_strong == "L" and k == "EN" else "EN")   # W7
        else:
            cls.append("N")
    n = len(text)
    i = 0
    while i < n:                   # N1, N2: neutrals between two of one direction take it
        if cls[i] != "N":
            i += 1
            continue
        j = i
        while j < n and cls[j] == "N":
            j += 1
        before = cls[i - 1] if i else ("R" if base else "L")
        after = cls[j] if j < n else ("R" if base else "L")
        before, after = ("R" if x == "EN" else x for x in (before, after))
        side = before if before == after else ("R" if base else "L")
        cls[i:j] = [side] * (j - i)
        i = j
    # I1, I2: from the paragraph's level, R goes up to odd, numbers and L to the next even.
    if base == 0:
        return [{"L": 0, "R": 1, "EN": 2}[c] for c in cls]
    return [{"L": 2, "R": 1, "EN": 2}[c] for c in cls]


ISOLATES = {"\u2066", "\u2067", "\u2068"}     # LRI, RLI, FSI (each closed by a PDI)
PDI = "\u2069"
CONTROLS = ISOLATES | {PDI}                      # not drawn: pyglet would draw a box


def _isolated_levels(text: str) -> list[int]:
    """``_levels`` with isolates (UBA X5a-X6a, BD13): a name between FSI (or LRI, RLI) and PDI
    counts as one neutral in the sentence around it, and is laid out by its own first strong
    character one level up, so an Arabic name keeps its order in an English sentence and the
    sentence keeps its order around it (a window's "recorded by NAME")."""
    spans: list[tuple[int, int]] = []
    depth, start = 0, 0
    for i, c in enumerate(text):
        if c in ISOLATES:
            depth += 1
            start = i if depth == 1 else start
        elif c == PDI and depth:
            depth -= 1
            if not depth:
                spans.append((start, i))
    if depth:
        spans.append((start, len(text) - 1))    # an unclosed isolate runs to the end
    if not spans:
        return _levels(text)
    outer, at = [], 0
    for s, e in spans:
        outer.append(text[at:s] + "\ufffc")    # one neutral for the whole isolate
        at = e + 1
    levels_out = _levels("".join(outer) + text[at:])
    levels: list[int] = []
    k, at = 0, 0
    for s, e in spans:
        levels += levels_out[k:k + s - at]
        k += s - at
        lv = levels_out[k]
        k += 1
        inner = text[s + 1:e + 1] if text[e] != PDI else text[s + 1:e]
        inner_levels = _isolated_levels(inner)
        rtl = text[s] == "\u2067" or (text[s] == "\u2068" and next(
            (unicodedata.bidirectional(c) for c in inner
             if unicodedata.bidirectional(c) in (*RTL, "L")), "L") in RTL)
        base = (lv + 1 if lv % 2 == 0 else lv + 2) if rtl else (lv + 2 if lv % 2 == 0 else lv + 1)
        floor = 1 if rtl else 0
        levels += [lv] + [base + x - floor for x in inner_levels]
        levels += [lv] if text[e] == PDI else []
        at = e + 1
    return levels + levels_out[k:]


def visual(text: str) -> str:
    """``text`` shaped and in display order, left to right, brackets mirrored in RTL runs;
    isolates (FSI..PDI around a name) laid out as such, and not drawn."""
    shaped = shape_arabic(text)
    if not any(unicodedata.bidirectional(c) in RTL for c in shaped):
        return "".join(c for c in shaped if c not in CONTROLS)
    levels = _isolated_levels(shaped)
    chars = [c.translate(MIRROR) if lv % 2 else c for c, lv in zip(shaped, levels, strict=True)]
    order = list(range(len(chars)))
    top = max(levels)
    lowest_odd = min((lv for lv in levels if lv % 2), default=top + 1)
    for level in range(top, lowest_odd - 1, -1):   # L2: reverse runs at or above each level
        i = 0
        while i < len(order):
            if levels[order[i]] >= level:
                j = i
                while j < len(order) and levels[order[j]] >= level:
                    j += 1
                order[i:j] = order[i:j][::-1]
                i = j
            else:
                i += 1
    return "".join(chars[k] for k in order if chars[k] not in CONTROLS)


def runs(text: str) -> list[tuple[str, str | None]]:
    """``visual(text)`` cut into (piece, script) runs; spaces and marks stay in their run."""
    out: list[tuple[str, str | None]] = []
    for c in visual(text):
        s = script_of(c)
        if out and (s == out[-1][1] or c.isspace() or unicodedata.category(c) in TRANSPARENT):
            out[-1] = (out[-1][0] + c, out[-1][1])
        else:
            out.append((c, s))
    return out


@functools.cache
def font_for(script: str | None, default: str | None) -> str | None:
    """The installed font for a script's runs (``default``, the UI font, for None or when none
    of the script's fonts is installed)."""
    if script is None:
        return default
    import pyglet

    return next((f for f in SCRIPT_FONTS.get(script, ()) if pyglet.font.have_font(f)),
                default)
