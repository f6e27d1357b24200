"""The lecture bench (benchmarks/lecture.py): its latency matching on hand-made logs, and a quick
run end to end (marked bench, as tests/test_bench_smoke.py: scripts/bench runs it, scripts/test
does not; the real figures are in BENCHMARKS.md, written by the bench itself)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks.lecture_report import latencies

ROOT = Path(__file__).resolve().parent.parent


def test_a_shown_point_matches_the_latest_send_of_it_before_it_was_shown() -> None:
    # Participant 7 sent point 100 at 1.0, 200 at 2.0, 100 again at 3.0; participant 8 sent
    # 100 at 1.5. Shown: 7's 100 at 1.1 and at 3.05, 7's 200 at 2.2, 8's 100 at 1.6, and 7's
    # 300 (never sent: no match) at 4.0.
    spid = np.array([7, 7, 7, 8])
    sq = np.array([100, 200, 100, 100])
    st = np.array([1.0, 2.0, 3.0, 1.5])
    lat, idx = latencies(spid, sq, st, np.array([7, 7, 7, 8, 7]),
                         np.array([100, 100, 200, 100, 300]),
                         np.array([1.1, 3.05, 2.2, 1.6, 4.0]))
    assert idx.tolist() == [0, 2, 1, 3, -1]
    assert np.allclose(lat[:4], [0.1, 0.05, 0.2, 0.1], atol=1e-3) and np.isnan(lat[4])


@pytest.mark.bench             # about a minute: a room of 400 on one hub and on two
@pytest.mark.timeout(300)
def test_lecture_quick_writes_its_section(tmp_path: Path) -> None:
    out = tmp_path / "bench.md"
    r = subprocess.run([sys.executable, "-m", "benchmarks.lecture", "--quick", "--out",
                        str(out)], cwd=ROOT, capture_output=True, text=True, timeout=280)
    assert r.returncode == 0, r.stderr[-3000:]
    text = out.read_text()
    assert "## A lecture of 10,000" in text and "<!-- lecture:begin -->" in text
    for row in ("| 1 hub |", "| 2 hubs, Redis Cluster"):
        line = next(ln for ln in text.splitlines() if ln.startswith(row))
        cells = [c.strip() for c in line.strip("|").split("|")[1:]]
        assert all(c and c[0].isdigit() for c in cells), (row, cells)
    assert "A viewer on GPRS" in text            # needs root, as tests/test_netlink.py
    assert "Targets (issue 30):" in text        # met or not: speed is the bench's to say
