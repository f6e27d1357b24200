"""The poor links of issue 18, each a fixed number of seconds."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Stall:
    """Drop everything on the client's link from ``start`` (s after T0) for ``length`` s."""

    start: float
    length: float
    direction: str = "both"      # down, up or both

    @property
    def end(self) -> float:
        return self.start + self.length


@dataclass(frozen=True)
class Profile:
    name: str
    label: str                        # the link in words, for the table
    wanderers: int = 30
    rate_kbit: float | None = None    # tc tbf, both directions
    delay_ms: float = 0.0             # one way, each direction (the proxy)
    jitter_ms: float = 0.0
    loss: float = 0.0                 # iptables statistic, each direction
    stalls: tuple[Stall, ...] = ()
    move_s: float = 20.0              # senders move this long ...
    settle_s: float = 8.0             # ... then stand still this long (convergence)
    sender: bool = True               # an impaired sender beside the impaired receiver
    still: bool = False               # nobody moves: the cost of a quiet room
    hub_args: tuple[str, ...] = field(default=())


G3 = dict(rate_kbit=400.0, delay_ms=150.0)
EDGE = dict(rate_kbit=50.0, delay_ms=300.0, jitter_ms=100.0)
GPRS = dict(rate_kbit=20.0, delay_ms=500.0)

PROFILES: dict[str, Profile] = {p.name: p for p in (
    Profile("3g", "3G 400 kbit/s, 150 ms", **G3),                        # type: ignore[arg-type]
    Profile("edge", "EDGE 50 kbit/s, 300 ms ±100", **EDGE),              # type: ignore[arg-type]
    Profile("gprs", "GPRS 20 kbit/s, 500 ms", **GPRS),                   # type: ignore[arg-type]
    Profile("loss", "3 % loss each way", loss=0.03),
    Profile("tunnel", "tunnel: 5 s of nothing every 30 s",
            stalls=(Stall(6.0, 5.0), Stall(36.0, 5.0)), move_s=44.0),
    Profile("stall", "one 20 s stall, both ways", stalls=(Stall(8.0, 20.0),), move_s=44.0,
            settle_s=6.0),
    Profile("gprs300", "GPRS 20 kbit/s, 500 ms, room of 300", wanderers=300, move_s=30.0,
            settle_s=10.0, **GPRS),                                      # type: ignore[arg-type]
    Profile("gprs300small", "same, hub run with `--socket-send-buffer 2048 "
            "--write-buffer-limit 1024`", wanderers=300, move_s=30.0, settle_s=10.0,
            hub_args=("--socket-send-buffer", "2048", "--write-buffer-limit", "1024"),
            **GPRS),                                                     # type: ignore[arg-type]
    Profile("edge300", "EDGE 50 kbit/s, 300 ms ±100, room of 300", wanderers=300,
            move_s=30.0, settle_s=10.0, **EDGE),                         # type: ignore[arg-type]
    Profile("still", "still room of 30, one viewer, good link", still=True, sender=False,
            move_s=20.0, settle_s=0.0),
)}
