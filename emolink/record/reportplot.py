"""The report's picture, drawn with matplotlib (Agg), for a teacher to read after class.

Clock time along the bottom and elapsed time along the top (seconds for a short recording,
minutes for a lesson); the mean point smoothed over about a hundredth of the recording, the raw
values as a faint band; the shares per region stacked, in percent; alert moments as dashed lines
with short captions under the legend's corner, never over it; the table sorted by time in the
alert's region. A stretch with nobody in the room is a gap in the mean, and a recording with
nobody at all says so on its plots. Every string a person chose (names, the room, region
labels) is drawn as plain text: matplotlib would otherwise read ``$...$`` as mathematics. Fonts
are picked per script, as browsers do: a CJK font first when installed (it has Latin too), then
for the characters it lacks the first installed font that has them (Noto Sans Arabic for
Arabic, Noto Sans Devanagari for Hindi, ...), and DejaVu Sans last; matplotlib falls back from
one to the next glyph by glyph, and shapes each run (libraqm). A character no installed font
has is drawn as a box without a warning on the terminal (the HTML and CSV have it).
The figure is as tall as its table: no blank band under a short class.
"""

from __future__ import annotations

import datetime
import functools
import warnings
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .mcapio import RecordingError
from .report import (
    EMPTY_TABLE,
    TABLE_ROWS_PNG,
    ReportData,
    clock,
    head_count,
    joined,
    participant_rows,
    presence,
    region_word,
    shares_of,
    span_words,
    tr,
)
from .thumbs import face_legend

SMOOTH_FRACTION = 0.01       # the smoothing window: this share of the recording's samples
MAX_CAPTIONS = 6             # alert captions drawn; later alerts are dashed lines only
ELAPSED_MINUTES_FROM_S = 180.0   # shorter recordings count elapsed time in seconds
NAME_COLUMN = 0.25           # the table's name column, a share of its width
NAME_CHARS = 30              # names longer than this are cut in the picture
CAPTION_NAMES = 2            # an alert's caption names this many, then "and N more"
CAPTION_NAME_CHARS = 14      # ... each cut to this many characters
CJK_FONTS = ("Noto Sans CJK JP", "Noto Sans CJK SC", "Source Han Sans", "Hiragino Sans",
             "Yu Gothic UI", "Meiryo", "Microsoft YaHei", "Malgun Gothic")
# Preferred for the characters the first font lacks, before any other installed font.
SCRIPT_FONTS = ("Noto Sans Arabic", "Noto Naskh Arabic", "Noto Sans Hebrew",
                "Noto Sans Devanagari", "Noto Sans Bengali", "Noto Sans Tamil",
                "Noto Sans Thai", "Noto Sans Georgian", "Noto Sans Armenian",
                "Noto Sans Ethiopic", "Noto Sans Khmer", "Noto Sans", "Arial Unicode MS",
                "Segoe UI", "Tahoma")
PLOTS_IN = (2.7, 3.3)        # the mean's and the shares' plots, inches
TABLE_ROW_IN = (0.17, 0.155)  # a row of the table, inches, at 8 pt (up to 12 rows) and 7 pt
TABLE_HEAD_IN = 0.6          # the table's title and margins
MISSING_GLYPH = r"Glyph .* missing from font"
EMPTY_ROOM = "report.empty_room"   # "no one was in the room": nobody was active all along
QUIET_ROOM = "report.quiet_room"   # "no one was active": the participants were all quiet
EMPTY_COLOUR = "#666"
REGION_COLOURS = {"happy": "#f2c14e", "surprise": "#5fb3d9", "anger": "#d1495b",
                  "sadness": "#5b6fc7", "neutral": "#9aa0a6"}


@functools.lru_cache(maxsize=512)
def _charmap(path: str) -> frozenset[int]:
    from matplotlib.ft2font import FT2Font

    try:
        return frozenset(FT2Font(path).get_charmap())
    except (OSError, RuntimeError, ValueError):
        return frozenset()


def _families() -> dict[str, str]:
    """{family: a font file} matplotlib knows (a regular face where there is one)."""
    from matplotlib import font_manager

    out: dict[str, str] = {}
    for f in font_manager.fontManager.ttflist:
        if f.name not in out or (f.style == "normal" and f.weight in (400, "normal")):
            out[f.name] = f.fname
    return out


@functools.lru_cache(maxsize=1)
def _add_system_fonts() -> None:
    """Tell matplotlib of the system's fonts installed after its font cache was made (once)."""
    from matplotlib import font_manager

    known = {f.fname for f in font_manager.fontManager.ttflist}
    for path in font_manager.findSystemFonts():
        if path not in known and path.lower().endswith((".ttf", ".otf", ".ttc")):
            try:
                font_manager.fontManager.addfont(path)
            except (OSError, RuntimeError, ValueError):
                continue


def font_families(texts: Iterable[str] = ()) -> list[str]:
    """The families to draw ``texts`` with, per script: the first installed CJK family (or
    DejaVu Sans), then for each character it lacks the first font that has it (SCRIPT_FONTS,
    then any installed family), DejaVu Sans last. Matplotlib falls back from one family to the
    next glyph by glyph."""
    have = _families()
    first = next((f for f in CJK_FONTS if f in have), "DejaVu Sans")
    chain = [first]
    need = {ord(c) for t in texts for c in t if not c.isspace() and c.isprintable()}
    need -= _charmap(have.get(first, ""))
    if need:
        _add_system_fonts()            # fonts installed since matplotlib's cache was made
        have = _families()
    order = [f for f in SCRIPT_FONTS if f in have] + ["DejaVu Sans"] + sorted(
        f for f in have if f not in SCRIPT_FONTS and f != "DejaVu Sans"
        and not f.startswith("Last Resort"))        # its glyphs are boxes for everything
    for family in order:
        if not need:
            break
        got = need & _charmap(have.get(family, ""))
        if got and family not in chain:
            chain.append(family)
        need -= got
    return chain + (["DejaVu Sans"] if "DejaVu Sans" not in chain else [])


def colours(labels: tuple[str, ...]) -> list[str]:
    import matplotlib

    cycle = matplotlib.colormaps["tab10"]
    return [REGION_COLOURS.get(lb, matplotlib.colors.to_hex(cycle(i % 10)))
            for i, lb in enumerate(labels)]


def smooth(values: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """Centred moving average of each column over ``window`` samples (shorter at the ends),
    over the samples that have a value: NaN (nobody in the room) counts for nothing, and
    stays NaN, so an empty stretch is a gap, not a pull toward 0."""
    v = np.asarray(values, dtype=np.float64)
    if window <= 1 or len(v) < 2:
        return v.copy()
    kernel = np.ones(window)
    have = ~np.isnan(v)
    filled = np.where(have, v, 0.0)
    cols = []
    for j in range(v.shape[1]):
        total = np.convolve(filled[:, j], kernel, mode="same")
        count = np.convolve(have[:, j].astype(np.float64), kernel, mode="same")
        cols.append(np.where(have[:, j], total / np.maximum(count, 1.0), np.nan))
    return np.stack(cols, axis=1)


def band(values: NDArray[np.float64], window: int) -> tuple[NDArray[np.float64],
                                                             NDArray[np.float64]]:
    """Moving minimum and maximum of each column over ``window`` samples: the raw's spread
    (NaN samples are skipped, and stay NaN)."""
    from numpy.lib.stride_tricks import sliding_window_view

    v = np.asarray(values, dtype=np.float64)
    gap = np.isnan(v)
    half = window // 2
    pad = ((half, window - 1 - half), (0, 0))
    lo = sliding_window_view(np.pad(np.where(gap, np.inf, v), pad, mode="edge"), window,
                             axis=0).min(axis=-1)
    hi = sliding_window_view(np.pad(np.where(gap, -np.inf, v), pad, mode="edge"), window,
                             axis=0).max(axis=-1)
    lo[gap], hi[gap] = np.nan, np.nan
    return lo, hi


def clock_at(data: ReportData, t: float) -> datetime.datetime:
    """Local wall-clock time ``t`` s into the recording (naive: drawn as it reads)."""
    return datetime.datetime.fromtimestamp(data.start + float(t))


def plain(*texts: Any) -> None:
    """Draw these matplotlib Text objects as they are, with no mathtext."""
    for t in texts:
        t.set_parse_math(False)


def _time_axes(data: ReportData, ax: Any, x: NDArray[np.float64], top: bool) -> None:
    """Clock time below (local), elapsed time above (the first axes only)."""
    import matplotlib.dates as mdates

    locator = mdates.AutoDateLocator(minticks=4, maxticks=10)  # type: ignore[no-untyped-call]
    ax.xaxis.set_major_locator(locator)
    ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(  # type: ignore[no-untyped-call]
        locator, show_offset=False))
    ax.set_xlim(x[0], max(x[-1], x[0] + np.timedelta64(1, "s")))
    if not top:
        return
    x0 = float(ax.get_xlim()[0])                       # matplotlib's date number: days
    seconds = float(data.t[-1]) if len(data.t) else 0.0
    unit = 60.0 if seconds >= ELAPSED_MINUTES_FROM_S else 1.0
    sec = ax.secondary_xaxis("top", functions=(lambda v: (v - x0) * 86400 / unit,
                                               lambda e: x0 + e * unit / 86400))
    sec.set_xlabel(tr(data)("report.elapsed_min" if unit == 60.0 else "report.elapsed_s"),
                   fontsize=8)


def _alerts(data: ReportData, axes: list[Any], x_of: Any) -> None:
    for e in data.alerts:
        for ax in axes:
            ax.axvline(x_of(e.t), color="#c00", lw=1.1, ls="--")
    for i, e in enumerate(data.alerts[:MAX_CAPTIONS]):
        who = data.alert_names[i] if i < len(data.alert_names) else ()
        shown = [cut(n, CAPTION_NAME_CHARS) for n in who[:CAPTION_NAMES]]
        t = tr(data)
        names = joined(data, shown) or t("report.no_one")
        if len(who) > CAPTION_NAMES:
            names = t("report.and_more", names=names, n=len(who) - CAPTION_NAMES)
        # Two short lines up the dashed line, inside the axes (never pushing the layout).
        caption = t("report.caption", region=region_word(data, e.rule.region),
                    share=t.percent(e.share))
        note = axes[-1].annotate(f"{caption}\n{names}",
                                 (x_of(e.t), 2), color="#c00", fontsize=7, ha="left",
                                 va="bottom", rotation=90, annotation_clip=True,
                                 linespacing=1.1, bbox={"facecolor": "white", "alpha": 0.8,
                                                        "edgecolor": "none", "pad": 1})
        note.set_in_layout(False)
        plain(note)


def cut(name: str, limit: int = NAME_CHARS) -> str:
    """A name cut with "…" to ``limit`` characters (the HTML and CSV have it whole)."""
    return name if len(name) <= limit else name[: limit - 1].rstrip() + "\u2026"


def table_rows(data: ReportData) -> int:
    """The rows the picture's table shows."""
    return min(len(set(data.names)), TABLE_ROWS_PNG)


def _table(data: ReportData, ax: Any) -> None:
    names, tir, region = participant_rows(data)
    rows = table_rows(data)
    ax.axis("off")
    t = tr(data)
    order = t("report.order_region", region=region_word(data, region)) if region else \
        t("report.order_time")
    shown = t("report.first_rows", n=rows) if rows < len(names) else ""
    plain(ax.set_title(t("report.table_title", order=order, count=head_count(data),
                         shown=shown), loc="left", fontsize=10))
    if not rows:
        ax.text(0.0, 0.9, t(EMPTY_TABLE), transform=ax.transAxes, ha="left", va="top",
                fontsize=10, color=EMPTY_COLOUR)
        return
    shares = shares_of(tir[:rows])
    where = presence(data)

    def left(n: str) -> str:
        last = where[n].last
        return t("report.end") if last is None else clock(data, last)
    cells = [[cut(names[i]), t.number(tir[i].sum() / 60, 1),
              clock(data, where[names[i]].first), left(names[i]), f"{where[names[i]].joins}",
              *(t.percent(v) for v in shares[i])] for i in range(rows)]
    fixed = [NAME_COLUMN, 0.07, 0.08, 0.08, 0.05]
    rest = (1.0 - sum(fixed)) / max(len(data.labels), 1)
    table = ax.table(cellText=cells,
                     colLabels=[t("report.participant"), t("report.minutes"),
                                t("report.joined_col"), t("report.left_col"), t("report.joins"),
                                *(region_word(data, lb) for lb in data.labels)],
                     loc="upper center", cellLoc="right",
                     colWidths=[*fixed, *([rest] * len(data.labels))])
    table.auto_set_font_size(False)
    table.set_fontsize(7 if rows > 12 else 8)
    table.scale(1, 0.9)
    plain(*(c.get_text() for c in table.get_celld().values()))


def render(data: ReportData, out: str | Path, title: str = "emolink room") -> Any:
    """Draw the report to ``out`` (PNG, or any format matplotlib knows by its suffix).

    Returns the matplotlib Figure (closed after saving; its artists keep their data).
    """
    try:
        import matplotlib
    except ImportError:
        raise RecordingError("reports need matplotlib: pip install 'emolink[report]'") from None
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    if not len(data.t):                 # no sample at all: one empty one, so the axes draw
        data = replace(data, t=np.zeros(1), mean=np.full((1, data.mean.shape[1]), np.nan),
                       shares=np.zeros((1, len(data.labels))), active=np.zeros(1, np.int64))

    t = tr(data)
    regions = [region_word(data, lb) for lb in data.labels]
    # Every text the picture holds, so the fonts chosen have all of its characters.
    texts = [title, *data.names, *regions, *data.axes, t("report.mean_title", title="",
             span="", smoothing=""), t("report.share_title"), t(EMPTY_ROOM), t(QUIET_ROOM)]
    rows = table_rows(data)
    table_in = TABLE_HEAD_IN + (rows + 1) * TABLE_ROW_IN[rows > 12] if rows else TABLE_HEAD_IN
    with matplotlib.rc_context({"font.family": font_families(texts)}), \
            warnings.catch_warnings():
        # A character no installed font has is a box in the picture, not a line on the
        # teacher's terminal (the HTML and CSV have it as typed).
        warnings.filterwarnings("ignore", MISSING_GLYPH)
        fig = Figure(figsize=(11, sum(PLOTS_IN) + table_in), dpi=100, layout="constrained")
        gs = fig.add_gridspec(3, 1, height_ratios=[*PLOTS_IN, table_in])
        ax_mean, ax_share, ax_tab = (fig.add_subplot(gs[i]) for i in range(3))
        x = np.array([clock_at(data, t) for t in (data.t if len(data.t) else [0.0])],
                     dtype="datetime64[us]")

        def x_of(t: float) -> datetime.datetime:
            return clock_at(data, t)
        window = max(1, round(len(data.t) * SMOOTH_FRACTION))
        mean = smooth(data.mean, window)
        lo, hi = band(data.mean, window) if window > 1 else (data.mean, data.mean)
        for j in range(data.mean.shape[1]):
            words = data.axes[j] if j < len(data.axes) else "xyz"[j]
            line, = ax_mean.plot(x, mean[:, j], lw=1.6, label=t("report.mean_of", axis=words))
            if window > 1:
                ax_mean.fill_between(x, lo[:, j], hi[:, j], color=line.get_color(), alpha=0.15,
                                     lw=0)
        ax_mean.axhline(0, color="#888", lw=0.6)
        ax_mean.set_ylim(-1.05, 1.05)
        ax_mean.set_ylabel(t("report.map_units"))
        step = float(np.median(np.diff(data.t))) if len(data.t) > 1 else 1.0
        smoothing = (t("report.smoothing", s=f"{window * step:.0f}") if window > 1 else "")
        plain(ax_mean.set_title(t("report.mean_title", title=title, span=span_words(data),
                                  smoothing=smoothing), loc="left", fontsize=10))
        plain(*ax_mean.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
              .get_texts())
        ax_share.stackplot(x, smooth(data.shares, window).T * 100, labels=regions,
                           colors=colours(data.labels), alpha=0.9)
        ax_share.set_ylim(0, 100)
        ax_share.set_ylabel(t("report.share_axis"))
        ax_share.set_title(t("report.share_title"), loc="left", fontsize=10)
        faces = face_legend(ax_share, data.labels, data.mean.shape[1], colours(data.labels))
        plain(*ax_share.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                               **faces).get_texts())
        for ax in (ax_mean, ax_share):
            _time_axes(data, ax, x, top=ax is ax_mean)
        ax_share.set_xlabel(t("report.clock"))
        _alerts(data, [ax_mean, ax_share], x_of)
        if not data.active.any():       # an empty room: say so, over lines that are not there
            words = t(EMPTY_ROOM if not data.names else QUIET_ROOM)
            for ax in (ax_mean, ax_share):
                ax.text(0.5, 0.5, words, transform=ax.transAxes, ha="center", va="center",
                        fontsize=12, color=EMPTY_COLOUR,
                        bbox={"facecolor": "white", "edgecolor": "none", "pad": 4})
        _table(data, ax_tab)
        fig.savefig(out)
    return fig
