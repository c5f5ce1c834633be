"""A training run killed at a given step, as the resume tests need it."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class Crash(Exception):
    """What ``crash_at``'s callback raises: the run dies there, after its last checkpoint."""


def crash_at(step: int) -> Callable[[int, dict[str, Any]], None]:
    """A training ``callback`` that raises ``Crash`` at the metrics row of ``step``."""
    def callback(at: int, row: dict[str, Any]) -> None:
        if at == step:
            raise Crash
    return callback
