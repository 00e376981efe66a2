"""Silence what native code writes straight to the process's stdout and stderr."""

from __future__ import annotations

import contextlib
import os
import sys

__all__ = ["quiet_native_output"]


@contextlib.contextmanager
def quiet_native_output():
    """Point file descriptors 1 and 2 at /dev/null while the block runs."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no real descriptors (embedded interpreters): nothing to silence
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)
