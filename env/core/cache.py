"""Numba's cache keyed to every source of the kernels, not to each kernel's own file.

Numba takes a cached function as fresh while its own file is unchanged, and a kernel inlines
the functions it calls from other files: after an edit of ``distance.py`` the kernels of
``evaluate.py`` would run the old code from the cache, silently.  So the kernels cache in a
directory named by a digest of all of this package's sources.  ``NUMBA_CACHE_DIR``, where
set, is the user's choice and is left alone; where the directory cannot be written, numba
falls back to its own places.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = ["key_cache_to_sources", "sources_digest"]


def key_cache_to_sources(sources: Path = Path(__file__).parent) -> None:
    """Point numba's cache at ``__pycache__/numba-<digest of sources/*.py>`` (before the kernels
    are decorated: numba reads the setting there)."""
    from numba import config

    if config.CACHE_DIR:
        return
    config.CACHE_DIR = str(sources / "__pycache__" / f"numba-{sources_digest(sources)}")


def sources_digest(sources: Path) -> str:
    """A digest of the names and contents of the ``*.py`` files in ``sources``."""
    digest = hashlib.sha256()
    for path in sorted(sources.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]
