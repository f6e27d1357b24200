"""The JavaScript module (emolink/web/static/emolink.js) under Node's test runner against real
hubs (tests/node/*.test.mjs), and its type declarations under ``tsc --noEmit``. scripts/test
installs tests/node's packages (ws, typescript) with ``npm ci`` from its package-lock.json."""

from __future__ import annotations

import json
import os
import shutil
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


def test_the_module_folder_packs_for_npm_as_it_is() -> None:
    static = NODE_TESTS.parent.parent / "emolink" / "web" / "static"
    npm = shutil.which("npm")
    assert npm is not None, "npm is needed (scripts/test installs it)"
    out = subprocess.run([npm, "pack", "--dry-run", "--json"], cwd=static, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    (pack,) = json.loads(out.stdout)
    files = {f["path"] for f in pack["files"]}
    want = set(json.loads((static / "package.json").read_text())["files"]) | {"package.json"}
    assert files == want
    assert pack["name"] == "emolink" and not any(f.endswith(".html") for f in files)
