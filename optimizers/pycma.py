"""pycma, imported without the plotting and statistics modules its package loads eagerly.

``import cma`` imports matplotlib's pyplot (for ``cma.s``) and scipy.stats (for its
surrogate models): 1.2 s of a command's start-up, for parts viapoint never calls
(``CMAEvolutionStrategy`` needs neither).  pycma guards both imports and falls back
when they fail; so they are made to fail while the package loads, and only then.
Modules someone has imported already are left as they are.
"""

from __future__ import annotations

import sys
import warnings

__all__ = ["cma"]

#: What pycma imports at load time but uses only for plotting and surrogate models.
DEFERRED = ("matplotlib", "matplotlib.pyplot", "scipy.stats")


def _import_cma():
    if "cma" in sys.modules:
        return sys.modules["cma"]
    blocked = [name for name in DEFERRED if name not in sys.modules]
    for name in blocked:
        sys.modules[name] = None  # an import of it raises ImportError
    try:
        with warnings.catch_warnings():  # "could not import matplotlib.pyplot ..."
            warnings.simplefilter("ignore")
            import cma
    finally:
        for name in blocked:
            if sys.modules.get(name) is None:
                del sys.modules[name]
    return cma


cma = _import_cma()
