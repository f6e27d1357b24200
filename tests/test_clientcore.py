"""The client core fed events by hand: states, delays, permanent refusals, stall deadlines; and
the cases of tests/client_cases.json, which the JavaScript core runs too (tests/node)."""

from __future__ import annotations

import copy
import json
import random
from pathlib import Path
from typing import Any

import pytest

from emolink import clientcore
from emolink.clientcore import (
    RESTART_JITTER_S,
    Action,
    ClientCore,
    ClientState,
    Ending,
    Timing,
)
from emolink.protocol import CloseCode, ErrorCode, HelloOptions, WelcomeOptions

LOST = Ending("connection lost")
CASES = json.loads((Path(__file__).parent / "client_cases.json").read_text(encoding="utf-8"))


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


# -- the shared cases (tests/client_cases.json) -------------------------------------------------

class FixedRandom(random.Random):
    """A random source that returns what the case says (``uniform(a, b)`` is a + (b - a) * r)."""

    def __init__(self, r: float) -> None:
        super().__init__(0)
        self.r = r

    def random(self) -> float:
        return self.r


def expanded(cases: list[dict[str, Any]]) -> list[tuple[str, dict[str, Any]]]:
    """Each case, and again with each of its ``also`` endings in place of its first ending."""
    out = []
    for case in cases:
        out.append((case["case"], case))
        for ending in case.get("also", []):
            again = copy.deepcopy(case)
            first = next(s for s in again["steps"] if s["do"] == "ended")
            first["ending"] = ending
            out.append((f"{case['case']} [{json.dumps(ending)}]", again))
    return out


def hello_words(options: HelloOptions | None) -> str:
    if options is None:
        return "plain"
    if not options.resume_asked:
        return "options"
    return "ask" if options.resume is None else f"present {options.resume.hex()}"


def welcome_options(spec: Any) -> WelcomeOptions | None:
    if spec is False:
        return None
    secret = spec.get("resume")
    return WelcomeOptions(resume=bytes.fromhex(secret) if secret is not None else None,
                          grace=spec.get("grace"), resumed=spec.get("resumed", False))


def run_case(case: dict[str, Any]) -> None:
    rng = FixedRandom(case.get("random", 0.5))
    core = ClientCore(Timing(**case.get("timing", {})), rng, resume=case.get("resume", False))
    if "secret" in case:
        core.secret = bytes.fromhex(case["secret"])
    for i, step in enumerate(case["steps"]):
        rng.r = step.get("random", case.get("random", 0.5))
        at, do, got = step.get("at"), step["do"], {}
        if do in ("connecting", "heard", "joined"):
            getattr(core, do)(at)
        elif do == "poll":
            got["action"] = core.poll(at).value
        elif do == "next_poll":
            got["next_poll"] = core.next_poll()
        elif do == "hello":
            got["hello"] = hello_words(core.hello_options())
        elif do == "welcome":
            w = step["welcome"]
            got["resumed"] = core.welcomed(at, w["id"], w["epoch"], welcome_options(w["options"]))
        elif do == "ended":
            e = dict(step.get("ending", {}))
            got["delay"] = core.ended(at, Ending(e.pop("reason", "ended"), **e))
        elif do == "failed":
            core.failed(step["reason"])
        elif do == "close":
            core.close()
        else:
            raise AssertionError(f"unknown event {do!r}")
        for key, want in step.get("want", {}).items():
            value = got[key] if key in got else (core.state.value if key == "state"
                                                 else getattr(core, key))
            where = f"step {i} ({do}): {key}"
            if isinstance(want, float) and value is not None:
                assert value == pytest.approx(want, abs=1e-12), where
            else:
                assert value == want, f"{where} is {value!r}, want {want!r}"


@pytest.mark.parametrize(("name", "case"), expanded(CASES["cases"]),
                         ids=[n for n, _ in expanded(CASES["cases"])])
def test_the_shared_client_cases(name: str, case: dict[str, Any]) -> None:
    run_case(case)


def test_the_cases_name_this_cores_states_and_constants() -> None:
    assert CASES["states"] == [s.value for s in ClientState]
    c = CASES["constants"]
    t = Timing()
    assert (c["backoff_first_s"], c["backoff_max_s"], c["restart_jitter_s"]) == (
        t.backoff_first, t.backoff_max, t.restart_jitter)
    assert (c["probe_after_s"], c["stall_after_s"], c["reconnect_after_s"]) == (
        t.probe_after, t.stall_after, t.reconnect_after)
    assert sorted(c["permanent_error_codes"]) == sorted(clientcore.PERMANENT_CODES)
    assert sorted(c["permanent_http"]) == sorted(clientcore.PERMANENT_HTTP)
    assert c["taken_over_close"] == [CloseCode.NORMAL, clientcore.TAKEN_OVER_REASON]
    assert c["class_ended_close"] == [CloseCode.NORMAL, clientcore.CLASS_ENDED_REASON]
    assert c["removed_close"] == [CloseCode.POLICY, clientcore.REMOVED_REASON]
    assert c["service_restart_close"] == CloseCode.SERVICE_RESTART
    assert c["stalled_close"] == CloseCode.STALLED


@pytest.mark.parametrize("timing", CASES["bad_timings"], ids=json.dumps)
def test_the_cases_bad_timings_are_refused(timing: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        Timing(**timing)
