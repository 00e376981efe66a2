"""Seeds from names: the same wherever and whenever they are made."""

from __future__ import annotations

import hashlib

__all__ = ["stable_seed"]


def stable_seed(text: str) -> int:
    """A seed from a name that does not change between runs (``hash`` of a str does)."""
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")
