"""The report of a recording: the room's mood over time, drawn with matplotlib (Agg).

``report_data`` is pure numpy over a ``Timeline``: per sample the mean point and the share per
region, the moments alerts fired and who was in the region then, and each participant's
seconds in each region. ``render`` draws it to a PNG (and ``write_html`` an HTML page with the
full table and every join and leave).

A participant is a person, not a connection: the recording has a key per (epoch, id) that
joined, and a reload, a reconnect, a taken-over seat or a restarted hub is a new key under the
same name. The hub lets one seat hold a name at a time (compared by ``name_key``), so the keys
of one name are one person: their rows are merged, and their joins counted.

Every word a reader sees is in the report's language (``lang``: --lang, else the locale; the
catalogs of emolink.i18n), the regions in the teaching set's words for it (its [labels]); the
names are as typed, each isolated (<bdi> in HTML).
"""

from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..i18n import Translator, translator
from ..mood import AlertEvent, AlertRule, MoodTracker, Regions, summarise
from ..protocol import name_key
from .mcapio import Pseudonyms
from .timeline import Sample, Timeline

TABLE_ROWS_PNG = 24          # the PNG's table shows the first rows; the HTML and CSV all


@dataclass
class ReportData:
    """``t`` (T,) s since the start; ``mean`` (T, d), NaN while nobody is active (a mean of
    no one is not the neutral point); ``shares`` (T, R) in [0, 1] (all 0 while nobody is);
    ``active`` (T,) participants counted; ``alerts`` fired, and ``alert_names`` who was in
    each alert's region when it fired; ``time_in_region`` (K, R) seconds per participant key;
    ``names`` (K,), one spelling per person (the first seen), pseudonyms with ``anonymise``;
    ``joined``/``left`` (K,) s since the start (``left`` NaN: there at the end); ``labels``
    (R,)."""

    start: float
    t: NDArray[np.float64]
    mean: NDArray[np.float64]
    shares: NDArray[np.float64]
    active: NDArray[np.int64]
    alerts: list[AlertEvent]
    time_in_region: NDArray[np.float64]
    names: list[str]
    labels: tuple[str, ...]
    axes: tuple[str, ...] = ()      # each axis in words, from the teaching set's faces
    sort_by: str | None = None      # the table's sorting region when no alert fired
    alert_names: list[tuple[str, ...]] = field(default_factory=list)
    joined: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    left: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    lang: str = "en"                # the report's language (emolink.i18n)
    words: dict[str, dict[str, str]] = field(default_factory=dict)   # the set's [labels]


def tr(data: ReportData) -> Translator:
    """The report's translator."""
    return translator(data.lang)


def region_word(data: ReportData, label: str) -> str:
    """A region's label in the report's language (the teaching set's word), else as it is."""
    return tr(data).label(data.words, label)


def joined(data: ReportData, words: list[str]) -> str:
    """Words joined with the language's comma ("a, b", 「a、b」)."""
    return tr(data)("report.comma").join(words)


class EntryTimes:
    """When each participant (key) entered the region it is in, in s since the recording's
    start: the hub's ENTERED for those there when it began (``Timeline.entered``, earlier than
    the start), then the samples. An alert's "since" is read from these (protocol.md, ENTERED):
    the k-th earliest entry among the region's active members, k the rule's share of the room."""

    def __init__(self, seeds: dict[int, float], start: float) -> None:
        self.seeds = {k: t - start for k, t in seeds.items()}
        self.region: dict[int, int] = {}
        self.since: dict[int, float] = {}

    def update(self, keys: NDArray[np.int64], reg: NDArray[np.intp], t: float) -> None:
        for k, r in zip(keys.tolist(), reg.tolist(), strict=True):
            if self.region.get(k) != r:
                first = k not in self.region
                self.region[k] = r
                self.since[k] = min(self.seeds.get(k, t), t) if first else t

    def held_since(self, keys: NDArray[np.int64], reg: NDArray[np.intp], live: NDArray[np.bool_],
                   region: int, k: int) -> float | None:
        times = sorted(self.since[key] for key, r, on in
                       zip(keys.tolist(), reg.tolist(), live.tolist(), strict=True)
                       if r == region and on and key in self.since)
        return times[k - 1] if 1 <= k <= len(times) else None


def report_data(tl: Timeline, regions: Regions | None = None,
                rules: tuple[AlertRule, ...] = (), anonymise: bool = False,
                lang: str | None = None,
                words: dict[str, dict[str, str]] | None = None) -> ReportData:
    """Summarise every sample of the timeline; accumulate time in region per participant.
    ``lang``: the report's language (None: the locale's); ``words``: the teaching set's
    [labels] (its regions in that language)."""
    t = translator(lang)
    words = words or {}
    regions = regions or Regions.builtin("paper" if tl.dims == 2 else "ekman3d")
    start = tl.samples[0].t if tl.samples else 0.0
    tracker = MoodTracker(regions, rules, clock=lambda: 0.0)
    n_t, n_r, n_k = len(tl.samples), len(regions), len(tl.names)
    mean = np.zeros((n_t, regions.dims))
    shares = np.zeros((n_t, n_r))
    active = np.zeros(n_t, dtype=np.int64)
    tir = np.zeros((n_k, n_r))
    ts = np.array([s.t - start for s in tl.samples])
    names = person_names(tl.names)
    if anonymise:
        pseud = Pseudonyms()
        names = [pseud(n) for n in names]
    alert_names: list[tuple[str, ...]] = []
    entries = EntryTimes(tl.entered, start)
    for i, s in enumerate(tl.samples):
        reg = regions.classify(s.points)
        entries.update(s.keys, reg, float(ts[i]))
        n_live = int((~s.stale).sum())

        def held(rule: AlertRule, r: int, s: Sample = s, reg: NDArray[np.intp] = reg,
                 n_live: int = n_live) -> float | None:
            return entries.held_since(s.keys, reg, ~s.stale, r,
                                      math.ceil(rule.share * n_live - 1e-9))
        summary = summarise(s.points, s.stale, regions, float(ts[i]))
        tracker.monitor.update(summary, held)
        for e in tracker.monitor.events[len(alert_names):]:      # fired at this sample: who
            live = ~s.stale
            inside = regions.classify(s.points[live]) == regions.index(e.rule.region) \
                if live.any() else np.zeros(0, bool)
            alert_names.append(tuple(sorted({names[k] for k in s.keys[live][inside]})))
        if summary.n_active:
            mean[i, : len(summary.mean)] = summary.mean[: regions.dims]
        else:
            mean[i] = np.nan
        shares[i], active[i] = summary.shares, summary.n_active
        # Each sample stands for the time until the next one.
        dt = float(ts[i + 1] - ts[i]) if i + 1 < n_t else 0.0
        live = ~s.stale
        if dt > 0 and live.any():
            np.add.at(tir, (s.keys[live], regions.classify(s.points[live])), dt)
    return ReportData(start, ts, mean, shares, active, list(tracker.monitor.events), tir, names,
                      regions.labels, axis_words(regions, t, words),
                      rules[0].region if rules else None, alert_names,
                      np.asarray(tl.joined, np.float64) - start,
                      np.asarray(tl.left, np.float64) - start, t.lang, words)


def person_names(names: list[str]) -> list[str]:
    """Each key's name as the person's one spelling: the first seen of its ``name_key`` (a
    seat's "Aiko" that came back as "aiko" is one person, as the hub holds it)."""
    first: dict[str, str] = {}
    return [first.setdefault(name_key(n), n) for n in names]


def axis_words(regions: Regions, t: Translator | None = None,
               words: dict[str, dict[str, str]] | None = None) -> tuple[str, ...]:
    """Each map axis in words from the regions' faces, e.g. the paper's x: "surprise, sadness
    (-1) to happy, anger (+1)": never a fixed pleasure/arousal that the map may not mean."""
    t = t or translator("en")
    out = []
    for j, axis in enumerate("xyz"[: regions.dims]):
        c = regions.centres[:, j]
        neg = [t.label(words or {}, lb) for lb, v in zip(regions.labels, c, strict=True)
               if v <= -0.3]
        pos = [t.label(words or {}, lb) for lb, v in zip(regions.labels, c, strict=True)
               if v >= 0.3]
        comma = t("report.comma")
        out.append(t("report.axis", axis=axis, low=comma.join(neg) or t("report.low"),
                     high=comma.join(pos) or t("report.high")))
    return tuple(out)


def _merge_by_name(data: ReportData) -> tuple[list[str], NDArray[np.float64]]:
    """Time in region per *name*: one person across reloads, reconnects and hub restarts is
    one row."""
    uniq = sorted(set(data.names), key=data.names.index)
    idx = np.array([uniq.index(n) for n in data.names], dtype=np.intp)
    out = np.zeros((len(uniq), len(data.labels)))
    if len(idx):
        np.add.at(out, idx, data.time_in_region)
    return uniq, out


def sort_region(data: ReportData) -> str | None:
    """The region the table is sorted by: the first alert rule's, else none (by total time)."""
    return data.sort_by if data.sort_by in data.labels else None


def participant_rows(data: ReportData) -> tuple[list[str], NDArray[np.float64], str | None]:
    """(names, seconds per region, sorting region) in table order: most time in the sorting
    region first (who needs a word after class), then most time recorded; ties by name."""
    names, tir = _merge_by_name(data)
    region = sort_region(data)
    key_region = tir[:, data.labels.index(region)] if region else np.zeros(len(names))
    order = sorted(range(len(names)), key=lambda i: (-key_region[i], -tir[i].sum(), names[i]))
    return [names[i] for i in order], tir[order], region


@dataclass
class Presence:
    """One person's comings and goings: ``joins`` (connections), ``first`` join and ``last``
    leave in s since the start (None: there at the end)."""

    joins: int
    first: float
    last: float | None


def presence(data: ReportData) -> dict[str, Presence]:
    """{name: Presence} for every person."""
    out: dict[str, Presence] = {}
    for k, n in enumerate(data.names):
        j = float(data.joined[k]) if k < len(data.joined) else 0.0
        lf = float(data.left[k]) if k < len(data.left) else float("nan")
        left = None if np.isnan(lf) else lf
        p = out.get(n)
        if p is None:
            out[n] = Presence(1, j, left)
            continue
        p.joins += 1
        p.first = min(p.first, j)
        # Still there at the end if any of their connections is; else the last one's leave.
        p.last = None if p.last is None or left is None else max(p.last, left)
    return out


def comings_and_goings(data: ReportData) -> list[tuple[float, str, str]]:
    """(t, name, "joined" / "joined again" / "left") for every join and leave, in time order
    (a leave before a join at the same moment: a reload reads "left", then "joined again")."""
    events: list[tuple[float, int, str, str]] = []
    for k, n in enumerate(data.names):
        if k < len(data.joined):
            events.append((float(data.joined[k]), 1, n, "joined"))
        if k < len(data.left) and not np.isnan(data.left[k]):
            events.append((float(data.left[k]), 0, n, "left"))
    events.sort(key=lambda e: (e[0], e[1], e[2]))
    seen: set[str] = set()
    out = []
    for t, _, n, what in events:
        if what == "joined":
            what = "joined again" if n in seen else what
            seen.add(n)
        out.append((t, n, what))
    return out


def alert_words(data: ReportData, i: int, limit: int | None = None) -> str:
    """Who was in alert ``i``'s region when it fired: "Aiko, Ben and 3 more" (all without
    ``limit``)."""
    who = data.alert_names[i] if i < len(data.alert_names) else ()
    t = tr(data)
    if not who:
        return t("report.no_one")
    if limit is not None and len(who) > limit:
        return t("report.and_more", names=joined(data, list(who[:limit])), n=len(who) - limit)
    return joined(data, list(who))


def alert_html(data: ReportData, i: int) -> str:
    """``alert_words`` as HTML, each name in its own ``<bdi>``: a right-to-left name keeps the
    list's order and cannot pull the commas around it into its own direction."""
    who = data.alert_names[i] if i < len(data.alert_names) else ()
    return joined(data, [f"<bdi>{html.escape(n)}</bdi>" for n in who]) or \
        html.escape(tr(data)("report.no_one"))


def shares_of(seconds: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each row's seconds per region as a share of its recorded time (0 for an empty row)."""
    total = seconds.sum(axis=1, keepdims=True)
    out = np.zeros_like(seconds)
    np.divide(seconds, total, out=out, where=total > 0)
    return out


def write_csv(data: ReportData, out: str | Path) -> None:
    """The participants' table as CSV: name, seconds recorded, then seconds and share (%) per
    region, then joins, first joined and last left (clock time; empty: there at the end), in
    the table's order. UTF-8 with a BOM, which is how a spreadsheet knows it is UTF-8 (without
    it, 山田 花子 and Arabic names open garbled)."""
    import csv

    names, tir, _ = participant_rows(data)
    shares = shares_of(tir)
    where = presence(data)
    t = tr(data)
    regions = [region_word(data, lb) for lb in data.labels]
    with open(out, "w", newline="", encoding="utf-8-sig") as f:
        w = csv.writer(f)
        w.writerow([t("report.participant"), t("csv.recorded"),
                    *(t("csv.seconds_in", region=r) for r in regions),
                    *(t("csv.share_in", region=r) for r in regions), t("report.joins"),
                    t("csv.first"), t("csv.last")])
        for i, n in enumerate(names):
            p = where[n]
            w.writerow([n, f"{tir[i].sum():.0f}", *(f"{v:.0f}" for v in tir[i]),
                        *(f"{100 * v:.0f}" for v in shares[i]), p.joins, clock(data, p.first),
                        "" if p.last is None else clock(data, p.last)])


def people(n: int, lang: str = "en") -> str:
    """A count of people in words: "0 participants", "1 participant", "2 participants"."""
    return translator(lang).n("report.people", n)


EMPTY_TABLE = "report.empty_table"     # "no one joined during the recording"


def clock(data: ReportData, t: float) -> str:
    """Local clock time of ``t`` s into the recording, HH:MM:SS."""
    import datetime

    return datetime.datetime.fromtimestamp(data.start + t).strftime("%H:%M:%S")


def span_words(data: ReportData) -> str:
    """The recording's date and clock span, e.g. "Tue 15 Dec 2026, 10:02:00-10:47:00"."""
    import datetime

    when = datetime.datetime.fromtimestamp(data.start)
    day = when.strftime("%a %d %b %Y")
    if data.lang != "en":
        try:
            from babel.dates import format_skeleton

            day = format_skeleton("yMMMEd", when, locale=data.lang)
        except ImportError:                   # without Babel: the date as numbers
            day = when.strftime("%Y-%m-%d")
    end = float(data.t[-1]) if len(data.t) else 0.0
    return tr(data)("report.span", day=day, start=clock(data, 0.0), end=clock(data, end))


def rule_words(data: ReportData, rule: AlertRule) -> str:
    """An alert rule in words: "40% or more in sadness for 60 s"."""
    return tr(data)("report.rule", share=tr(data).percent(rule.share),
                    region=region_word(data, rule.region), s=f"{rule.hold_s:g}")


def write_html(data: ReportData, png: str | Path, out: str | Path, title: str) -> None:
    """An HTML page: the date, the PNG inline, the alerts (clock time, since when) and the
    full table, sorted as the PNG's, in minutes and shares."""
    t = tr(data)
    esc = html.escape
    names, tir, region = participant_rows(data)
    shares = shares_of(tir)
    where = presence(data)
    img = base64.b64encode(Path(png).read_bytes()).decode()
    head = "".join(f"<th>{esc(region_word(data, lb))}</th>" for lb in data.labels)

    def left(n: str) -> str:
        last = where[n].last
        return esc(t("report.the_end")) if last is None else clock(data, last)
    rows = "".join("<tr><td dir=auto>" + esc(n) + f"</td><td>{t.number(tir[i].sum() / 60, 1)}"
                   f"</td><td>{clock(data, where[n].first)}</td><td>{left(n)}</td>"
                   f"<td>{where[n].joins}</td>" +
                   "".join(f"<td>{t.percent(v)}</td>" for v in shares[i]) + "</tr>"
                   for i, n in enumerate(names))
    alerts = "".join("<li>" + esc(t("report.alert_at", at=clock(data, e.t),
                                     since=clock(data, e.since), rule=rule_words(data, e.rule),
                                     share=t.percent(e.share))) +
                     f": {alert_html(data, i)}</li>"
                     for i, e in enumerate(data.alerts)) or f"<li>{esc(t('report.none'))}</li>"
    said = {"joined": t("report.joined"), "joined again": t("report.joined_again"),
            "left": t("report.left")}
    moves = "".join(f"<li>{clock(data, at)} <span dir=auto>{esc(n)}</span> {esc(said[what])}"
                    "</li>" for at, n, what in comings_and_goings(data)) or \
        f"<li>{esc(t('report.none'))}</li>"
    order = t("report.order_region", region=region_word(data, region)) if region else ""
    table = (f"<table border=1 cellpadding=3><tr><th>{esc(t('report.participant'))}</th>"
             f"<th>{esc(t('report.minutes'))}</th><th>{esc(t('report.joined_col'))}</th>"
             f"<th>{esc(t('report.left_col'))}</th><th>{esc(t('report.joins'))}</th>{head}"
             f"</tr>{rows}</table>" if names else f"<p>{esc(t(EMPTY_TABLE))}.</p>")
    Path(out).write_text(
        f"<!doctype html><html lang={t.lang} dir={t.dir}><meta charset=utf-8>"
        f"<title>{esc(title)}</title>"
        f"<h1>{esc(title)}</h1><p>{esc(span_words(data))}: "
        f"{esc(head_count(data))}</p>"
        f"<img src='data:image/png;base64,{img}' alt='{esc(t('report.picture'))}' "
        f"style='max-width:100%'><h2>{esc(t('report.alerts'))}</h2><ul>{alerts}</ul>"
        f"<h2>{esc(t('report.table_heading', order=order))}</h2>{table}"
        f"<h2>{esc(t('report.moves'))}</h2><ul>{moves}</ul>",
        encoding="utf-8")


def head_count(data: ReportData) -> str:
    """ "7 participants (11 joins: a reload or reconnect is the same person)", or
    "1 participant"."""
    where = presence(data)
    joins = sum(p.joins for p in where.values())
    more = tr(data).n("report.joins_note", joins) if joins > len(where) else ""
    return people(len(where), data.lang) + more
