"""The client core fed events by hand: states, delays, permanent refusals, stall deadlines."""

from __future__ import annotations

import random

import pytest

from emolink.clientcore import (
    RESTART_JITTER_S,
    Action,
    ClientCore,
    ClientState,
    Ending,
    Timing,
)
from emolink.protocol import CloseCode, ErrorCode

LOST = Ending("connection lost")


def joined_core(now: float = 0.0, seed: int = 1) -> ClientCore:
    core = ClientCore(rng=random.Random(seed))
    core.connecting(now)
    core.joined(now)
    return core


def test_backoff_doubles_to_ten_seconds_each_in_its_half_window() -> None:
    core = ClientCore(rng=random.Random(7))
    bounds = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 10.0, 10.0, 10.0]
    for d in bounds:
        core.connecting(0.0)
        delay = core.ended(0.0, LOST)
        assert delay is not None and d / 2 <= delay <= d
        assert core.state is ClientState.BACKOFF
    assert core.reconnects == len(bounds)


def test_a_welcome_starts_the_backoff_over() -> None:
    core = ClientCore(rng=random.Random(3))
    for _ in range(6):
        core.connecting(0.0)
        core.ended(0.0, LOST)
    core.connecting(1.0)
    core.joined(1.0)
    assert core.state is ClientState.JOINED and core.reason is None
    delay = core.ended(2.0, LOST)
    assert delay is not None and delay <= 0.25


def test_the_delays_are_jittered_not_fixed() -> None:
    delays = set()
    for seed in range(20):
        core = ClientCore(rng=random.Random(seed))
        delays.add(core.ended(0.0, LOST))
    assert len(delays) == 20 and all(d is not None and 0.125 <= d <= 0.25 for d in delays)


def test_a_1012_close_reconnects_at_once_with_up_to_a_second_of_jitter() -> None:
    core = ClientCore(rng=random.Random(5))
    for _ in range(6):                         # a grown backoff does not apply to a restart
        core.ended(0.0, LOST)
    seen = [core.ended(0.0, Ending("restart", close_code=CloseCode.SERVICE_RESTART))
            for _ in range(50)]
    assert all(d is not None and 0.0 <= d <= RESTART_JITTER_S for d in seen)
    assert max(d for d in seen if d is not None) > 0.5     # spread over the whole second
    assert core.restarts == 50


@pytest.mark.parametrize("ending", [
    Ending("x", error_code=ErrorCode.AUTH), Ending("x", error_code=ErrorCode.VERSION),
    Ending("x", error_code=ErrorCode.BAD_FIELD), Ending("x", http_status=400),
    Ending("x", http_status=401), Ending("x", http_status=403), Ending("x", http_status=404),
    Ending("x", bad_url=True)])
def test_permanent_refusals_stop_the_client(ending: Ending) -> None:
    core = ClientCore()
    assert core.ended(0.0, ending) is None
    assert core.state is ClientState.REFUSED and core.reason == "x"
    core.connecting(1.0)                       # nothing revives a refused client
    assert core.state is ClientState.REFUSED and core.poll(100.0) is Action.NONE


@pytest.mark.parametrize("ending", [
    Ending("x", error_code=ErrorCode.FULL), Ending("x", error_code=ErrorCode.RATE),
    Ending("x", http_status=503), Ending("x", http_status=500),
    Ending("x", close_code=CloseCode.TRY_AGAIN), LOST])
def test_other_failures_are_retried(ending: Ending) -> None:
    core = ClientCore()
    assert core.ended(0.0, ending) is not None and core.state is ClientState.BACKOFF


def test_silence_probes_then_stalls_then_reconnects() -> None:
    core = joined_core(10.0)
    t = core.timing
    assert core.poll(10.0 + t.probe_after - 0.01) is Action.NONE
    assert core.next_poll() == pytest.approx(10.0 + t.probe_after)
    assert core.poll(10.0 + t.probe_after) is Action.PROBE
    assert core.poll(10.0 + t.probe_after + 0.5) is Action.NONE      # one ping at a time
    assert core.next_poll() == pytest.approx(10.0 + t.stall_after)
    assert core.poll(10.0 + t.stall_after) is Action.STALL
    assert core.state is ClientState.STALLED and "link stalled" in (core.reason or "")
    assert core.poll(10.0 + t.stall_after + 1.0) is Action.NONE       # surfaced once
    assert core.next_poll() == pytest.approx(10.0 + t.reconnect_after)
    assert core.poll(10.0 + t.reconnect_after) is Action.RECONNECT
    delay = core.ended(10.0 + t.reconnect_after, Ending("stalled", stalled=True))
    assert delay is not None and delay <= RESTART_JITTER_S
    assert (core.stalls, core.stall_cuts, core.probes) == (1, 1, 1)


def test_a_message_ends_a_stall() -> None:
    core = joined_core(0.0)
    core.poll(1.5)
    assert core.poll(3.5) is Action.STALL
    core.heard(4.0)
    assert core.state is ClientState.JOINED and core.reason is None
    assert core.poll(4.0 + core.timing.probe_after) is Action.PROBE   # the clock starts over
    assert core.poll(6.9) is Action.NONE
    assert core.poll(7.0) is Action.STALL


def test_a_steady_heartbeat_never_stalls() -> None:
    core = joined_core(0.0)
    for i in range(1, 100):
        core.heard(i * 1.0)
        assert core.poll(i * 1.0 + 0.99) is Action.NONE
    assert core.probes == 0 and core.stalls == 0


def test_a_hung_join_is_cut_and_backs_off() -> None:
    core = ClientCore(rng=random.Random(2))
    core.connecting(0.0)
    assert core.poll(3.5) is Action.NONE                 # no stall or probe before WELCOME
    assert core.next_poll() == pytest.approx(core.timing.reconnect_after)
    assert core.poll(5.0) is Action.RECONNECT
    for d in (0.25, 0.5, 1.0):                           # not the 1 s restart jitter
        delay = core.ended(5.0, Ending("stalled", stalled=True))
        assert delay is not None and d / 2 <= delay <= d
        core.connecting(6.0)


def test_failed_and_closed_are_final() -> None:
    core = joined_core()
    core.failed("KeyError: 3")
    assert core.state is ClientState.FAILED and core.reason == "KeyError: 3"
    assert core.ended(1.0, LOST) is None and core.poll(100.0) is Action.NONE
    core.close()
    assert core.state is ClientState.FAILED          # closing does not hide a failure
    other = joined_core()
    other.close()
    other.failed("late")
    assert other.state is ClientState.CLOSED and other.ended(1.0, LOST) is None


def test_timing_must_be_ordered() -> None:
    with pytest.raises(ValueError):
        Timing(stall_after=6.0)
    with pytest.raises(ValueError):
        Timing(backoff_first=0.0)
    Timing(probe_after=0.2, stall_after=0.5, reconnect_after=0.8)


def test_status_words_for_every_state_that_is_not_plainly_joined() -> None:
    from types import SimpleNamespace

    from emolink.receiver.labels import connection_words

    def words(state: ClientState, reason: str | None) -> str:
        return connection_words(SimpleNamespace(state=state, reason=reason))

    assert words(ClientState.REFUSED, "invalid token (AUTH)") == "refused: invalid token (AUTH)"
    assert words(ClientState.FAILED, "KeyError: 3") == "failed: KeyError: 3"
    assert words(ClientState.STALLED, "link stalled: nothing heard for 3.0 s") == "link stalled"
    assert words(ClientState.BACKOFF, "connection lost") == "reconnecting (connection lost)"
    assert words(ClientState.CONNECTING, None) == "connecting..."
