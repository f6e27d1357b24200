"""Subcommands of ``emolink``: each module has ``register(sub)`` adding its parser."""

from __future__ import annotations

import argparse
from typing import Any

from . import demo_cmds, model_cmds, record_cmds, view_cmds, wire_cmds

MODULES: list[Any] = [model_cmds, wire_cmds, view_cmds, demo_cmds, record_cmds]


def register_all(sub: argparse._SubParsersAction[Any]) -> None:
    for module in MODULES:
        module.register(sub)
