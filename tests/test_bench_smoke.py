"""The benchmark scripts run end to end (a quick smoke run; the real figures are in
BENCHMARKS.md, written by scripts/bench, never by tests)."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_bench_quick_writes_every_section(tmp_path: Path) -> None:
    out = tmp_path / "bench.md"
    r = subprocess.run([str(ROOT / "scripts" / "bench"), "--quick", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    text = out.read_text()
    for heading in ("## Bandwidth", "## Hub capacity", "## Receiver cost: the model",
                    "## Rendering", "## Rendering in the browser", "## Viewer CPU",
                    "## Recording size"):
        assert heading in text
    # Figures were measured, not left empty: every table row has numbers.
    assert "| emolink (quantised point" in text and "| batched | 100 |" in text
    assert "| 5 | still |" in text and "| 30 | 3 move each second |" in text
    assert "| per-update | 100 |" in text and "| 10000 |" in text and "| 16 |" in text
    assert "webgl: " in text and "| 1000 | " in text
