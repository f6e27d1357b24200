"""Alert rules: "``share`` or more of the room in region ``region`` for ``hold_s`` seconds".

``AlertMonitor.update(summary)`` is fed summaries with the times of an injectable clock (the
summary's ``t``), so a test drives it with made-up times. A rule *fires* once when its condition
has held for ``hold_s`` and stays *active* until the condition breaks; it can then fire again.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .stats import MoodSummary

DEFAULT_SHARE = 0.2
DEFAULT_HOLD_S = 30.0
# The default rule watches sadness at twice chance: one region of R holds about 1/R of a room
# pointing at random, so "20 % in sadness" on a five-region map fires at chance.
DEFAULT_CHANCE_FACTOR = 2.0
DEFAULT_RULE_HOLD_S = 60.0
DEFAULT_RULE_REGION = "sadness"
MIN_ACTIVE = 1             # an empty room raises no alert


@dataclass(frozen=True)
class AlertRule:
    """``share`` in (0, 1] of the active participants in ``region`` for ``hold_s`` seconds."""

    region: str
    share: float = DEFAULT_SHARE
    hold_s: float = DEFAULT_HOLD_S

    def __post_init__(self) -> None:
        if not 0.0 < self.share <= 1.0:
            raise ValueError(f"alert share must be in (0, 1], got {self.share}")
        if self.hold_s < 0:
            raise ValueError(f"alert hold must be >= 0 s, got {self.hold_s}")

    def describe(self) -> str:
        return f"{self.share:.0%} or more in {self.region} for {self.hold_s:g} s"


def default_rule(labels: tuple[str, ...]) -> AlertRule | None:
    """Sadness at ``DEFAULT_CHANCE_FACTOR`` times chance for 60 s (40 % on the paper's five
    regions), or None for a map with no sadness region."""
    if DEFAULT_RULE_REGION not in labels:
        return None
    share = min(1.0, DEFAULT_CHANCE_FACTOR / len(labels))
    return AlertRule(DEFAULT_RULE_REGION, share, DEFAULT_RULE_HOLD_S)


def parse_rule(text: str) -> AlertRule:
    """``REGION[:SHARE[:SECONDS]]``, e.g. ``sadness:0.2:30``; ValueError if malformed."""
    parts = text.split(":")
    if not parts[0] or len(parts) > 3:
        raise ValueError(f"alert must look like REGION[:SHARE[:SECONDS]], got {text!r}")
    try:
        share = float(parts[1]) if len(parts) > 1 else DEFAULT_SHARE
        hold = float(parts[2]) if len(parts) > 2 else DEFAULT_HOLD_S
    except ValueError:
        raise ValueError(f"alert share and seconds must be numbers, got {text!r}") from None
    return AlertRule(parts[0], share, hold)


@dataclass(frozen=True)
class AlertEvent:
    """Rule ``rule`` fired at ``t`` seconds (the condition had held since ``since``)."""

    t: float
    since: float
    rule: AlertRule
    share: float


class AlertMonitor:
    """Evaluates rules against a stream of summaries; ``events`` lists every firing."""

    def __init__(self, rules: list[AlertRule] | tuple[AlertRule, ...] = ()) -> None:
        self.rules = tuple(rules)
        self._since: list[float | None] = [None] * len(self.rules)
        self._active = np.zeros(len(self.rules), dtype=bool)
        self.events: list[AlertEvent] = []

    @property
    def active(self) -> tuple[AlertRule, ...]:
        return tuple(r for r, a in zip(self.rules, self._active, strict=True) if a)

    def update(self, summary: MoodSummary,
               held_since: Callable[[AlertRule, int], float | None] | None = None
               ) -> list[AlertEvent]:
        """Advance to ``summary.t``; return the alerts that fired at this step. ``held_since
        (rule, region)``, when given: the time from which the region has held the rule's share
        from when each member entered it (protocol.md, ENTERED), so "since" is that, not the
        first summary that saw it."""
        fired: list[AlertEvent] = []
        for i, rule in enumerate(self.rules):
            share = summary.share_of(rule.region) if rule.region in summary.labels else 0.0
            holds = summary.n_active >= MIN_ACTIVE and share >= rule.share - 1e-12
            if not holds:
                self._since[i] = None
                self._active[i] = False
                continue
            since = self._since[i]
            if since is None:
                since = self._since[i] = summary.t
            held = held_since(rule, summary.labels.index(rule.region)) if held_since else None
            if held is not None and held < since:
                since = self._since[i] = held
            if not self._active[i] and summary.t - since >= rule.hold_s - 1e-9:
                self._active[i] = True
                fired.append(AlertEvent(summary.t, since, rule, share))
        self.events.extend(fired)
        return fired
