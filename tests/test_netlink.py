"""Two poor links of issue 18 as real tests: network namespaces, a veth pair, tc and iptables.

Each runs one profile of ``benchmarks/netlink`` (about a minute) and asserts the issue's targets.
They need root (namespaces, tc, iptables): without it they fail and say why, never skip.
"""

from __future__ import annotations

import pytest

from benchmarks.netlink.bench import Result, run_profile
from benchmarks.netlink.netns import NetnsError
from benchmarks.netlink.profiles import PROFILES
from benchmarks.netlink.table import row

# The namespaces have fixed names: these run one after the other, in one test process.
pytestmark = pytest.mark.xdist_group("netns")


def run(name: str) -> Result:
    try:
        return run_profile(PROFILES[name])
    except NetnsError as exc:
        pytest.fail(f"the poor-link bench cannot make its namespaces: {exc}")


def figures(r: Result) -> str:
    rows = [row(r, r.receiver, "receiver")]
    if r.sender is not None:
        rows.append(row(r, r.sender, "sender"))
    return "\n" + "\n".join(rows) + f"\nleaves seen: {r.leaves_seen}; notes: {r.notes}"


@pytest.mark.timeout(150)
def test_gprs_receiver_of_a_room_of_300_keeps_up() -> None:
    r = run("gprs300")
    side = r.receiver
    assert side.staleness is not None, figures(r)
    problems = []
    if side.staleness[1] > 3.0:
        problems.append(f"p95 staleness {side.staleness[1]:.1f} s > 3 s")
    if side.staleness[2] > 5.0:
        problems.append(f"max staleness {side.staleness[2]:.1f} s > 5 s")
    if r.cuts:
        problems.append(f"{r.cuts} cuts")
    if side.converged != (302, 302):
        problems.append(f"converged {side.converged[0]}/{side.converged[1]}, not 302/302")
    assert not problems, "; ".join(problems) + figures(r)


@pytest.mark.timeout(150)
def test_a_20_s_stall_is_noticed_survived_and_keeps_the_face() -> None:
    r = run("stall")
    assert r.sender is not None
    problems = []
    for who, side in (("receiver", r.receiver), ("sender", r.sender)):
        noticed, back = side.noticed[0], side.back[0]
        if noticed is None or noticed > 5.0:
            problems.append(f"{who} noticed the stall {_s(noticed)} after it began (> 5 s)")
        if back is None or back > 2.0:
            problems.append(f"{who} joined again {_s(back)} after the link's return (> 2 s)")
        if len(side.ids) > 1:
            problems.append(f"{who} changed its participant id: {side.ids}")
    if r.sender.left[0] is not None:
        problems.append(f"a viewer saw the sender leave {r.sender.left[0]:.1f} s into the stall")
    if r.leaves_seen:
        problems.append(f"{r.leaves_seen} leaves seen")
    assert not problems, "; ".join(problems) + figures(r)


def _s(v: float | None) -> str:
    return "never" if v is None else f"{v:.1f} s"
