"""The lecture bench's figures and its section: pure functions of the children's logs.

Times are ``time.monotonic()`` seconds; points are codes ``x << 8 | y`` of the quantised point
(``benchmarks.netlink.child``). ``benchmarks.lecture`` runs the load and calls these.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmarks.netlink import analyse
from benchmarks.report import git_rev, machine

GPRS_FACES = 12
GPRS_KBIT, GPRS_DELAY_S = 20.0, 0.5
TARGETS = {"cpu": 1.0, "p99_ms": 150.0, "kib": 20.0, "gprs_bps": 1000.0, "stale_s": 2.0,
           "summary_s": 2.0}


@dataclass(frozen=True)
class Load:
    senders: int = 10_000
    viewers: int = 200
    faces: int = 30
    rate: float = 0.2            # changes a second per sender, on average
    scroll_s: float = 15.0       # a viewer pages every this many seconds, on average
    warm: float = 5.0            # after everyone is in, before the measurement
    seconds: float = 35.0        # from the start to the end (the measurement: seconds - warm)
    procs: int = 4               # sender processes
    hub_extra: tuple[str, ...] = ()


def _sends(files: list[tuple[int, str]]) -> tuple[np.ndarray, ...]:
    parts = [(np.load(f), hub) for hub, f in files]
    return tuple(np.concatenate(c) for c in zip(*(
        (d["send_pid"], d["send_q"], d["send_t"], np.full(len(d["send_t"]), hub))
        for d, hub in parts), strict=True))


def latencies(spid: np.ndarray, sq: np.ndarray, st: np.ndarray, rpid: np.ndarray,
              rq: np.ndarray, rt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point shown (``r*``), the latest send of that participant's point at or before
    it was shown; (latencies in s, the send's index; -1 where none matched)."""
    t_min = min(st.min(initial=0.0), rt.min(initial=0.0))
    skey = (spid.astype(np.int64) << 16) | sq
    scomp = skey << 31 | ((st - t_min) * 1e4).astype(np.int64)
    order = np.argsort(scomp, kind="stable")
    rkey = (rpid.astype(np.int64) << 16) | rq
    rcomp = rkey << 31 | ((rt - t_min) * 1e4).astype(np.int64)
    j = np.searchsorted(scomp[order], rcomp, side="right") - 1
    ok = (j >= 0) & (skey[order][np.maximum(j, 0)] == rkey)
    idx = np.where(ok, order[np.maximum(j, 0)], -1)
    return np.where(ok, rt - st[np.maximum(idx, 0)], np.nan), idx


def faces(load: Load, t0: float, sends: list[tuple[int, str]],
          seen: list[tuple[int, str]]) -> dict[str, Any]:
    spid, sq, st, shub = _sends(sends)
    lat: dict[str, list[np.ndarray]] = {"all": [], "same": [], "cross": []}
    per_viewer: list[float] = []
    errors: list[str] = []
    scrolls, closed, summary = 0, 0, np.zeros((0, 3))
    for hub, f in seen:
        d = np.load(f)
        meta = json.loads(str(d["meta"]))
        scrolls, closed, errors = scrolls + meta["scrolls"], closed + meta["closed"], \
            errors + meta["errors"]
        per_viewer += d["bytes_per_s"].tolist()
        if len(d["summary"]):
            summary = d["summary"]
        keep = d["seen_t"] >= t0 + load.warm
        ms, idx = latencies(spid, sq, st, d["seen_pid"][keep], d["seen_q"][keep],
                            d["seen_t"][keep])
        ms = ms * 1e3
        lat["all"].append(ms[idx >= 0])
        lat["same"].append(ms[(idx >= 0) & (shub[idx] == hub)])
        lat["cross"].append(ms[(idx >= 0) & (shub[idx] != hub)])
    out: dict[str, Any] = {"bytes_per_viewer": float(np.mean(per_viewer)), "scrolls": scrolls,
                           "closed": closed, "errors": errors[:3],
                           "sent_per_s": float(np.sum(st >= t0 + load.warm)
                                               / (load.seconds - load.warm))}
    for k, v in lat.items():
        a = np.concatenate(v) if v else np.zeros(0)
        out[f"p50_{k}"], out[f"p99_{k}"], out[f"n_{k}"] = (
            (float(np.percentile(a, 50)), float(np.percentile(a, 99)), len(a)) if len(a)
            else (float("nan"), float("nan"), 0))
    s = summary[summary[:, 0] >= t0 + load.warm] if len(summary) else summary
    out["teacher"] = {"interval": analyse.spread(np.diff(s[:, 0])) if len(s) > 1 else None,
                      "bytes": float(s[:, 1].mean()) if len(s) else float("nan"),
                      "participants": int(s[-1, 2]) if len(s) else 0}
    return out


def gprs_figures(load: Load, t0: float, sends: list[tuple[int, str]], d: Any,
                 down_bps: float) -> dict[str, Any]:
    spid, sq, st, _ = _sends(sends)
    n = d["table_n"]
    last = d["table_id"][len(d["table_id"]) - int(n[-1]):] if len(n) else np.zeros(0, np.int32)
    pids: list[int] = sorted({int(p) for p in last})
    mine = np.isin(spid, pids)
    hist = analyse.History(spid[mine], sq[mine], st[mine])
    stale = analyse.table_staleness(hist, [p for p in pids if p in hist.t], d["table_t"], n,
                                    d["table_id"], d["table_q"], t0 + load.warm,
                                    t0 + load.seconds)
    s = d["summary"]
    s = s[s[:, 0] >= t0 + load.warm] if len(s) else s
    return {"down_bps": down_bps, "faces": len(pids), "staleness": analyse.spread(stale),
            "summary": analyse.spread(np.diff(s[:, 0])) if len(s) > 1 else None,
            "closed": bool(json.loads(str(d["meta"]))["closed"])}


def _ms(v: float) -> str:
    return "-" if v != v else f"{v:.0f}"


def _spread(v: tuple[float, float, float] | None, unit: str = "s") -> str:
    return "-" if v is None else f"{v[0]:.2f} / {v[1]:.2f} / {v[2]:.2f} {unit}"


def _ticks(r: dict[str, Any]) -> str:
    return " / ".join(f"{n:.1f} ({ms:.1f} ms, {100 * slow:.0f} %)" for n, ms, slow in zip(
        r.get("ticks_per_s", []), r.get("tick_ms", []), r.get("slow_ticks", []), strict=True))


def section(load: Load, one: dict[str, Any] | None, two: dict[str, Any] | None,
            cost: dict[str, float], seconds: float, quick: bool) -> str:
    lines = [
        "## A lecture of 10,000: subscriptions and the summary" + (" (quick run)" if quick
                                                                  else ""), "",
        f"`python -m benchmarks.lecture` ({seconds:.0f} s; {machine()}; commit {git_rev()}). "
        f"One room of {load.senders:,} senders (raw websocket clients in {load.procs} "
        f"processes, each wandering in bursts of 4 changes 0.25 s apart, {load.rate} changes "
        f"a second on average), {load.viewers} viewers each subscribed to a window of "
        f"{load.faces} seats (paging up or down every {load.scroll_s:.0f} s on average) and "
        "one teacher's overview (subscribed to nothing: SUMMARY only). Each hub is a process "
        "of its own: its CPU over the last "
        f"{load.seconds - load.warm:.0f} s from /proc (the load generator shares the machine's "
        "cores), its memory the RSS it grew by while everyone joined, per connection. Latency: "
        "a sender's write to the viewer's read of a change of a face the viewer shows. Bytes: "
        "what a viewer reads a second, websocket headers included. Ticks: the hub's own "
        "/metrics (20 a second configured; a tick's work is its duration, a late tick with "
        "short durations is a hub waiting for a core). Machine load: the 1-minute load average "
        "at the end (the machine's other users included)"
        + ("; on this shared machine the hubs ran at nice -10 and the viewers' processes at -5 "
           "(the senders at 0), so that the hub's figures are its own, not the run queue's"
           if (one or two or {}).get("niced") else "") + ".", "",
        "| hubs | hub CPU (of a core) | memory per connection | subscribed faces p50 / p99 "
        "| bytes per viewer per s | changes sent per s | teacher's SUMMARY every (p50 / p95 "
        "/ max) | hub ticks a second (mean tick, ticks over 25 ms) | machine load |",
        "|---|---|---|---|---|---|---|---|---|"]
    for name, r in (("1 hub", one), ("2 hubs, Redis Cluster (3 masters)", two)):
        if r is None:
            continue
        lat = f"{_ms(r['p50_all'])} / {_ms(r['p99_all'])} ms"
        if len(r["cpu"]) > 1:
            lat += (f" (same hub {_ms(r['p50_same'])} / {_ms(r['p99_same'])}, across hubs "
                    f"{_ms(r['p50_cross'])} / {_ms(r['p99_cross'])})")
        cpu = " + ".join(f"{c:.2f}" for c in r["cpu"])
        if len(r["cpu"]) > 1:
            cpu += f" (Redis {r['redis_cpu']:.2f})"
        lines.append(f"| {name} | {cpu} | "
                     f"{' / '.join(f'{k:.1f} KiB' for k in r['kib_per_conn'])} | {lat} | "
                     f"{r['bytes_per_viewer']:.0f} | {r['sent_per_s']:.0f} | "
                     f"{_spread(r['teacher']['interval'])} | {_ticks(r)} | "
                     f"{r.get('load', float('nan')):.1f} |")
    lines += ["", f"The summary, as the hub computes it (`Subscriptions.summary` on a room of "
              f"{load.senders:,}, here): {cost['ms']:.1f} ms of CPU a computation, at most once a "
              f"second per room on each hub that shows it ({cost['ms'] / 10:.2f} % of a core), "
              f"{cost['bytes']:.0f} bytes, encoded once for all its viewers. The room's whole "
              f"tick on the same code path (`Room.tick`, pure: no sockets), {load.viewers} "
              f"windows of {load.faces}, the teacher and a tick's share of the changes: "
              f"{cost['tick_ms']:.1f} ms of CPU a tick; what a hub spends besides is its "
              "sockets (every point read, every frame and each sender's STATUS a second "
              "written)."]
    g = one.get("gprs") if one else None
    if g:
        lines += ["", f"A viewer on GPRS ({GPRS_KBIT:.0f} kbit/s both ways, "
                  f"{GPRS_DELAY_S * 1e3:.0f} ms each way) showing {g['faces']} faces of the "
                  "room, on the single hub:", "",
                  "| down (IP bytes/s) | staleness of its faces p50 / p95 / max | SUMMARY every "
                  "p50 / p95 / max |", "|---|---|---|",
                  f"| {g['down_bps']:.0f} | {_spread(g['staleness'])} | {_spread(g['summary'])} |"]
    elif one is not None:
        lines += ["", "The GPRS viewer was not run (it needs root: network namespaces)."]
    lines += ["", "Targets (issue 30): " + "; ".join(targets(one, two))]
    return "\n".join(lines)


def targets(one: dict[str, Any] | None, two: dict[str, Any] | None) -> list[str]:
    out = []

    def say(what: str, ok: bool) -> None:
        out.append(f"{what}: {'met' if ok else 'NOT met'}")
    if one:
        say(f"one hub <= {TARGETS['cpu']:.0f} core", one["cpu"][0] <= TARGETS["cpu"])
        say(f"p99 <= {TARGETS['p99_ms']:.0f} ms", one["p99_all"] <= TARGETS["p99_ms"])
        say(f"<= {TARGETS['kib']:.0f} KiB per connection",
            one["kib_per_conn"][0] <= TARGETS["kib"])
        g = one.get("gprs")
        if g:
            say("GPRS <= 1 KB/s", g["down_bps"] <= TARGETS["gprs_bps"])
            say("staleness p95 <= 2 s", g["staleness"] is not None
                and g["staleness"][1] <= TARGETS["stale_s"])
            say("summary at least every 2 s", g["summary"] is not None
                and g["summary"][2] <= TARGETS["summary_s"])
    if two:
        say("2 hubs: p99 <= 150 ms across hubs", two["p99_cross"] <= TARGETS["p99_ms"])
    return out
