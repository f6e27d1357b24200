"""Mood statistics on constructed tables: regions, counts, means, density, history, alerts."""

from __future__ import annotations

import numpy as np
import pytest

from emolink.model import load_teaching
from emolink.mood import (
    AlertRule,
    MeanHistory,
    MoodTracker,
    Regions,
    density_grid,
    parse_rule,
    summarise,
)

PAPER = Regions.builtin("paper")


def test_paper_map_is_cut_into_quadrants_and_a_neutral_disc() -> None:
    assert PAPER.mode == "quadrants"
    assert set(PAPER.labels) == {"happy", "surprise", "anger", "sadness", "neutral"}
    pts = np.array([[0.9, 0.8], [-0.4, 0.7], [0.6, -0.2], [-0.9, -0.9], [0.1, -0.1],
                    [0.25, 0.0], [0.0, 0.31], [0.5, 0.5]])
    got = [PAPER.labels[i] for i in PAPER.classify(pts)]
    assert got == ["happy", "surprise", "anger", "sadness", "neutral", "neutral", "happy",
                   "happy"]


def test_nearest_face_regions_for_a_3d_set() -> None:
    ekman = load_teaching("ekman3d")
    regions = Regions.from_teaching(ekman)
    assert regions.mode == "nearest" and regions.labels == ekman.labels
    # Each teaching point, nudged a little, belongs to its own face.
    nudged = ekman.points * 0.97
    np.testing.assert_array_equal(regions.classify(nudged), np.arange(len(ekman.labels)))
    with pytest.raises(ValueError, match="corner"):
        Regions.from_teaching(ekman, mode="quadrants")


def test_summary_counts_shares_mean_and_stale_exclusion() -> None:
    # 10 participants: 4 sad, 3 happy, 2 neutral, 1 stale in anger (weighs nothing).
    pts = np.array([[-0.8, -0.6]] * 4 + [[0.7, 0.9]] * 3 + [[0.0, 0.0]] * 2 + [[0.9, -0.9]],
                   dtype=np.float32)
    stale = np.array([False] * 9 + [True])
    s = summarise(pts, stale, PAPER, t=12.5)
    assert (s.n, s.n_active, s.n_stale, s.t) == (10, 9, 1, 12.5)
    assert s.count_of("sadness") == 4 and s.count_of("happy") == 3
    assert s.count_of("neutral") == 2 and s.count_of("anger") == 0
    assert s.share_of("sadness") == pytest.approx(4 / 9)
    assert s.shares.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(s.mean, [(-3.2 + 2.1) / 9, (-2.4 + 2.7) / 9], atol=1e-6)
    empty = summarise(np.zeros((0, 2)), np.zeros(0, bool), PAPER)
    assert empty.n == 0 and empty.shares.sum() == 0 and empty.density.sum() == 0


def test_density_peaks_where_the_room_sits() -> None:
    pts = np.array([[-0.85, -0.85]] * 20 + [[0.95, 0.15]] * 5)
    d = density_grid(pts, bins=20)
    assert d.shape == (20, 20) and d.sum() == pytest.approx(1.0)
    row, col = np.unravel_index(np.argmax(d), d.shape)
    assert (row, col) == (1, 1)                  # y = -0.85 -> row 1, x = -0.85 -> col 1
    assert d[11, 19] > d[11, 17] > 0             # the smaller group shows, blurred around it
    assert d[1, 1] > 3 * d[11, 19]


def test_history_keeps_one_sample_a_second_for_the_span() -> None:
    h = MeanHistory(2, span_s=10, sample_s=1)
    for i in range(40):                           # 20 s at 2 Hz
        h.add(i * 0.5, np.array([i, -i]))
    t, m = h.values()
    assert len(t) == 10 and np.all(np.diff(t) == 1.0)
    assert t[-1] == 19.0 and m[-1, 0] == 38 and m[-1, 1] == -38


def test_alert_fires_after_the_hold_and_not_before_with_a_fake_clock() -> None:
    now = [0.0]
    tracker = MoodTracker(PAPER, [AlertRule("sadness", 0.2, 30.0)], clock=lambda: now[0])
    sad = np.array([[-0.8, -0.8]] * 3 + [[0.8, 0.8]] * 7)      # 30 % sad
    calm = np.array([[-0.8, -0.8]] * 1 + [[0.8, 0.8]] * 9)     # 10 % sad
    fresh = np.zeros(10, dtype=bool)
    fired_at = []
    for step in range(100):                        # 100 s at 1 Hz
        now[0] = float(step)
        pts = sad if 10 <= step < 70 or step >= 80 else calm
        s = tracker.update(pts, fresh)
        fired_at += [e.t for e in tracker.fired]
        if step == 39:
            assert s.alerts == () and tracker.status_line() == ""
        if step == 40:
            assert s.alerts == ("sadness",) and "sadness 30%" in tracker.status_line()
    # Sad from 10 s: fires at 40 s; calm at 70 s resets; sad again from 80 s: 30 s is not over.
    assert fired_at == [40.0]
    assert tracker.latest is not None and tracker.latest.alerts == ()
    assert tracker.monitor.events[0].since == 10.0
    # Exactly the threshold share counts; stale participants do not.
    exact = MoodTracker(PAPER, [AlertRule("sadness", 0.2, 0.0)], clock=lambda: 0.0)
    pts = np.array([[-0.8, -0.8]] * 2 + [[0.8, 0.8]] * 8)
    assert exact.update(pts, fresh).alerts == ("sadness",)
    stale = np.array([True, True] + [False] * 8)
    exact2 = MoodTracker(PAPER, [AlertRule("sadness", 0.2, 0.0)], clock=lambda: 0.0)
    assert exact2.update(pts, stale).alerts == ()


def test_rules_parse_and_validate() -> None:
    assert parse_rule("sadness") == AlertRule("sadness", 0.2, 30.0)
    assert parse_rule("anger:0.5:10") == AlertRule("anger", 0.5, 10.0)
    for bad in ("", "a:b", "a:0.5:1:2", "a:0:3", "a:1.5"):
        with pytest.raises(ValueError):
            parse_rule(bad)
    with pytest.raises(ValueError, match="no region"):
        MoodTracker(PAPER, [AlertRule("joy")])
