"""The cluster section's tables and its reading of them: rows, targets, the core model.

Pure functions of measured ``Run``s (``benchmarks/cluster.py`` measures them).
"""

from __future__ import annotations

from benchmarks.cluster_load import Run

TICK_HZ = 20.0
CARRIED = 0.99                   # a load "carried": at least this share of updates delivered
SPREAD_ROOMS = 6                 # "rooms spread over shards": two rooms per master


HEADER = ("| configuration | rooms | senders | Hz | receivers | points sent/s | updates "
          "offered/s | updates delivered/s | delivered % | p50 ms | p99 ms | hub CPU % | "
          "Redis CPU % | Redis commands/s per hub | Redis bytes/s per hub | messages/s to a "
          "room per hub | updates per hub CPU-second |")
RULE = "|---|" + "---:|" * 16


def row(r: Run) -> str:
    cmds, nbytes = r.redis_per_hub() if r.hubs and r.redis_cmds else (float("nan"),) * 2
    pub = f"{r.max_published_per_s:.1f}" if r.published else "-"
    redis = "- | -" if not r.redis_cmds else f"{cmds:,.0f} | {nbytes:,.0f}"
    rcpu = f"{100 * r.redis_cpu_s / r.seconds:.0f}" if r.redis_cmds else "-"
    return (f"| {r.name} | {r.rooms} | {r.senders} | {r.rate:g} | {r.receivers} | "
            f"{r.points_per_s:,.0f} | {r.offered_per_s:,.0f} | {r.delivered_per_s:,.0f} | "
            f"{100 * r.carried:.1f} | {r.p50_ms:.1f} | {r.p99_ms:.1f} | "
            f"{r.hub_cpu_percent:.0f} | {rcpu} | {redis} | {pub} | {r.per_cpu_second:,.0f} |")


def targets(runs: dict[str, Run]) -> list[str]:
    ok = lambda c: "yes" if c else "**no**"  # noqa: E731
    mem, one, c_one = runs["mem"], runs["one"], runs["c_one"]
    both = all(r.carried >= CARRIED for r in (mem, one, c_one))
    pair_one = mem.carried >= CARRIED and one.carried >= CARRIED
    pair_c = mem.carried >= CARRIED and c_one.carried >= CARRIED
    ratio = one.delivered_per_s / max(mem.delivered_per_s, 1e-9)
    eff = c_one.per_cpu_second / max(mem.per_cpu_second, 1e-9)
    pubs = [(r.name, r.rooms, r.senders, r.max_published_per_s)
            for r in (runs["two_few"], runs["two"], runs["c_two"], runs["c_spread"])]
    cross = [runs["two"], runs["c_two"], runs["c_spread"]]
    carried = f"{100 * min(r.carried for r in (mem, one, c_one)):.1f}%"
    return [
        "| target | measured | met |", "|---|---:|:---|",
        f"| the comparison load is carried by every side (delivered >= {100 * CARRIED:.0f}% "
        f"of offered) | lowest {carried} | {ok(both)} |",
        f"| 1 hub on Redis within 25% of 1 hub in memory (updates delivered/s), at that load "
        f"| {100 * ratio:.0f}% ({one.delivered_per_s:,.0f} vs {mem.delivered_per_s:,.0f}/s) "
        f"| {ok(pair_one and ratio >= 0.75)} |",
        f"| 1 hub on Redis Cluster >= 90% of 1 hub in memory in updates per hub CPU-second, "
        f"at that load | {100 * eff:.0f}% ({c_one.per_cpu_second:,.0f} vs "
        f"{mem.per_cpu_second:,.0f}) | {ok(pair_c and eff >= 0.90)} |",
        "| Redis messages per hub per room <= tick rate "
        f"({TICK_HZ:g}/s), whatever the number of senders | "
        + ", ".join(f"{p:.1f}/s ({n}, {rooms} room{'s' if rooms > 1 else ''}, {s} senders)"
                    for n, rooms, s, p in pubs) + " | "
        f"{ok(all(0 < p <= TICK_HZ * 1.02 for *_, p in pubs))} |",
        *(f"| cross-hub p99 <= 150 ms at 20k points/s, all delivered: {r.name}, "
          f"{r.rooms} room{'s' if r.rooms > 1 else ''} | p99 {r.p99_ms:.1f} ms at "
          f"{r.points_per_s:,.0f} points/s, {100 * r.carried:.1f}% delivered | "
          f"{ok(r.p99_ms <= 150 and r.points_per_s >= 20000 * 0.98 and r.carried >= CARRIED)}"
          " |" for r in cross),
    ]


def one_more_core(runs: dict[str, Run]) -> list[str]:
    """What another core buys, from CPU per point and per update (this machine cannot show
    it: its second core runs the generator)."""
    c_one, c_two, spread = runs["c_one"], runs["c_two"], runs["c_spread"]
    per_update_us = 1e6 / max(c_one.per_cpu_second, 1e-9)
    sender_cpu, viewer_cpu = (c_two.hub_cpu_each + [0.0, 0.0])[:2]
    per_point_us = 1e6 * sender_cpu / max(c_two.points_per_s * c_two.seconds, 1e-9)
    per_remote_us = 1e6 * viewer_cpu / max(c_two.delivered_per_s * c_two.seconds, 1e-9)
    redis_per_hub = 100 * c_two.redis_cpu_s / c_two.seconds / max(c_two.hubs, 1)
    redis_spread = 100 * spread.redis_cpu_s / spread.seconds / max(spread.hubs, 1)
    return [
        "### What one more core buys (a model, from the rows above)", "",
        "This machine cannot show it (its second core runs the generator), so here is the "
        "model the rows give. A hub's CPU goes to two things: points in from its senders, "
        "and frames out to its viewers; what it sends Redis is one pipeline per room per "
        "tick, whatever the number of senders. In the 2-worker Redis Cluster row the "
        f"senders' worker spent about {per_point_us:.1f} us per point received (and "
        "published), the viewers' worker about "
        f"{per_remote_us:.1f} us per update delivered (remote messages applied included); "
        f"one hub alone on the cluster, {per_update_us:.1f} us per delivered update with "
        "its own senders. So one more core, running one more worker behind the same port, "
        f"carries about {1e6 / max(per_point_us, 1e-9):,.0f} more points/s of senders, or "
        f"about {1e6 / max(per_remote_us, 1e-9):,.0f} more updates/s to viewers, as long "
        f"as Redis keeps up: each hub cost Redis about {redis_per_hub:.1f}% of a core at "
        f"{c_two.points_per_s:,.0f} points/s in one room, and {redis_spread:.1f}% with "
        f"{SPREAD_ROOMS} rooms spread over three masters. Redis's cost grows with rooms "
        "and ticks, not with viewers, and a cluster spreads rooms over its masters (a "
        "room's traffic stays on its shard), so one more master takes its share of the "
        "rooms.",
    ]
