"""``MoodTracker``: regions, summary, history and alerts for one room, fed table copies."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from .alerts import AlertEvent, AlertMonitor, AlertRule
from .history import HISTORY_S, MeanHistory
from .regions import Regions
from .stats import MoodSummary, summarise


class MoodTracker:
    """``update(points, stale)`` -> the room's ``MoodSummary`` now, with its active alerts.

    ``clock`` (seconds) is injectable: tests pass a fake one, programs leave time.monotonic.
    """

    def __init__(self, regions: Regions | None = None, rules: list[AlertRule] | tuple[
                 AlertRule, ...] = (), clock: Callable[[], float] = time.monotonic,
                 history_s: float = HISTORY_S) -> None:
        self.regions = regions or Regions.builtin()
        for rule in rules:
            self.regions.index(rule.region)          # a rule must name a region
        self.monitor = AlertMonitor(rules)
        self.clock = clock
        self.history = MeanHistory(self.regions.dims, history_s)
        self.latest: MoodSummary | None = None
        self.fired: list[AlertEvent] = []            # alerts that fired at the last update

    def update(self, points: NDArray[np.floating], stale: NDArray[np.bool_],
               t: float | None = None) -> MoodSummary:
        """Summarise a table copy (points ``(N, d)``, stale ``(N,)``) at ``t`` or the clock."""
        now = self.clock() if t is None else t
        summary = summarise(points, stale, self.regions, now)
        self.fired = self.monitor.update(summary)
        summary = replace(summary, alerts=tuple(r.region for r in self.monitor.active))
        if summary.n_active:
            self.history.add(now, summary.mean)
        self.latest = summary
        return summary

    def status_line(self) -> str:
        """One line for a status bar: the active alerts, or '' when all is calm."""
        if not self.monitor.active or self.latest is None:
            return ""
        parts = [f"ALERT {r.region} {self.latest.share_of(r.region):.0%} (>= {r.share:.0%} "
                 f"for {r.hold_s:g} s)" for r in self.monitor.active]
        return "  |  ".join(parts)
