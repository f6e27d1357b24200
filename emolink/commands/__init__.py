"""Subcommands of ``emolink``: each module has ``register(sub)`` adding its parser."""

from __future__ import annotations

from typing import Any

from . import (
    class_cmds,
    demo_cmds,
    model_cmds,
    record_cmds,
    study_cmds,
    token_cmds,
    view_cmds,
    wire_cmds,
)
from .args import SubParsers

MODULES: list[Any] = [model_cmds, wire_cmds, token_cmds, view_cmds, demo_cmds, record_cmds,
                      class_cmds, study_cmds]


def register_all(sub: SubParsers) -> None:
    for module in MODULES:
        module.register(sub)
