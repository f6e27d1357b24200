"""The soak's fault scenarios with real hub processes, at small sizes (scripts/soak runs the
long variants): SIGKILL and restart, a stopped reader, dead peers, idle connections and the cap."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.timeout(400)      # ~2 minutes alone (idle viewers too now); more on a loaded CI
def test_soak_quick_meets_every_check_but_size() -> None:
    r = subprocess.run([sys.executable, "-m", "benchmarks.soak", "--quick", "--no-write"],
                       capture_output=True, text=True, timeout=400, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = [line for line in r.stdout.splitlines() if line.startswith("| ") and "---" not in line]
    assert len(rows) >= 14
    missed = [row for row in rows if row.endswith("| **no** |")]
    # The quick run throws 5000 frames, not 100k: that row alone may say no.
    assert all("frames thrown" in row for row in missed), missed
