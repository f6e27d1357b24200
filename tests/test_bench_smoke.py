"""The benchmark scripts run end to end (a quick smoke run; the real figures are in
BENCHMARKS.md, written by scripts/bench, never by tests)."""

from __future__ import annotations

import subprocess
import sys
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


@pytest.mark.bench             # half a minute: a room of 400 raw senders and the grid page
@pytest.mark.timeout(240)
def test_weak_laptop_one_row_keeps_the_others(tmp_path: Path) -> None:
    """``--only lecture --write`` writes the lecture row (measured) into the weak-laptop section
    and keeps the other rows and the machine line as they were."""
    out = tmp_path / "bench.md"
    old = ["## Browser on a weak laptop", "", "Machine: the old one.", "",
           "| page | 4x busy (all tasks) | 4x draws/s | 4x target met |",
           "|---|---:|---:|---|",
           "| grid, 300 moving | 15.9% (36%) | 20.1 / 0.0 | yes (<= 25% busy) |"]
    out.write_text("# B\n\n<!-- weak-laptop:begin -->\n" + "\n".join(old) +
                   "\n<!-- weak-laptop:end -->\n<!-- next:begin -->\nkept\n<!-- next:end -->\n")
    r = subprocess.run([sys.executable, "-m", "benchmarks.weak_laptop", "--only", "lecture",
                        "--lecture-senders", "400", "--rates", "4", "--seconds", "1",
                        "--settle", "1", "--write", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=200)
    assert r.returncode == 0, r.stderr[-2000:]
    text = out.read_text()
    assert "Machine: the old one." in text and old[-1] in text and "kept" in text
    cells = _row(text, "| grid + overview, 400 moving (summary) |")
    assert len(cells) == 3 and _number(cells[0].replace("%", " ")), cells
    assert "of all tasks" in cells[2], cells
    assert "- *grid + overview, 400 moving (summary)*:" in text
    assert text.index("| grid, 300 moving |") < text.index("| grid + overview, 400 moving")
