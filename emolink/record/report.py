"""The report of a recording: the room's mood over time, drawn with matplotlib (Agg).

``report_data`` is pure numpy over a ``Timeline``: per sample the mean point and the share per
region, the moments alerts fired, and each participant's seconds in each region. ``render``
draws it to a PNG (and ``write_html`` an HTML page with the full table).
"""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..mood import AlertEvent, AlertRule, MoodTracker, Regions
from .mcapio import Pseudonyms
from .timeline import Timeline

TABLE_ROWS_PNG = 24          # the PNG's table shows the first rows; the HTML and CSV all


@dataclass
class ReportData:
    """``t`` (T,) s since the start; ``mean`` (T, d), NaN while nobody is active (a mean of
    no one is not the neutral point); ``shares`` (T, R) in [0, 1] (all 0 while nobody is);
    ``active`` (T,) participants counted; ``alerts`` fired; ``time_in_region`` (K, R) seconds
    per participant key; ``names`` (K,), pseudonyms with ``anonymise``; ``labels`` (R,)."""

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


def report_data(tl: Timeline, regions: Regions | None = None,
                rules: tuple[AlertRule, ...] = (), anonymise: bool = False) -> ReportData:
    """Summarise every sample of the timeline; accumulate time in region per participant."""
    regions = regions or Regions.builtin("paper" if tl.dims == 2 else "ekman3d")
    start = tl.samples[0].t if tl.samples else 0.0
    tracker = MoodTracker(regions, rules, clock=lambda: 0.0)
    n_t, n_r, n_k = len(tl.samples), len(regions), len(tl.names)
    mean = np.zeros((n_t, regions.dims))
    shares = np.zeros((n_t, n_r))
    active = np.zeros(n_t, dtype=np.int64)
    tir = np.zeros((n_k, n_r))
    ts = np.array([s.t - start for s in tl.samples])
    for i, s in enumerate(tl.samples):
        summary = tracker.update(s.points, s.stale, float(ts[i]))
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
    names = list(tl.names)
    if anonymise:
        pseud = Pseudonyms()
        names = [pseud(n) for n in names]
    return ReportData(start, ts, mean, shares, active, list(tracker.monitor.events), tir, names,
                      regions.labels, axis_words(regions),
                      rules[0].region if rules else None)


def axis_words(regions: Regions) -> tuple[str, ...]:
    """Each map axis in words from the regions' faces, e.g. the paper's x: "surprise, sadness
    (-1) to happy, anger (+1)": never a fixed pleasure/arousal that the map may not mean."""
    out = []
    for j, axis in enumerate("xyz"[: regions.dims]):
        c = regions.centres[:, j]
        neg = [lb for lb, v in zip(regions.labels, c, strict=True) if v <= -0.3]
        pos = [lb for lb, v in zip(regions.labels, c, strict=True) if v >= 0.3]
        out.append(f"{axis}: {', '.join(neg) or 'low'} (-1) to {', '.join(pos) or 'high'} (+1)")
    return tuple(out)


def _merge_by_name(data: ReportData) -> tuple[list[str], NDArray[np.float64]]:
    """Time in region per *name*: one person across hub restarts is one row."""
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


def shares_of(seconds: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each row's seconds per region as a share of its recorded time (0 for an empty row)."""
    total = seconds.sum(axis=1, keepdims=True)
    out = np.zeros_like(seconds)
    np.divide(seconds, total, out=out, where=total > 0)
    return out


def write_csv(data: ReportData, out: str | Path) -> None:
    """The participants' table as CSV (a spreadsheet opens it): name, seconds recorded, then
    seconds and share (%) per region, in the table's order."""
    import csv

    names, tir, _ = participant_rows(data)
    shares = shares_of(tir)
    with open(out, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["participant", "seconds recorded",
                    *(f"seconds {lb}" for lb in data.labels),
                    *(f"% {lb}" for lb in data.labels)])
        for i, n in enumerate(names):
            w.writerow([n, f"{tir[i].sum():.0f}", *(f"{v:.0f}" for v in tir[i]),
                        *(f"{100 * v:.0f}" for v in shares[i])])


def people(n: int) -> str:
    """A count of people in words: "0 participants", "1 participant", "2 participants"."""
    return f"{n} participant{'' if n == 1 else 's'}"


EMPTY_TABLE = "no one joined during the recording"


def clock(data: ReportData, t: float) -> str:
    """Local clock time of ``t`` s into the recording, HH:MM:SS."""
    import datetime

    return datetime.datetime.fromtimestamp(data.start + t).strftime("%H:%M:%S")


def span_words(data: ReportData) -> str:
    """The recording's date and clock span, e.g. "Tue 15 Dec 2026, 10:02:00-10:47:00"."""
    import datetime

    day = datetime.datetime.fromtimestamp(data.start).strftime("%a %d %b %Y")
    end = float(data.t[-1]) if len(data.t) else 0.0
    return f"{day}, {clock(data, 0.0)}-{clock(data, end)}"


def write_html(data: ReportData, png: str | Path, out: str | Path, title: str) -> None:
    """An HTML page: the date, the PNG inline, the alerts (clock time, since when) and the
    full table, sorted as the PNG's, in minutes and shares."""
    names, tir, region = participant_rows(data)
    shares = shares_of(tir)
    img = base64.b64encode(Path(png).read_bytes()).decode()
    head = "".join(f"<th>{html.escape(lb)}</th>" for lb in data.labels)
    rows = "".join("<tr><td>" + html.escape(n) + f"</td><td>{tir[i].sum() / 60:.1f}</td>" +
                   "".join(f"<td>{100 * v:.0f}%</td>" for v in shares[i]) + "</tr>"
                   for i, n in enumerate(names))
    alerts = "".join(f"<li>{clock(data, e.t)} (since {clock(data, e.since)}): "
                     f"{html.escape(e.rule.describe())} ({e.share:.0%})</li>"
                     for e in data.alerts) or "<li>none</li>"
    order = f", most time in {html.escape(region)} first" if region else ""
    table = (f"<table border=1 cellpadding=3><tr><th>participant</th><th>minutes</th>"
             f"{head}</tr>{rows}</table>" if names else f"<p>{EMPTY_TABLE}.</p>")
    Path(out).write_text(
        f"<!doctype html><meta charset=utf-8><title>{html.escape(title)}</title>"
        f"<h1>{html.escape(title)}</h1><p>{html.escape(span_words(data))}: "
        f"{people(len(names))}</p>"
        f"<img src='data:image/png;base64,{img}' alt='the room over time' "
        f"style='max-width:100%'><h2>Alerts</h2><ul>{alerts}</ul>"
        f"<h2>Share of each participant's time per region{order}</h2>{table}",
        encoding="utf-8")
