"""The shipped SAC experts: where each policy and its card lie in ``assets/experts/``, and loading them.

``assets/experts/<env>.pt`` is the policy and ``assets/experts/<env>.json`` its card (how it was trained
and how well it does on evaluation seeds that training never saw). Training an expert and writing its
card are ``dacairl.learners.expert``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dacairl.envs import env_info
from dacairl.policy import load_policy

ASSETS = Path(__file__).resolve().parent.parent / "assets"
EXPERTS_DIR = ASSETS / "experts"
#: Expert cards evaluate on seeds 20_000_000 + i: disjoint from training (below 10_000_000)
#: and from the evaluations used to pick the best checkpoint (10_000_000 + i).
CARD_SEED_BASE = 20_000_000


def expert_path(env_id: str) -> Path:
    """Where the shipped expert policy of ``env_id`` lies: ``assets/experts/<env>.pt``."""
    env_info(env_id)
    return EXPERTS_DIR / f"{env_id}.pt"


def card_path(env_id: str) -> Path:
    """Where the card of the shipped expert of ``env_id`` lies: ``assets/experts/<env>.json``."""
    return expert_path(env_id).with_suffix(".json")


def safe_json(path: Path) -> dict[str, Any]:
    """The JSON object in ``path``, or {} if it is missing or unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}


def load_expert(env_id: str):
    """The shipped expert policy of ``env_id`` (``assets/experts/<env>.pt``)."""
    path = expert_path(env_id)
    if not path.exists():
        raise FileNotFoundError(
            f"no shipped expert for {env_id} at {path}; train one with "
            f"`python -m dacairl expert train --env {env_id}`"
        )
    return load_policy(path)


def load_card(env_id: str) -> dict[str, Any]:
    """The card of the shipped expert of ``env_id`` (``assets/experts/<env>.json``)."""
    path = card_path(env_id)
    if not path.exists():
        raise FileNotFoundError(f"no expert card for {env_id} at {path}")
    return safe_json(path)


__all__ = ["EXPERTS_DIR", "CARD_SEED_BASE", "expert_path", "card_path", "load_expert", "load_card"]
