"""The class's own language: message catalogs and locale-aware numbers, lists and times.

One source: ``emolink/locale/<lang>/LC_MESSAGES/emolink.po`` (gettext catalogs; the msgids are
keys such as ``map.showing``, the English text is ``en``'s catalog like any other language's).
``python -m emolink.i18n`` (Babel) compiles each to ``emolink.mo`` beside it and writes the
browser's catalogs (``emolink/web/static/i18n-<lang>.js``) from the same files, so no string is
typed twice; the test suite checks that both are up to date.

Reading needs only the standard library: ``gettext`` reads the compiled ``.mo`` (its
``Plural-Forms`` header is CLDR's rule, written by Babel), so a plain install speaks every
language. Babel, when installed (the ``i18n`` extra, and ``report``), formats numbers,
percentages, lists and times by CLDR; without it they take plain forms (``0.4``, ``40%``,
``a, b``, ``14:05``). Placeholders are ``{name}`` in every language, filled with ``str.format``
(the values are never read as a format themselves).
"""

from __future__ import annotations

import gettext
import os
import sys
from collections.abc import Iterable, Mapping
from datetime import datetime
from functools import cache
from importlib import resources
from typing import Any

DOMAIN = "emolink"
DEFAULT = "en"
# Languages written right to left (their pages get dir="rtl").
RTL = frozenset({"ar", "he", "fa", "ur", "ps", "sd", "ug", "yi", "dv", "ckb"})
FSI, PDI = "\u2068", "\u2069"       # first-strong isolate .. pop: a name in running text


def isolate(name: str) -> str:
    """``name`` direction-isolated (FSI..PDI) for text: it cannot reorder what stands beside."""
    return f"{FSI}{name}{PDI}"


def locale_dir() -> str:
    return str(resources.files("emolink").joinpath("locale"))


def _compiled() -> tuple[str, ...]:
    """Every language with a compiled catalog, English first (the fallback)."""
    folder = resources.files("emolink").joinpath("locale")
    found = sorted(p.name for p in folder.iterdir()
                   if p.joinpath("LC_MESSAGES", f"{DOMAIN}.mo").is_file())
    return (DEFAULT, *(lang for lang in found if lang != DEFAULT))


LANGS = _compiled()                 # a new catalog, once compiled, is a language here


def normalise(tag: str | None) -> str | None:
    """A language tag or POSIX locale (``ja_JP.UTF-8``, ``ar-EG``, ``C``) -> a catalog's
    language, or None when no catalog has it."""
    if not tag:
        return None
    base = tag.split(".")[0].split("@")[0].replace("_", "-").split("-")[0].lower()
    return base if base in LANGS else None


def choose(explicit: str | None = None, env: Mapping[str, str] | None = None) -> str:
    """The language to speak: ``explicit`` (``--lang``) if it has a catalog, else the locale as
    gettext reads it (``LANGUAGE``, ``LC_ALL``, ``LC_MESSAGES``, ``LANG``), else English.

    An explicit language without a catalog is an error (a typo should not silently be English).
    """
    if explicit:
        lang = normalise(explicit)
        if lang is None:
            raise ValueError(f"no catalog for language {explicit!r} (there are: "
                             f"{', '.join(LANGS)})")
        return lang
    env = os.environ if env is None else env
    for var in ("LANGUAGE", "LC_ALL", "LC_MESSAGES", "LANG"):
        for tag in (env.get(var) or "").split(":"):
            lang = normalise(tag)
            if lang:
                return lang
    return DEFAULT


try:                                  # CLDR formatting when Babel is installed
    import babel.dates as _bdates
    import babel.lists as _blists
    import babel.numbers as _bnumbers
except ImportError:                   # a plain install: plain forms
    _bnumbers = _blists = _bdates = None  # type: ignore[assignment]


class Translator:
    """The messages and formats of one language. ``t("key", name=...)`` a message,
    ``t.n("key", count, ...)`` one with plural forms (``{n}`` is the count, formatted)."""

    def __init__(self, lang: str) -> None:
        self.lang = lang
        self.dir = "rtl" if lang in RTL else "ltr"
        self._gt: gettext.NullTranslations = gettext.translation(
            DOMAIN, locale_dir(), languages=[lang], fallback=True)
        if lang != DEFAULT:           # a key missing from a catalog falls back to English
            self._gt.add_fallback(gettext.translation(DOMAIN, locale_dir(), languages=[DEFAULT],
                                                      fallback=True))

    def __call__(self, key: str, **values: Any) -> str:
        return self._fill(self._gt.gettext(key), values)

    def n(self, key: str, count: int, **values: Any) -> str:
        return self._fill(self._gt.ngettext(key, key, count), {"n": self.number(count), **values})

    def _fill(self, text: str, values: Mapping[str, Any]) -> str:
        shown = {k: self.number(v) if isinstance(v, int | float) and not isinstance(v, bool)
                 else v for k, v in values.items()}
        return text.format_map(shown) if values else text

    def number(self, x: float, digits: int | None = None) -> str:
        """``x`` as this language writes it; ``digits`` after the point (None: as it is)."""
        if isinstance(x, int) and digits is None:
            return _bnumbers.format_decimal(x, locale=self.lang) if _bnumbers else str(x)
        fmt = "#,##0." + "0" * digits if digits else ("#,##0" if digits == 0 else None)
        if _bnumbers:
            return _bnumbers.format_decimal(x, format=fmt, locale=self.lang)
        return f"{x:.{digits}f}" if digits is not None else f"{x:g}"

    def percent(self, share: float) -> str:
        """``share`` (0..1) as a whole percentage: ``40%``, ``٤٠٪``."""
        if _bnumbers:
            return _bnumbers.format_percent(share, locale=self.lang)
        return f"{round(share * 100)}%"

    def list(self, items: Iterable[str]) -> str:
        """Items as this language lists them: "a, b and c", 「a、b、c」."""
        items = list(items)
        if _blists and items:
            return _blists.format_list(items, style="standard", locale=self.lang)
        return ", ".join(items)

    def time(self, when: datetime, seconds: bool = False) -> str:
        """A time of day, hours and minutes (and seconds) on a 24-hour clock in every language
        (CLDR's skeletons Hm, Hms: "14:05", not "2:05 م"), as the pages' i18n.js time."""
        if _bdates:
            return _bdates.format_skeleton("Hms" if seconds else "Hm", when, locale=self.lang)
        return when.strftime("%H:%M:%S" if seconds else "%H:%M")

    def label(self, words: Mapping[str, Mapping[str, str]], label: str) -> str:
        """A teaching face's ``label`` in this language from its set's ``[labels]`` tables, or
        the label itself when the set has none for this language (``fallback_note`` says so)."""
        return words.get(self.lang, {}).get(label, label)

    def fallback_note(self, words: Mapping[str, Mapping[str, str]], set_name: str) -> str:
        """"" when the set has this language's words, else the one sentence that says its own
        names are shown (say it once)."""
        if self.lang in words:
            return ""
        return self("teach.fallback", set=set_name)


def refusal_key(state: str, reason: str) -> str | None:
    """The catalog key of the one plain sentence (with its own advice) for a client that is
    ``state`` ("refused", "closed", "backoff") for ``reason`` (the hub's words); None when
    there is nothing to say. The pages' ui.refusalKey, the same rules (a test runs both)."""
    r = (reason or "").lower()
    if state == "refused":
        rules = (("removed by the host", "refusal.removed"),
                 ("name is taken", "refusal.name_taken"), ("class link is full",
                 "refusal.class_full"), ("opened somewhere else", "refusal.elsewhere"),
                 ("replaced by a newer connection", "refusal.elsewhere"),
                 ("class has ended", "refusal.ended"), ("token expired", "refusal.expired"),
                 ("needs a token", "refusal.needs_link"), ("invalid token", "refusal.wrong_link"),
                 ("another room", "refusal.wrong_link"),
                 ("not allowed by the token", "refusal.wrong_link"),
                 ("not allowed", "refusal.needs_link"), ("version", "refusal.version"),
                 ("refused a field", "refusal.bad_field"))
        return next((key for words, key in rules if words in r), "refusal.other")
    if state == "closed":
        return {"the class has ended": "refusal.ended",
                "removed by the host": "refusal.removed"}.get(r, "closed.left")
    if state == "backoff":
        return "backoff.full" if "full" in r else "backoff.lost"
    return None


@cache
def translator(lang: str | None = None) -> Translator:
    """The translator of ``lang`` (a catalog's language, see ``choose``)."""
    return Translator(choose(lang))


def say_once(note: str, _said: set[str] = set()) -> None:   # noqa: B006 (the memory of it)
    """Write ``note`` to stderr the first time only (a teaching set's fallback)."""
    if note and note not in _said:
        _said.add(note)
        print(note, file=sys.stderr)
