"""A participant's name (protocol.md, HELLO): what a name may hold, and when two are the same.

Pure: no I/O. ``check_name`` is the one rule for every name the hub admits or relays (a HELLO's,
a token's, a FRAME's joins): the name in NFC, or ``ProtocolError`` (BAD_FIELD) with a fixed text
a client can show. ``name_key`` says when two admitted names are the same name to a reader
("that name is taken" on a class link).

A name that lies is one a reader sees as something it is not: direction controls that reorder
what follows (RLO turns "gpj.exe" around), characters that draw nothing (a name of U+200B only,
"Ai\\u200bko" beside "Aiko"), or two encodings of one text (NFD and NFC "José"). So:

* the name is NFC-normalised (the hub relays the NFC form, and measures the 64 bytes on it);
* Bidi_Control, Default_Ignorable_Code_Point and other format (Cf) characters are refused, and
  so are the line and paragraph separators, except where an ignorable does visible work
  (``_allowed`` says where: a ZWJ inside an emoji sequence, a variation selector that picks an
  emoji's presentation, the tags of the three subdivision flags, a ZWJ or ZWNJ after a virama
  or a ZWNJ between two Arabic letters);
* a name of spaces and blanks only (U+2800 BRAILLE PATTERN BLANK draws nothing either) is empty.

The tables below are the Unicode Character Database's, written out (``unicodedata`` has no
Default_Ignorable_Code_Point or Extended_Pictographic); ``emolink/web/static/names.js`` holds the
same ranges, and tests/test_names.py checks that the two agree, and that both agree with Node's
``\\p{...}`` property escapes where Node's Unicode version is the tables'.
"""

from __future__ import annotations

import bisect
import functools
import re
import unicodedata
from collections.abc import Callable
from typing import Any

from ..errors import ProtocolError
from .constants import MAX_NAME_BYTES, ErrorCode
from .fields import check_text

UNICODE_VERSION = "17.0.0"      # of BIDI_CONTROL, DEFAULT_IGNORABLE and EXTENDED_PICTOGRAPHIC

# The texts a refused name gets (fixed: no code point a peer chose goes into a reason).
NAME_INVISIBLE = "a name may not contain invisible or direction-changing characters"
NAME_EMPTY = "type your name"

Ranges = tuple[tuple[int, int], ...]

# PropList.txt, Bidi_Control: the explicit directional marks, embeddings, overrides and isolates.
BIDI_CONTROL: Ranges = (
    (0x061C, 0x061C),   # ARABIC LETTER MARK
    (0x200E, 0x200F),   # LEFT-TO-RIGHT MARK, RIGHT-TO-LEFT MARK
    (0x202A, 0x202E),   # LRE, RLE, PDF, LRO, RLO
    (0x2066, 0x2069),   # LRI, RLI, FSI, PDI
)

# DerivedCoreProperties.txt, Default_Ignorable_Code_Point: 4174 code points (the same set since
# U+180F was assigned in Unicode 14.0).
DEFAULT_IGNORABLE: Ranges = (
    (0x00AD, 0x00AD),   # SOFT HYPHEN
    (0x034F, 0x034F),   # COMBINING GRAPHEME JOINER
    (0x061C, 0x061C),   # ARABIC LETTER MARK
    (0x115F, 0x1160),   # HANGUL CHOSEONG FILLER, HANGUL JUNGSEONG FILLER
    (0x17B4, 0x17B5),   # KHMER VOWEL INHERENT AQ, AA
    (0x180B, 0x180F),   # MONGOLIAN FREE VARIATION SELECTORS ONE..FOUR, VOWEL SEPARATOR
    (0x200B, 0x200F),   # ZERO WIDTH SPACE, ZWNJ, ZWJ, LRM, RLM
    (0x202A, 0x202E),   # LRE..RLO
    (0x2060, 0x206F),   # WORD JOINER, invisible operators, <reserved-2065>, isolates, deprecated
    (0x3164, 0x3164),   # HANGUL FILLER
    (0xFE00, 0xFE0F),   # VARIATION SELECTOR-1..16
    (0xFEFF, 0xFEFF),   # ZERO WIDTH NO-BREAK SPACE (BOM)
    (0xFFA0, 0xFFA0),   # HALFWIDTH HANGUL FILLER
    (0xFFF0, 0xFFF8),   # <reserved>
    (0x1BCA0, 0x1BCA3),     # SHORTHAND FORMAT LETTER OVERLAP..UP STEP
    (0x1D173, 0x1D17A),     # MUSICAL SYMBOL BEGIN BEAM..END PHRASE
    (0xE0000, 0xE0FFF),     # tags, VARIATION SELECTOR-17..256, <reserved>
)

# emoji-data.txt, Extended_Pictographic: what a ZWJ may join and a variation selector follow.
EXTENDED_PICTOGRAPHIC: Ranges = (
    (0x00A9, 0x00A9), (0x00AE, 0x00AE), (0x203C, 0x203C), (0x2049, 0x2049),
    (0x2122, 0x2122), (0x2139, 0x2139), (0x2194, 0x2199), (0x21A9, 0x21AA),
    (0x231A, 0x231B), (0x2328, 0x2328), (0x23CF, 0x23CF), (0x23E9, 0x23F3),
    (0x23F8, 0x23FA), (0x24C2, 0x24C2), (0x25AA, 0x25AB), (0x25B6, 0x25B6),
    (0x25C0, 0x25C0), (0x25FB, 0x25FE), (0x2600, 0x2604), (0x260E, 0x260E),
    (0x2611, 0x2611), (0x2614, 0x2615), (0x2618, 0x2618), (0x261D, 0x261D),
    (0x2620, 0x2620), (0x2622, 0x2623), (0x2626, 0x2626), (0x262A, 0x262A),
    (0x262E, 0x262F), (0x2638, 0x263A), (0x2640, 0x2640), (0x2642, 0x2642),
    (0x2648, 0x2653), (0x265F, 0x2660), (0x2663, 0x2663), (0x2665, 0x2666),
    (0x2668, 0x2668), (0x267B, 0x267B), (0x267E, 0x267F), (0x2692, 0x2697),
    (0x2699, 0x2699), (0x269B, 0x269C), (0x26A0, 0x26A1), (0x26A7, 0x26A7),
    (0x26AA, 0x26AB), (0x26B0, 0x26B1), (0x26BD, 0x26BE), (0x26C4, 0x26C5),
    (0x26C8, 0x26C8), (0x26CE, 0x26CF), (0x26D1, 0x26D1), (0x26D3, 0x26D4),
    (0x26E9, 0x26EA), (0x26F0, 0x26F5), (0x26F7, 0x26FA), (0x26FD, 0x26FD),
    (0x2702, 0x2702), (0x2705, 0x2705), (0x2708, 0x270D), (0x270F, 0x270F),
    (0x2712, 0x2712), (0x2714, 0x2714), (0x2716, 0x2716), (0x271D, 0x271D),
    (0x2721, 0x2721), (0x2728, 0x2728), (0x2733, 0x2734), (0x2744, 0x2744),
    (0x2747, 0x2747), (0x274C, 0x274C), (0x274E, 0x274E), (0x2753, 0x2755),
    (0x2757, 0x2757), (0x2763, 0x2764), (0x2795, 0x2797), (0x27A1, 0x27A1),
    (0x27B0, 0x27B0), (0x27BF, 0x27BF), (0x2934, 0x2935), (0x2B05, 0x2B07),
    (0x2B1B, 0x2B1C), (0x2B50, 0x2B50), (0x2B55, 0x2B55), (0x3030, 0x3030),
    (0x303D, 0x303D), (0x3297, 0x3297), (0x3299, 0x3299), (0x1F004, 0x1F004),
    (0x1F02C, 0x1F02F), (0x1F094, 0x1F09F), (0x1F0AF, 0x1F0B0), (0x1F0C0, 0x1F0C0),
    (0x1F0CF, 0x1F0D0), (0x1F0F6, 0x1F0FF), (0x1F170, 0x1F171), (0x1F17E, 0x1F17F),
    (0x1F18E, 0x1F18E), (0x1F191, 0x1F19A), (0x1F1AE, 0x1F1E5), (0x1F201, 0x1F20F),
    (0x1F21A, 0x1F21A), (0x1F22F, 0x1F22F), (0x1F232, 0x1F23A), (0x1F23C, 0x1F23F),
    (0x1F249, 0x1F25F), (0x1F266, 0x1F321), (0x1F324, 0x1F393), (0x1F396, 0x1F397),
    (0x1F399, 0x1F39B), (0x1F39E, 0x1F3F0), (0x1F3F3, 0x1F3F5), (0x1F3F7, 0x1F3FA),
    (0x1F400, 0x1F4FD), (0x1F4FF, 0x1F53D), (0x1F549, 0x1F54E), (0x1F550, 0x1F567),
    (0x1F56F, 0x1F570), (0x1F573, 0x1F57A), (0x1F587, 0x1F587), (0x1F58A, 0x1F58D),
    (0x1F590, 0x1F590), (0x1F595, 0x1F596), (0x1F5A4, 0x1F5A5), (0x1F5A8, 0x1F5A8),
    (0x1F5B1, 0x1F5B2), (0x1F5BC, 0x1F5BC), (0x1F5C2, 0x1F5C4), (0x1F5D1, 0x1F5D3),
    (0x1F5DC, 0x1F5DE), (0x1F5E1, 0x1F5E1), (0x1F5E3, 0x1F5E3), (0x1F5E8, 0x1F5E8),
    (0x1F5EF, 0x1F5EF), (0x1F5F3, 0x1F5F3), (0x1F5FA, 0x1F64F), (0x1F680, 0x1F6C5),
    (0x1F6CB, 0x1F6D2), (0x1F6D5, 0x1F6E5), (0x1F6E9, 0x1F6E9), (0x1F6EB, 0x1F6F0),
    (0x1F6F3, 0x1F6FF), (0x1F7DA, 0x1F7FF), (0x1F80C, 0x1F80F), (0x1F848, 0x1F84F),
    (0x1F85A, 0x1F85F), (0x1F888, 0x1F88F), (0x1F8AE, 0x1F8AF), (0x1F8BC, 0x1F8BF),
    (0x1F8C2, 0x1F8CF), (0x1F8D9, 0x1F8FF), (0x1F90C, 0x1F93A), (0x1F93C, 0x1F945),
    (0x1F947, 0x1F9FF), (0x1FA58, 0x1FA5F), (0x1FA6E, 0x1FAFF), (0x1FC00, 0x1FFFD),
)

EMOJI_MODIFIER: Ranges = ((0x1F3FB, 0x1F3FF),)     # the five skin tones

# UnicodeData.txt, Canonical_Combining_Class 9 (Virama), Unicode 14.0.0 (Python 3.11's
# unicodedata: the test regenerates it): after one, a ZWJ or ZWNJ picks a conjunct's form
# (RFC 5892, CONTEXTJ), e.g. Sinhala "sri" with U+0DCA U+200D.
VIRAMA: Ranges = (
    (0x094D, 0x094D), (0x09CD, 0x09CD), (0x0A4D, 0x0A4D), (0x0ACD, 0x0ACD),
    (0x0B4D, 0x0B4D), (0x0BCD, 0x0BCD), (0x0C4D, 0x0C4D), (0x0CCD, 0x0CCD),
    (0x0D3B, 0x0D3C), (0x0D4D, 0x0D4D), (0x0DCA, 0x0DCA), (0x0E3A, 0x0E3A),
    (0x0EBA, 0x0EBA), (0x0F84, 0x0F84), (0x1039, 0x103A), (0x1714, 0x1715),
    (0x1734, 0x1734), (0x17D2, 0x17D2), (0x1A60, 0x1A60), (0x1B44, 0x1B44),
    (0x1BAA, 0x1BAB), (0x1BF2, 0x1BF3), (0x2D7F, 0x2D7F), (0xA806, 0xA806),
    (0xA82C, 0xA82C), (0xA8C4, 0xA8C4), (0xA953, 0xA953), (0xA9C0, 0xA9C0),
    (0xAAF6, 0xAAF6), (0xABED, 0xABED), (0x10A3F, 0x10A3F), (0x11046, 0x11046),
    (0x11070, 0x11070), (0x1107F, 0x1107F), (0x110B9, 0x110B9), (0x11133, 0x11134),
    (0x111C0, 0x111C0), (0x11235, 0x11235), (0x112EA, 0x112EA), (0x1134D, 0x1134D),
    (0x11442, 0x11442), (0x114C2, 0x114C2), (0x115BF, 0x115BF), (0x1163F, 0x1163F),
    (0x116B6, 0x116B6), (0x1172B, 0x1172B), (0x11839, 0x11839), (0x1193D, 0x1193E),
    (0x119E0, 0x119E0), (0x11A34, 0x11A34), (0x11A47, 0x11A47), (0x11A99, 0x11A99),
    (0x11C3F, 0x11C3F), (0x11D44, 0x11D45), (0x11D97, 0x11D97),
)

# The letters (Lo, Lm) of the Arabic, Arabic Supplement and Arabic Extended-A/B blocks,
# Unicode 14.0.0: a ZWNJ between two of them keeps them from joining, as Persian writes compound
# names (a simplification of RFC 5892's joining-type rule, which needs ArabicShaping.txt).
ARABIC_LETTER: Ranges = (
    (0x0620, 0x064A), (0x066E, 0x066F), (0x0671, 0x06D3), (0x06D5, 0x06D5),
    (0x06E5, 0x06E6), (0x06EE, 0x06EF), (0x06FA, 0x06FC), (0x06FF, 0x06FF),
    (0x0750, 0x077F), (0x0870, 0x0887), (0x0889, 0x088E), (0x08A0, 0x08C9),
)

# Characters that draw as space: a name of these only is empty (General_Category Zs, and
# U+2800 BRAILLE PATTERN BLANK). name_key treats each as a space.
BLANK: Ranges = (
    (0x0020, 0x0020), (0x00A0, 0x00A0), (0x1680, 0x1680), (0x2000, 0x200A),
    (0x202F, 0x202F), (0x205F, 0x205F), (0x2800, 0x2800), (0x3000, 0x3000),
)

# Refused unless _allowed says otherwise: Bidi_Control (every one is default-ignorable too),
# Default_Ignorable_Code_Point and the line and paragraph separators.
LINE_BREAKS: Ranges = ((0x2028, 0x2029),)

# UnicodeData.txt, General_Category Cf (format) not in the tables above: characters that draw
# nothing themselves but act on what is beside them (Arabic number signs spanning the digits
# after them, the interlinear annotation marks, Egyptian hieroglyph format controls). A class
# link's "Teacher\uFFFB" beside "Teacher" passed as another name.
FORMAT: Ranges = (
    (0x0600, 0x0605),   # ARABIC NUMBER SIGN..ARABIC NUMBER MARK ABOVE
    (0x06DD, 0x06DD),   # ARABIC END OF AYAH
    (0x070F, 0x070F),   # SYRIAC ABBREVIATION MARK
    (0x0890, 0x0891),   # ARABIC POUND MARK ABOVE, ARABIC PIASTRE MARK ABOVE
    (0x08E2, 0x08E2),   # ARABIC DISPUTED END OF AYAH
    (0xFFF9, 0xFFFB),   # INTERLINEAR ANNOTATION ANCHOR, SEPARATOR, TERMINATOR
    (0x110BD, 0x110BD),     # KAITHI NUMBER SIGN
    (0x110CD, 0x110CD),     # KAITHI NUMBER SIGN ABOVE
    (0x13430, 0x1343F),     # EGYPTIAN HIEROGLYPH VERTICAL JOINER..END WALLED ENCLOSURE
)


def _union(*tables: Ranges) -> Ranges:
    """The ranges of ``tables`` sorted, overlapping and adjacent ones merged."""
    out: list[tuple[int, int]] = []
    for lo, hi in sorted(r for t in tables for r in t):
        if out and lo <= out[-1][1] + 1:
            out[-1] = (out[-1][0], max(hi, out[-1][1]))
        else:
            out.append((lo, hi))
    return tuple(out)


REFUSED: Ranges = _union(BIDI_CONTROL, DEFAULT_IGNORABLE, LINE_BREAKS, FORMAT)

ZWNJ, ZWJ, VS15, VS16, KEYCAP = 0x200C, 0x200D, 0xFE0E, 0xFE0F, 0x20E3
KEYCAP_BASES = frozenset(map(ord, "#*0123456789"))
# RGI emoji tag sequences: the black flag, the tag letters of a subdivision, CANCEL TAG.
BLACK_FLAG_CHAR = "\U0001F3F4"
TAG_FLAGS = tuple(BLACK_FLAG_CHAR + "".join(chr(0xE0000 + ord(c)) for c in code) + "\U000E007F"
                  for code in ("gbeng", "gbsct", "gbwls"))


def _member(table: Ranges) -> Callable[[int], bool]:
    starts = [lo for lo, _ in table]

    def has(cp: int) -> bool:
        i = bisect.bisect_right(starts, cp) - 1
        return i >= 0 and cp <= table[i][1]
    return has


def _char_class(table: Ranges, negate: bool = False) -> re.Pattern[str]:
    spans = "".join(re.escape(chr(lo)) + ("-" + re.escape(chr(hi)) if hi > lo else "")
                    for lo, hi in table)
    return re.compile(("[^" if negate else "[") + spans + "]")


_pictographic = _member(EXTENDED_PICTOGRAPHIC)
_modifier = _member(EMOJI_MODIFIER)
_virama = _member(VIRAMA)
_arabic = _member(ARABIC_LETTER)
_ANY_REFUSED = _char_class(REFUSED)
_BLANK = _char_class(BLANK)
_NOT_BLANK = _char_class(BLANK, negate=True)
_IGNORABLE = _char_class(DEFAULT_IGNORABLE)


def _allowed(s: str, i: int) -> bool:
    """Whether the refused character ``s[i]`` does visible work where it stands.

    * ZWJ (U+200D) joins two emoji into one (woman + ZWJ + laptop is one technologist): allowed
      only with an Extended_Pictographic character right after it and one right before it, or
      before that one's VS16 or skin-tone modifier (rainbow flag: white flag, VS16, ZWJ,
      rainbow). Between letters ("Ai\\u200dko") it draws nothing, so it is refused there.
    * ZWJ or ZWNJ right after a virama picks a conjunct's form (RFC 5892 A.1, A.2), and ZWNJ
      between two Arabic letters keeps them apart (Persian).
    * VS15 or VS16 (U+FE0E, U+FE0F) chooses text or emoji presentation: allowed right after an
      Extended_Pictographic character, or on a keycap base (#, *, 0-9) before U+20E3.
    """
    cp = ord(s[i])
    before = ord(s[i - 1]) if i > 0 else -1
    after = ord(s[i + 1]) if i + 1 < len(s) else -1
    if cp == ZWJ:
        if _virama(before):
            return True
        base = i - 2 if before == VS16 or _modifier(before) else i - 1
        return _pictographic(after) and base >= 0 and _pictographic(ord(s[base]))
    if cp == ZWNJ:
        return _virama(before) or (_arabic(before) and _arabic(after))
    if cp in (VS15, VS16):
        return _pictographic(before) or (before in KEYCAP_BASES and after == KEYCAP)
    return False


def _has_refused(name: str) -> bool:
    if not _ANY_REFUSED.search(name):
        return False
    if BLACK_FLAG_CHAR in name:     # a subdivision flag is an emoji; its tags are its letters
        for flag in TAG_FLAGS:
            name = name.replace(flag, BLACK_FLAG_CHAR)
    return any(not _allowed(name, m.start()) for m in _ANY_REFUSED.finditer(name))


def _refuse(why: str) -> ProtocolError:
    return ProtocolError(why, ErrorCode.BAD_FIELD)


# A room's names are checked again in every FRAME the hub builds (a snapshot holds them all), so
# the names check_name accepted are remembered, a few thousand rooms' worth (each at most
# 4 * MAX_NAME_BYTES characters before NFC); a refused one raises and is never kept.
@functools.lru_cache(maxsize=1 << 14)
def _checked(v: str) -> str:
    try:
        v.encode("utf-8")
    except UnicodeEncodeError:
        raise _refuse("name must be valid UTF-8") from None
    name = v if v.isascii() or unicodedata.is_normalized("NFC", v) \
        else unicodedata.normalize("NFC", v)
    if not name:
        raise _refuse(NAME_EMPTY)
    check_text(name, "name", MAX_NAME_BYTES)
    if not name.isascii() and _has_refused(name):
        raise _refuse(NAME_INVISIBLE)
    if not _NOT_BLANK.search(name):
        raise _refuse(NAME_EMPTY)
    return name


def check_name(v: Any) -> str:
    """A participant's name as the hub admits and relays it: ``v`` in NFC, 1 to
    ``MAX_NAME_BYTES`` bytes of UTF-8 (measured in NFC), no control characters, no Bidi_Control
    or Default_Ignorable_Code_Point but where ``_allowed``, not blank. Else ProtocolError
    BAD_FIELD with a fixed text (``NAME_INVISIBLE``, ``NAME_EMPTY``, or ``check_text``'s), the
    first of: not a string, not UTF-8, empty, over the bytes, control characters, invisible or
    direction-changing characters, blank."""
    if not isinstance(v, str):
        raise _refuse("name must be a string")
    if len(v) > 4 * MAX_NAME_BYTES:     # too long whatever NFC makes of it: not worth keeping
        return _checked.__wrapped__(v)
    return _checked(v)


def name_key(name: str) -> str:
    """The key two names are compared by ("that name is taken"): of a name ``check_name``
    accepted, NFKC and case folding (Unicode's NFKC_Casefold: fullwidth "ｔｅａｃｈｅｒ" and
    "Teacher" are "teacher"), without the default-ignorables check_name lets through (a ZWJ,
    a variation selector), with every run of blanks one space and none at either end. So
    "Teacher", "teacher ", NFD and NFC "José" have one key; the key is never shown."""
    key = name
    for _ in range(3):      # NFKC(casefold(NFKC(x))) is stable after at most a second round
        again = unicodedata.normalize("NFKC", unicodedata.normalize("NFKC", key).casefold())
        if again == key:
            break
        key = again
    key = _IGNORABLE.sub("", key)
    return " ".join(_BLANK.sub(" ", key).split())
