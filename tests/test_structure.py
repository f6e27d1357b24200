"""The hub's code stays small enough to read: no function in emolink/hub over 60 lines."""

from __future__ import annotations

import ast
from pathlib import Path

MAX_FUNCTION_LINES = 60


def test_no_function_in_the_hub_is_over_60_lines() -> None:
    root = Path(__file__).resolve().parents[1] / "emolink" / "hub"
    long = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = (node.end_lineno or node.lineno) - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(root)}:{node.lineno} {node.name} ({lines})")
    assert not long, long
