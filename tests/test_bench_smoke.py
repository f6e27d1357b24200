"""The benchmark scripts run end to end (a quick smoke run; the real figures are in
BENCHMARKS.md, written by scripts/bench, never by tests)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.bench             # two minutes: scripts/bench runs it, scripts/test does not
@pytest.mark.timeout(360)      # every section once, the Redis Cluster rows included
def test_bench_quick_writes_every_section(tmp_path: Path) -> None:
    out = tmp_path / "bench.md"
    r = subprocess.run([str(ROOT / "scripts" / "bench"), "--quick", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    text = out.read_text()
    for heading in ("## Bandwidth", "## Hub capacity", "## Cluster: hubs on Redis",
                    "### The peer: a relay written with Node's `ws`",
                    "## Receiver cost: the model",
                    "## Rendering", "## Rendering in the browser", "## Viewer CPU",
                    "## Browser on a weak laptop",
                    "## Recording size"):
        assert heading in text
    # Figures were measured, not left empty: every table row has numbers.
    assert "| emolink (quantised point" in text and "| batched | 100 |" in text
    assert "| 5 | still |" in text and "| 30 | 3 move each second |" in text
    assert "| per-update | 100 |" in text and "| 10000 |" in text and "| 16 |" in text
    assert "webgl: " in text and "| 1000 | " in text
    # The cluster rows, the peer's and the bandwidth table's IP columns hold numbers.
    for row in ("| 1 hub, in memory |", "| 1 hub, Redis |", "| 2 workers, Redis |",
                "| emolink hub, in memory |", "| Node ws relay, each point at once |"):
        cells = _row(text, row)
        assert cells and all(c == "-" or _number(c) for c in cells), (row, cells)
    cells = _row(text, "| emolink (quantised point")
    assert len(cells) == 8 and all(_number(c) for c in cells[-3:]), cells
    assert "Redis messages per hub per room <= tick rate" in text
    assert "cross-hub p99 <= 150 ms" in text and "within 25% of 1 hub in memory" in text


def _row(text: str, start: str) -> list[str]:
    """The cells after the first of a table row that starts with ``start``."""
    line = next((ln for ln in text.splitlines() if ln.startswith(start)), "")
    return [c.strip() for c in line.strip().strip("|").split("|")[1:]]


def _number(cell: str) -> bool:
    word = cell.split()[0].replace(",", "") if cell.split() else ""
    try:
        return float(word) == float(word)       # not NaN
    except ValueError:
        return False
