"""meshcat's own server for ``viapoint view``: a child process on loopback ports that serves the
viewer's files and takes the scene over ZeroMQ, killed when the block ends or its parent dies.

meshcat can start the server itself, but in a session of its own that outlives a killed
parent; this starts the same module tied to its parent instead.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING

from viapoint.optimizers.pool import die_with_parent

if TYPE_CHECKING:
    import meshcat

__all__ = ["served"]

@contextlib.contextmanager
def served(commands: list) -> Iterator[meshcat.Visualizer]:
    """Start meshcat's server, send it ``commands`` (``view3d.scene_commands``) and yield the
    visualizer (``.url()`` is the page) while the block runs; the server is stopped after."""
    import meshcat
    from meshcat.servers.zmqserver import match_zmq_url

    process = subprocess.Popen([sys.executable, "-u", "-m", "meshcat.servers.zmqserver"],
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, preexec_fn=die_with_parent)
    try:
        lines = [process.stdout.readline().decode(errors="replace") for _ in range(2)]
        if process.poll() is not None or "zmq_url" not in lines[0]:
            raise RuntimeError(f"meshcat's server did not start (exit code {process.poll()}): {''.join(lines)!r}")
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints where it listens
            visualizer = meshcat.Visualizer(zmq_url=match_zmq_url(lines[0].strip()))
        for command in commands:
            visualizer.window.send(command)
        yield visualizer
    finally:
        process.kill()
        process.wait()
