"""The lecture's messages (SUBSCRIBE, MEMBERS, SUMMARY) and the pure summary module."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from emolink.errors import ProtocolError
from emolink.hub.summary import SummaryClock, members_page, regions_for, summarise, table
from emolink.mood import Regions
from emolink.protocol import (
    MAX_SUBSCRIBE_IDS,
    SUMMARY_GRID,
    ErrorCode,
    Members,
    MembersAsk,
    Subscribe,
    Summary,
    dequantise,
    parse_client,
    parse_hub,
    quantise,
)


def test_subscribe_validates_itself_and_the_parser_refuses_early() -> None:
    with pytest.raises(ProtocolError) as e:
        Subscribe(0, 1001)
    assert e.value.code == ErrorCode.BAD_FIELD
    with pytest.raises(ProtocolError) as e:
        Subscribe(ids=tuple(range(1, MAX_SUBSCRIBE_IDS + 2)))
    assert e.value.code == ErrorCode.TOO_LARGE
    with pytest.raises(ProtocolError) as e:
        parse_client(msgpack.packb([3, 0, 0, [0]]))
    assert e.value.code == ErrorCode.BAD_FIELD
    with pytest.raises(ProtocolError) as e:
        parse_client(msgpack.packb([3, 0, 0, ["x"] * (MAX_SUBSCRIBE_IDS + 1)]))
    assert e.value.code == ErrorCode.TOO_LARGE      # refused before any id is read
    with pytest.raises(ProtocolError) as e:
        parse_client(msgpack.packb([3, 0, 0]))
    assert e.value.code == ErrorCode.MALFORMED
    assert parse_client(Subscribe(7, 12, (3,)).serialize()) == Subscribe(7, 12, (3,))
    with pytest.raises(ProtocolError):
        MembersAsk(16)
    with pytest.raises(ProtocolError):
        MembersAsk(0, 0, 0)


def test_summary_and_members_validate_themselves() -> None:
    ok = dict(tick=1, participants=3, quiet=1, labels=("a", "b"), counts=(1, 1),
              mean=b"\x7f\x7f", spread=b"\x00\x00", grid=bytes(SUMMARY_GRID ** 2))
    Summary(**ok)  # type: ignore[arg-type]
    for bad in ({"counts": (2, 1)}, {"counts": (1,)}, {"quiet": 4}, {"grid": bytes(3)},
                {"spread": b"\x00"}, {"mean": b"\xff\x00"}, {"labels": ()}):
        with pytest.raises(ProtocolError):
            Summary(**{**ok, **bad})  # type: ignore[arg-type]
    with pytest.raises(ProtocolError):
        parse_hub(msgpack.packb([23, 0, 0, 1, [5]]))     # not pairs
    m = Members(0, 0, 1, ((5, "Aiko"),))
    assert parse_hub(m.serialize()) == m


def points(*xy: tuple[float, float]) -> np.ndarray:
    return np.frombuffer(b"".join(quantise(p) for p in xy), dtype=np.uint8).reshape(-1, 2)


def test_summarise_counts_means_spreads_and_grids_the_active_ones() -> None:
    regions = regions_for(2)
    q = points((0.6, 0.6), (0.7, 0.6), (-0.5, -0.5), (0.9, -0.9))
    stale = np.array([False, False, False, True])
    s = summarise(9, q, stale, regions)
    assert (s.participants, s.quiet, s.active) == (4, 1, 3)
    active = dequantise(q[:3]).astype(np.float64)
    ref = np.bincount(regions.classify(active), minlength=len(regions))
    assert s.counts == tuple(ref) and sum(s.counts) == 3
    assert np.allclose(dequantise(s.mean), active.mean(axis=0), atol=1 / 127)
    assert np.allclose(np.frombuffer(s.spread, np.uint8) / 254, active.std(axis=0), atol=1 / 254)
    grid = s.density()
    # (0.6, 0.6) and (0.7, 0.6): row 6, column 6; (-0.5, -0.5): row 2, column 2.
    assert grid[6, 6] == 255 and 126 <= grid[2, 2] <= 129
    assert int((grid > 0).sum()) == 2          # the stale one weighs nothing
    assert parse_hub(s.serialize()) == s


def test_summarise_an_empty_and_a_silent_room() -> None:
    regions = regions_for(3)
    s = summarise(1, np.zeros((0, 3), np.uint8), np.zeros(0, bool), regions)
    assert (s.participants, s.counts, s.mean) == (0, (0,) * len(regions), b"\x7f\x7f\x7f")
    q = table([None, None], 3)                 # joined, no point yet: neutral
    assert q.tolist() == [[127] * 3] * 2
    s = summarise(1, q, np.zeros(2, bool), regions, participants=5)
    assert s.participants == 5 and s.counts[regions.index("neutral")] == 2


def test_summarise_matches_the_overviews_regions_at_scale() -> None:
    """10,000 random points: the counts are the mood module's classification of the same
    (dequantised) points; no loop over participants makes it slow (bounded in time)."""
    rng = np.random.default_rng(3)
    q = rng.integers(0, 255, (10_000, 2)).astype(np.uint8)
    stale = rng.random(10_000) < 0.2
    regions = Regions.builtin("paper")
    s = summarise(1, q, stale, regions)
    ref = np.bincount(regions.classify(dequantise(q[~stale])), minlength=len(regions))
    assert s.counts == tuple(ref)
    assert s.quiet == int(stale.sum())
    assert len(s.serialize()) < 200


def test_the_clock_sends_at_most_once_a_second_and_only_changes() -> None:
    regions = regions_for(2)
    clock = SummaryClock()
    a = summarise(1, points((0.5, 0.5)), np.zeros(1, bool), regions)
    assert clock.due(0.0) and clock.offer(a, 0.0) == a.serialize()
    assert not clock.due(0.5)
    same = summarise(30, points((0.5, 0.5)), np.zeros(1, bool), regions)   # only the tick
    assert clock.due(1.0) and clock.offer(same, 1.0) is None
    assert clock.data == a.serialize()
    moved = summarise(50, points((-0.5, 0.5)), np.zeros(1, bool), regions)
    assert clock.offer(moved, 2.0) == moved.serialize()


def test_members_page_pages_through_a_region_in_seat_order() -> None:
    region_of = np.array([1, 0, 1, 1, 2])
    ids, names = [4, 2, 7, 1, 3], ["Ann", "Bo", "Cy", "Di", "Ed"]
    page = members_page(1, region_of, ids, names, 0, 2)
    assert (page.total, page.members) == (3, ((4, "Ann"), (7, "Cy")))
    assert members_page(1, region_of, ids, names, 2, 2).members == ((1, "Di"),)
    assert members_page(5, region_of, ids, names, 0, 2).total == 0
