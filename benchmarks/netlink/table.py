"""The "Poor links" section of BENCHMARKS.md from a list of results."""

from __future__ import annotations

from .bench import Result, Side
from .netns import ETHERNET_HEADER


def _ms(v: tuple[float, float, float] | None) -> str:
    return "—" if v is None else "/".join(f"{x * 1e3:.0f}" for x in v) + " ms"


def _s(v: tuple[float, float, float] | None) -> str:
    return "—" if v is None else f"{v[1]:.1f} / {v[2]:.1f} s"


def _opt(vals: list[float | None]) -> str:
    return ", ".join("never" if v is None else f"{v:.1f} s" for v in vals) or "—"


def _ids(side: Side) -> str:
    if not side.ids:
        return "—"
    return "yes" if len(side.ids) == 1 else "**no** (" + " → ".join(map(str, side.ids)) + ")"


def row(r: Result, side: Side, who: str) -> str:
    p = r.profile
    conv = f"{side.converged[0]}/{side.converged[1]}"
    if side.converged_after is not None:
        conv += f" ({side.converged_after:.1f} s)"
    stall = "—"
    if p.stalls:
        stall = f"noticed {_opt(side.noticed)}; back {_opt(side.back)}"
        if side.fresh:
            stall += f"; fresh point {_opt(side.fresh)}"
        if side.left:
            stall += f"; seen leaving {_opt(side.left)}"
    return (f"| {p.label} | {who} | {_ms(side.latency)} | {side.moves[0]}/{side.moves[1]} | "
            f"{_s(side.staleness)} | {conv} | {r.down_bps:,.0f} / {r.up_bps:,.0f} | "
            f"{r.frames_per_s:.1f} | {r.cuts} | "
            f"{side.reconnects} | {_ids(side)} | {stall} |")


def section(results: list[Result], where: str) -> str:
    lines = [
        "## Poor links (`scripts/netlink`)", "",
        "One run per row, against the hub as it is at this commit; " + where + ". The hub and "
        "a room of wandering senders (raw peers at 10 Hz, each sending only a changed point) "
        "run in one network namespace; the impaired client, the project's own `Receiver` and "
        "`Sender` beside each other, in another, joined by a veth pair. `tc tbf` shapes the "
        "rate on both ends of the pair, `iptables -m statistic` drops packets at random, "
        "iptables DROP rules added and removed on a schedule make stalls and tunnels, and an "
        "order-keeping TCP proxy in the client's namespace adds the one-way delay and jitter "
        "to each direction (the kernel here has no netem; the proxy terminates TCP, so the "
        "TCP leg over the veth sees the veth's round trip, not the added delay).", "",
        "Latency: a probe sender in the hub's namespace jumps to a new point every 0.5 s; "
        "the receiver row is the time from a jump to the impaired receiver showing it (moves "
        "shown/made: a jump superseded before it arrived is never shown); the sender row is "
        "the impaired sender's points (10 Hz while it wanders) to a viewer beside the hub. "
        "Staleness: ten times a second the receiver's table is compared with what every "
        "participant had sent; a participant whose latest point is shown is 0 s stale, "
        "otherwise as old as the first point the view has not shown (p95 / max over every "
        "participant and sample while the senders move). Converged: after the senders stop, "
        "participants whose last point the receiver's final table shows (the seconds after "
        "the stop at which it first showed all). IP B/s: the client's veth counters while "
        f"the senders move, Ethernet headers ({ETHERNET_HEADER} B a frame) taken off; down "
        "is everything the client's side received, up everything it sent, both clients and "
        "ACKs together. Frames/s: FRAMEs the receiver had a second while the senders "
        "move. Cuts: connections the hub ended, both clients together (the proxy's "
        "leg to the hub closed or reset while the client's leg was open; a client giving up "
        "on its own closes its leg first and is not counted). Id kept: the participant ids "
        "of the client's WELCOMEs over the run. Stalls: when the client noticed (left the "
        "joined state) after the stall began, when it was joined again after the link came "
        "back, and when the receiver was shown the probe's point as it was at the return; "
        "for the sender, when the viewer beside the hub saw it leave (the hub dropped it).",
        "",
        "| link (impaired side) | client | latency p50/p95/max | moves shown | staleness "
        "p95 / max | converged | IP B/s down / up | frames/s | cuts | reconnects | id kept | "
        "stalls |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|:---|:---|",
    ]
    for r in results:
        lines.append(row(r, r.receiver, "receiver"))
        if r.sender is not None:
            lines.append(row(r, r.sender, "sender"))
    leaves = [f"{r.profile.label}: {r.leaves_seen}" for r in results if r.leaves_seen]
    lines += ["", "Leaves seen by a viewer (the impaired sender leaving, at the observer; "
              "anyone leaving, at the impaired receiver): " + ("; ".join(leaves) or "none") + "."]
    notes = [f"{r.profile.label}: {n}" for r in results for n in r.notes]
    if notes:
        lines += ["", "Notes: " + "; ".join(notes) + "."]
    checks = targets({r.profile.name: r for r in results})
    if checks:
        lines += ["", "Issue 18's targets, from the rows above:", "",
                  "| target | measured | met |", "|---|---|:---|",
                  *(f"| {what} | {got} | {'yes' if ok else '**no**'} |"
                    for what, got, ok in checks)]
    return "\n".join(lines)


def _le(v: float | None, limit: float) -> bool:
    return v is not None and v <= limit


def targets(by: dict[str, Result]) -> list[tuple[str, str, bool]]:
    """(target, measured, met) for each of the issue's targets whose profile ran."""
    out: list[tuple[str, str, bool]] = []
    if (r := by.get("gprs300")) and (st := r.receiver.staleness):
        c = r.receiver.converged
        out += [("GPRS room of 300, receiver: staleness p95 <= 3 s, max <= 5 s",
                 f"{st[1]:.1f} s, {st[2]:.1f} s", st[1] <= 3 and st[2] <= 5),
                ("... 0 cuts, converges 302/302", f"{r.cuts} cuts, {c[0]}/{c[1]}",
                 r.cuts == 0 and c == (302, 302)),
                ("... <= 2.5 KB/s down with >= 1 frame a second (IP, ACKs up apart)",
                 f"{r.down_bps:,.0f} B/s down, {r.frames_per_s:.1f} frames/s, "
                 f"{r.up_bps:,.0f} B/s up", r.down_bps <= 2500 and r.frames_per_s >= 1)]
    if (r := by.get("edge300")) and (st := r.receiver.staleness):
        out.append(("EDGE room of 300, receiver: staleness p95 <= 1.5 s, 0 cuts",
                    f"{st[1]:.1f} s, {r.cuts} cuts", st[1] <= 1.5 and r.cuts == 0))
    if (r := by.get("gprs")) and (lat := r.receiver.latency):
        out.append(("GPRS room of 30, receiver: latency p95 within 10 % of the issue's 632 ms",
                    f"{lat[1] * 1e3:.0f} ms", lat[1] <= 0.632 * 1.1))
    if r := by.get("still"):
        out.append(("a still room costs a viewer <= 100 B/s each way (heartbeat included, "
                    "once the hub sends one)", f"{r.down_bps:.0f} B/s down, {r.up_bps:.0f} up",
                    r.down_bps <= 100 and r.up_bps <= 100))
    if (r := by.get("stall")) and r.sender is not None:
        sides = (r.receiver, r.sender)
        noticed = [s.noticed[0] for s in sides]
        back = [s.back[0] for s in sides]
        out += [("20 s stall: both clients notice within 5 s", _opt(noticed),
                 all(_le(v, 5.0) for v in noticed)),
                ("... both joined again within 2 s of the link's return", _opt(back),
                 all(_le(v, 2.0) for v in back)),
                ("... the sender keeps its id; no viewer sees it leave",
                 f"ids {r.sender.ids}, seen leaving {_opt(r.sender.left)}",
                 len(r.sender.ids) == 1 and r.sender.left[0] is None and not r.leaves_seen)]
    if r := by.get("tunnel"):
        fresh = r.receiver.fresh
        out.append(("5 s tunnel: nobody leaves; the fresh point <= 2 s after the link is back",
                    f"{r.leaves_seen} leaves; {_opt(fresh)}",
                    not r.leaves_seen and all(_le(v, 2.0) for v in fresh)))
    return out
