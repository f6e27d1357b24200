"""The JavaScript module (emolink/web/static/emolink.js) under Node's test runner against real
hubs (tests/node/*.test.mjs), and its type declarations under ``tsc --noEmit``. scripts/test
installs tests/node's packages (ws, typescript) with ``npm ci`` from its package-lock.json."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

NODE_TESTS = Path(__file__).resolve().parent / "node"


def node_run(*args: str, timeout: float) -> subprocess.CompletedProcess[str]:
    assert (NODE_TESTS / "node_modules" / "ws").is_dir(), \
        "tests/node has no node_modules: run npm ci --prefix tests/node"
    env = os.environ | {"EMOLINK_PYTHON": sys.executable}
    return subprocess.run(args, cwd=NODE_TESTS, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_the_module_in_node_against_a_real_hub() -> None:
    out = node_run("node", "--test", "--test-reporter=tap", ".", timeout=240)
    assert out.returncode == 0, out.stdout[-6000:] + out.stderr[-2000:]
    assert "# fail 0" in out.stdout
    assert "# pass " in out.stdout and "# pass 0" not in out.stdout
