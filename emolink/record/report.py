"""The report of a recording: the room's mood over time, drawn with matplotlib (Agg).

``report_data`` is pure numpy over a ``Timeline``: per sample the mean point and the share per
region, the moments alerts fired, and each participant's seconds in each region. ``render``
draws it to a PNG (and ``write_html`` an HTML page with the full table).
"""

from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..mood import AlertEvent, AlertRule, MoodTracker, Regions
from .mcapio import Pseudonyms, RecordingError
from .timeline import Timeline

TABLE_ROWS_PNG = 24          # the PNG's table shows the participants with most time recorded


@dataclass
class ReportData:
    """``t`` (T,) s since the start; ``mean`` (T, d); ``shares`` (T, R) in [0, 1];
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
        mean[i, : len(summary.mean)] = summary.mean[: regions.dims]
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
                      regions.labels)


def _merge_by_name(data: ReportData) -> tuple[list[str], NDArray[np.float64]]:
    """Time in region per *name*: one person across hub restarts is one row."""
    uniq = sorted(set(data.names), key=data.names.index)
    idx = np.array([uniq.index(n) for n in data.names], dtype=np.intp)
    out = np.zeros((len(uniq), len(data.labels)))
    if len(idx):
        np.add.at(out, idx, data.time_in_region)
    return uniq, out


REGION_COLOURS = {"happy": "#f2c14e", "surprise": "#5fb3d9", "anger": "#d1495b",
                  "sadness": "#5b6fc7", "neutral": "#9aa0a6"}


def colours(labels: tuple[str, ...]) -> list[str]:
    import matplotlib

    cycle = matplotlib.colormaps["tab10"]
    return [REGION_COLOURS.get(lb, matplotlib.colors.to_hex(cycle(i % 10)))
            for i, lb in enumerate(labels)]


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

    fig = Figure(figsize=(11, 9.5), dpi=100, layout="constrained")
    gs = fig.add_gridspec(3, 1, height_ratios=[1.0, 1.2, 1.5])
    ax_mean, ax_share, ax_tab = (fig.add_subplot(gs[i]) for i in range(3))
    minutes = data.t / 60.0
    axes_names = ("x (pleasure)", "y (arousal)", "z")
    for j in range(data.mean.shape[1]):
        ax_mean.plot(minutes, data.mean[:, j], label=f"mean {axes_names[j]}", lw=1.6)
    ax_mean.axhline(0, color="#888", lw=0.6)
    ax_mean.set_ylim(-1.05, 1.05)
    ax_mean.set_ylabel("map units")
    ax_mean.set_title(f"{title}: the room's mean point", loc="left")
    ax_mean.legend(loc="upper right", fontsize=8)
    ax_share.stackplot(minutes, data.shares.T * 100, labels=data.labels,
                       colors=colours(data.labels), alpha=0.9)
    ax_share.set_ylim(0, 100)
    ax_share.set_ylabel("% of active participants")
    ax_share.set_title("share of the room per region", loc="left")
    ax_share.legend(loc="upper left", fontsize=8, ncol=len(data.labels))
    for ax in (ax_mean, ax_share):
        ax.set_xlim(0, max(float(minutes[-1]) if len(minutes) else 1.0, 1e-3))
        ax.set_xlabel("minutes")
        for e in data.alerts:
            ax.axvline((e.t) / 60.0, color="#c00", lw=1.2, ls="--")
    for e in data.alerts:
        ax_share.annotate(f"alert: {e.rule.region} {e.share:.0%}", (e.t / 60.0, 96),
                          color="#c00", fontsize=8, ha="left", va="top")
    names, tir = _merge_by_name(data)
    order = np.argsort(-tir.sum(axis=1), kind="stable")[:TABLE_ROWS_PNG]
    ax_tab.axis("off")
    ax_tab.set_title(f"time in region (s), {len(names)} participants"
                     + (f", top {len(order)}" if len(order) < len(names) else ""), loc="left")
    if len(order):
        cells = [[names[i], *(f"{v:.0f}" for v in tir[i])] for i in order]
        table = ax_tab.table(cellText=cells, colLabels=["participant", *data.labels],
                             loc="upper center", cellLoc="right")
        table.auto_set_font_size(False)
        table.set_fontsize(7 if len(order) > 12 else 8)
        table.scale(1, 0.9)
    fig.savefig(out)
    return fig


def write_html(data: ReportData, png: str | Path, out: str | Path, title: str) -> None:
    """An HTML page: the PNG inline, the alerts and the full time-in-region table."""
    names, tir = _merge_by_name(data)
    img = base64.b64encode(Path(png).read_bytes()).decode()
    head = "".join(f"<th>{html.escape(lb)}</th>" for lb in data.labels)
    rows = "".join("<tr><td>" + html.escape(n) + "</td>" +
                   "".join(f"<td>{v:.0f}</td>" for v in tir[i]) + "</tr>"
                   for i, n in enumerate(names))
    alerts = "".join(f"<li>{e.t / 60:.1f} min: {html.escape(e.rule.describe())} "
                     f"({e.share:.0%})</li>" for e in data.alerts) or "<li>none</li>"
    Path(out).write_text(
        f"<!doctype html><meta charset=utf-8><title>{html.escape(title)}</title>"
        f"<h1>{html.escape(title)}</h1><img src='data:image/png;base64,{img}' "
        f"style='max-width:100%'><h2>Alerts</h2><ul>{alerts}</ul>"
        f"<h2>Time in region (s)</h2><table border=1 cellpadding=3><tr><th>participant</th>"
        f"{head}</tr>{rows}</table>", encoding="utf-8")


def buffer_png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()
