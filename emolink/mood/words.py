"""The room in words, for a teacher: the mood overview's title ("most of the class is sad; split
into two groups: sad and happy", as the web overview's moodWords), its alert line with since
when, and a region's word in the class's language (the teaching sets' ``[labels]`` tables).
Pure: text from a ``MoodSummary`` and a ``MoodTracker``; the desktop panel that shows it is
``emolink.receiver.moodpanel``.
"""

from __future__ import annotations

import time
from datetime import datetime
from functools import cache

import numpy as np
from numpy.typing import NDArray

from ..i18n import Translator, translator
from .stats import MoodSummary
from .tracker import MoodTracker

SPLIT_SPREAD = 0.6           # a spread (RMS distance from the mean) above this is "split"
CLOSE_SPREAD = 0.25          # and one below this, with a majority, is "close together"
GROUP_SHARE = 0.25           # a region holding this share of the active is a group
# A region's label as a word about people in English ("sadness" -> "sad"); in another language
# the region's word from the teaching sets' [labels] tables (the web page's moodview.js feeling).
ADJECTIVES = {"happy": "happy", "happiness": "happy", "surprise": "surprised", "anger": "angry",
              "sadness": "sad", "neutral": "neutral", "fear": "afraid", "disgust": "disgusted",
              "contempt": "contemptuous"}


@cache
def region_words() -> dict[str, dict[str, str]]:
    """The built-in regions' words per language: the paper's and ekman3d's ``[labels]``
    tables together (the regions are theirs: ``make_overview``), as the web page's ``word``."""
    from ..model import load_teaching

    words: dict[str, dict[str, str]] = {}
    for name in ("ekman3d", "paper"):
        for lang, table in load_teaching(name).words.items():
            words.setdefault(lang, {}).update(table)
    return words


def word(label: str, t: Translator) -> str:
    """A region's label in ``t``'s language (its teaching set's word), else the label."""
    return t.label(region_words(), label)


def feeling(label: str, t: Translator) -> str:
    return ADJECTIVES.get(label, label) if t.lang == "en" else word(label, t)


def spread_of(points: NDArray[np.floating], stale: NDArray[np.bool_],
              mean: NDArray[np.floating]) -> float:
    """The RMS distance of the active points from ``mean`` on the map's two axes (0: agreed)."""
    act = np.asarray(points, np.float64)[~np.asarray(stale, bool)][:, :2]
    if not len(act):
        return 0.0
    return float(np.sqrt(((act - np.asarray(mean, np.float64)[:2]) ** 2).sum(axis=1).mean()))


def mood_words(s: MoodSummary, spread: float, t: Translator) -> str:
    """The room in words, for a teacher: where most are, and whether it is split into groups
    (a split room's mean is no one's mood), as the web overview's moodWords."""
    order = sorted(range(len(s.labels)), key=lambda k: -float(s.shares[k]))
    share = float(s.shares[order[0]])
    f = feeling(s.labels[order[0]], t)
    most = t("mood.almost_all", feeling=f) if share >= 0.8 else t("mood.most", feeling=f) \
        if share >= 0.5 else t("mood.largest", feeling=f, share=t.percent(share))
    groups = [k for k in order if s.shares[k] >= GROUP_SHARE]
    if spread > SPLIT_SPREAD and len(groups) >= 2:
        numbers = t("mood.count_words").split(",")
        n = numbers[len(groups)] if len(groups) < len(numbers) else t.number(len(groups))
        return t.n("mood.split", len(groups), most=most, n=n, groups=t.list(
            feeling(s.labels[k], t) for k in groups))
    return t("mood.close", most=most) if spread < CLOSE_SPREAD and share >= 0.5 else most


def title_words(s: MoodSummary, spread: float = 0.0, t: Translator | None = None) -> str:
    """The overview's title: who is counted and the room in words, or why there are no words
    (an empty room's mean is not neutral, and an all-quiet one's is old news)."""
    t = t or translator("en")
    mood = t("mood.label")
    if not s.n:
        return f"{mood}  |  {t('grid.empty')}"
    counts = f"{mood}  |  " + t("mood.counts", active=s.n_active, stale=s.n_stale)
    if not s.n_active:
        return f"{counts}  |  {t('mood.no_active')}"
    return f"{counts}  |  {mood_words(s, spread, t)}"


def alert_words(tracker: MoodTracker, t: Translator | None = None) -> str:
    """The active alerts in ``t``'s language, with since when (the wall clock's time of day)
    where the tracker knows it (``SummaryTracker.since``): "ALERT sadness 60% (>= 50% for
    60 s) since 10:42:05"; '' when all is calm."""
    t = t or translator("en")
    s = tracker.latest
    if not tracker.monitor.active or s is None:
        return ""
    since_of = getattr(tracker, "since", None)
    parts = []
    for r in tracker.monitor.active:
        values = {"region": word(r.region, t), "share": t.percent(s.share_of(r.region)),
                  "limit": t.percent(r.share), "s": float(r.hold_s)}
        at = since_of(r) if since_of is not None else None
        if at is None:
            parts.append(t("mood.alert_rule", **values))
        else:
            when = datetime.fromtimestamp(time.time() - (tracker.clock() - at))
            parts.append(t("mood.alert_rule_since", time=t.time(when, seconds=True), **values))
    return "  |  ".join(parts)
