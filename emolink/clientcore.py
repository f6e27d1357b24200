"""The life of a client, without I/O: one core that Sender, Receiver and the recorder share.

``ClientCore`` owns no socket, no task and no clock. The shell (``reconnect.ReconnectingClient``)
feeds it what happened, each with the time it happened (``now``, monotonic seconds), and does
what it answers:

    connecting(now)          an attempt starts (or the socket just opened)
    hello_options()          the options the attempt's HELLO carries (None: the 7-element HELLO)
    heard(now)               any message from the hub: the link lives
    joined(now)              WELCOME (a viewer: its first frame): the backoff starts over
    welcomed(now, pid, epoch, options) -> bool
                             a sender's WELCOME: ``joined``, the secret kept; True when the
                             hub gave our old participant id back
    poll(now) -> Action      NONE, PROBE (send a ping), STALL (surfaced), RECONNECT (drop it)
    next_poll() -> float     the time at which ``poll`` may answer something new
    ended(now, ending)       the connection is over: the delay before the next attempt, or
                             None when the refusal is permanent (state REFUSED)
    failed(reason)           an unexpected exception ended the client (state FAILED)
    close()                  the owner closed it (state CLOSED)

The rules, in one place (protocol.md, *Silence* and *Resume (client side)*), written out as
cases in ``tests/client_cases.json`` that this core and the JavaScript one
(``emolink/web/static/clientcore.js``) both run: a jittered exponential backoff (0.25 s
doubling to 10 s, each delay uniform in [d/2, d]) that starts over after each WELCOME; a 1012
close, or a joined link dropped for silence, is followed by a delay uniform in [0, 1 s] instead;
ERROR AUTH, VERSION or BAD_FIELD, HTTP 400/401/403/404/405/414/431/505, a bad URL, and a 1000
close "resumed on a newer connection" (our seat taken with our secret: another tab) are final;
a 1000 close "the class has ended" (a host ended it) ends the client CLOSED, with those words.
The hub sends every joined connection something at least once a second, so silence is a
symptom: past ``probe_after`` the client pings (a hub without that heartbeat still answers
pings), past ``stall_after`` the link is STALLED, past ``reconnect_after`` the socket is dropped
and a new one opened, instead of waiting on TCP's back-off and a keepalive of tens of seconds.
A sender asks for a resume secret in its first HELLO and presents the latest one it was given
in the next; a hub that refuses HELLO's options (MALFORMED before WELCOME) gets the 7-element
HELLO from then on.
"""

from __future__ import annotations

import enum
import random
from dataclasses import dataclass

from .protocol import CloseCode, ErrorCode, HelloOptions, WelcomeOptions
from .protocol.messages import check_secret

BACKOFF_FIRST_S = 0.25
BACKOFF_MAX_S = 10.0
RESTART_JITTER_S = 1.0      # after a 1012 close or a stall cut: a delay uniform in [0, this]
PROBE_AFTER_S = 1.5         # silence before a ping (the hub's heartbeat is once a second)
STALL_AFTER_S = 3.0         # silence before the link counts as stalled
RECONNECT_AFTER_S = 5.0     # silence before the socket is dropped and a new one opened
OPEN_TIMEOUT_S = 5.0        # an attempt whose handshake takes longer fails

# Refusals that the same HELLO would get again: the client stops and says why.
PERMANENT_CODES = frozenset({ErrorCode.AUTH, ErrorCode.VERSION, ErrorCode.BAD_FIELD})
PERMANENT_HTTP = frozenset({400, 401, 403, 404, 405, 414, 431, 505})  # (httphead.py's)
# The hub's words when a HELLO presenting this connection's secret took its seat (protocol.md,
# Resume (hub side)): on the connection a client is using, someone else had the secret.
TAKEN_OVER_REASON = "resumed on a newer connection"
# The hub's words when a host ended the class (protocol.md, NOTICE): the client stops, CLOSED.
CLASS_ENDED_REASON = "the class has ended"
# The hub's words when a host removed this participant (protocol.md, KICK): CLOSED too.
REMOVED_REASON = "removed by the host"


class ClientState(enum.Enum):
    """One vocabulary with the JavaScript client (its ``state``, its events): the values."""

    CONNECTING = "connecting"       # an attempt is under way, not joined yet
    JOINED = "joined"
    STALLED = "stalled"             # joined, but nothing heard for ``stall_after`` seconds
    BACKOFF = "backoff"             # waiting before the next attempt
    REFUSED = "refused"             # a permanent refusal: no more attempts
    FAILED = "failed"               # an unexpected exception ended the client (a bug)
    CLOSED = "closed"               # close() was called


ENDED = frozenset({ClientState.REFUSED, ClientState.FAILED, ClientState.CLOSED})
LIVE = frozenset({ClientState.CONNECTING, ClientState.JOINED, ClientState.STALLED})


class Action(enum.Enum):
    NONE = "none"
    PROBE = "probe"                 # send a ping: its pong counts as heard
    STALL = "stall"                 # the state just became STALLED
    RECONNECT = "reconnect"         # drop the socket now; then ``ended(now, Ending(stalled))``


@dataclass(frozen=True)
class Timing:
    """The client's clocks, in seconds; each threshold is larger than the one before."""

    probe_after: float = PROBE_AFTER_S
    stall_after: float = STALL_AFTER_S
    reconnect_after: float = RECONNECT_AFTER_S
    backoff_first: float = BACKOFF_FIRST_S
    backoff_max: float = BACKOFF_MAX_S
    restart_jitter: float = RESTART_JITTER_S
    open_timeout: float = OPEN_TIMEOUT_S      # TCP, TLS and the websocket upgrade together

    def __post_init__(self) -> None:
        if not 0 < self.probe_after < self.stall_after < self.reconnect_after:
            raise ValueError("need 0 < probe_after < stall_after < reconnect_after")
        if not 0 < self.backoff_first <= self.backoff_max or self.restart_jitter < 0:
            raise ValueError("need 0 < backoff_first <= backoff_max and restart_jitter >= 0")
        if not self.open_timeout > 0:
            raise ValueError("need open_timeout > 0")


@dataclass(frozen=True)
class Ending:
    """How a connection (or an attempt) ended, as data: the shell reads it off the exception."""

    reason: str                         # in words, for a status line
    error_code: int | None = None       # the hub's ERROR that ended it
    http_status: int | None = None      # the hub refused the handshake with this status
    close_code: int | None = None       # the close code the hub sent
    close_reason: str | None = None     # ... and its reason
    bad_url: bool = False
    stalled: bool = False               # we dropped it: nothing heard for reconnect_after

    @property
    def taken_over(self) -> bool:
        """The hub gave this connection's seat to a newer one that presented our secret."""
        return self.close_code == CloseCode.NORMAL and self.close_reason == TAKEN_OVER_REASON

    @property
    def class_ended(self) -> bool:
        """A host ended the class: the room is closed, there is nothing to come back to."""
        return self.close_code == CloseCode.NORMAL and self.close_reason == CLASS_ENDED_REASON

    @property
    def removed(self) -> bool:
        """A host removed this participant: the hub bars it from coming back."""
        return self.close_code == CloseCode.POLICY and self.close_reason == REMOVED_REASON

    @property
    def permanent(self) -> bool:
        """Whether the same attempt would be refused again (or would take the seat back from
        the connection that took it over: two tabs never fight for one seat)."""
        return (self.bad_url or self.error_code in PERMANENT_CODES
                or self.http_status in PERMANENT_HTTP or self.taken_over)


class ClientCore:
    """State, delays, deadlines and resume secret of one client; ``rng`` makes the jitter
    reproducible; ``resume`` (a sender): ask for a secret and present it on reconnect."""

    def __init__(self, timing: Timing | None = None, rng: random.Random | None = None, *,
                 resume: bool = False) -> None:
        self.timing = timing or Timing()
        self.rng = rng or random.Random()
        self.resume = resume
        self.state = ClientState.CONNECTING
        self.reason: str | None = None      # why the client is not (or not well) joined
        self.reconnects = 0                 # attempts after the first
        self.restarts = 0                   # 1012 closes: the hub asked us to reconnect now
        self.stalls = 0                     # times the link went STALLED
        self.stall_cuts = 0                 # sockets dropped for silence
        self.probes = 0                     # pings sent for silence
        self.resumes = 0                    # WELCOMEs that gave our old participant id back
        self.grace: float | None = None     # seconds the hub holds our seat (its WELCOME's)
        self.options_refused = False        # the hub predates HELLO's options: 7 elements
        self.last_heard = 0.0
        self._probing = False               # a ping is out since the last message
        self._backoff = self.timing.backoff_first
        self._secret: bytes | None = None   # the latest resume secret (never logged)
        self._presented: bytes | None = None    # the secret this attempt's HELLO carries
        self._options_sent = False
        self._seat: tuple[int, int] | None = None   # (participant id, epoch) of our WELCOME

    @property
    def secret(self) -> bytes | None:
        """The latest resume secret: presented by the next HELLO (never logged). Set it to
        resume a seat a client kept from before (the browser's tab does: client.js)."""
        return self._secret

    @secret.setter
    def secret(self, value: bytes | None) -> None:
        if value is not None:
            check_secret(value)
        self._secret = value

    # -- events ----------------------------------------------------------------------------------

    def connecting(self, now: float) -> None:
        """An attempt starts; silence is counted from here (a hung handshake is cut too)."""
        if self.state in ENDED:
            return
        self.state = ClientState.CONNECTING
        self.last_heard = now
        self._probing = False

    def hello_options(self) -> HelloOptions | None:
        """This attempt's HELLO options: a sender asks for a secret (resume nil) or presents
        the latest one; None once the hub has refused options (a hub that predates them)."""
        self._presented = None
        self._options_sent = not self.options_refused
        if self.options_refused:
            return None
        if not self.resume:
            return HelloOptions(resume_asked=False)
        self._presented = self._secret
        return HelloOptions(resume=self._secret)

    def heard(self, now: float) -> None:
        """Any message from the hub (a pong included)."""
        self.last_heard = now
        self._probing = False
        if self.state is ClientState.STALLED:
            self.state = ClientState.JOINED
            self.reason = None

    def joined(self, now: float) -> None:
        if self.state in ENDED:
            return
        self.state = ClientState.JOINED
        self.reason = None
        self._backoff = self.timing.backoff_first
        self.heard(now)

    def welcomed(self, now: float, participant_id: int, epoch: int,
                 options: WelcomeOptions | None) -> bool:
        """A WELCOME: joined, and its secret (if any) replaces the one before (a secret works
        once). True when the secret we presented gave our old id back: ``resumed`` (also when
        this core saw no WELCOME before: a page reloaded with its secret), or from a hub that
        predates that flag, the id and epoch of our last WELCOME."""
        back = self._presented is not None and (
            (options is not None and options.resumed)
            or self._seat == (participant_id, epoch))
        if back:
            self.resumes += 1
        self._seat = (participant_id, epoch)
        self._secret = options.resume if options is not None else None
        self.grace = options.grace if options is not None else None
        self._presented = None
        self.joined(now)
        return back

    def poll(self, now: float) -> Action:
        """What the silence since the last message calls for now."""
        if self.state not in LIVE:
            return Action.NONE
        silent = now - self.last_heard
        t = self.timing
        if silent >= t.reconnect_after:
            return Action.RECONNECT
        if self.state is ClientState.CONNECTING:
            return Action.NONE
        if silent >= t.stall_after and self.state is ClientState.JOINED:
            self.state = ClientState.STALLED
            self.reason = f"link stalled: nothing heard for {silent:.1f} s"
            self.stalls += 1
            return Action.STALL
        if silent >= t.probe_after and not self._probing:
            self._probing = True
            self.probes += 1
            return Action.PROBE
        return Action.NONE

    def next_poll(self) -> float:
        """The earliest time at which ``poll`` could answer something other than NONE."""
        t = self.timing
        if self.state is ClientState.JOINED:
            after = t.stall_after if self._probing else t.probe_after
        elif self.state is ClientState.STALLED and not self._probing:
            after = t.probe_after
        else:
            after = t.reconnect_after
        return self.last_heard + after

    def ended(self, now: float, ending: Ending) -> float | None:
        """The connection is over: seconds to wait before the next attempt, or None to stop."""
        if self.state in ENDED:
            return None
        self.reason = ending.reason
        if (ending.error_code == ErrorCode.MALFORMED and self.state is ClientState.CONNECTING
                and self._options_sent):
            self.options_refused = True     # a hub older than HELLO's options
        if ending.class_ended or ending.removed:
            self.state = ClientState.CLOSED
            self.reason = CLASS_ENDED_REASON if ending.class_ended else REMOVED_REASON
            return None
        if ending.permanent:
            self.state = ClientState.REFUSED
            return None
        # A joined link that went silent comes back at once, like a 1012; a join that hung
        # (no WELCOME in reconnect_after) is a failure like any other: the backoff grows.
        was_joined = self.state in (ClientState.JOINED, ClientState.STALLED)
        self.state = ClientState.BACKOFF
        self.reconnects += 1
        if ending.stalled:
            self.stall_cuts += 1
        if ending.close_code == CloseCode.SERVICE_RESTART:
            self.restarts += 1
            return self.rng.uniform(0.0, self.timing.restart_jitter)
        if ending.stalled and was_joined:
            return self.rng.uniform(0.0, self.timing.restart_jitter)
        d = self._backoff
        self._backoff = min(d * 2, self.timing.backoff_max)
        return self.rng.uniform(d / 2, d)

    def failed(self, reason: str) -> None:
        if self.state is not ClientState.CLOSED:
            self.state = ClientState.FAILED
            self.reason = reason

    def close(self) -> None:
        if self.state is not ClientState.FAILED:
            self.state = ClientState.CLOSED
