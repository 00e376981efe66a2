"""viapoint: robot trajectory planning as optimisation.

The packages are ``viapoint.env`` (the problem and the gymnasium environment),
``viapoint.optimizers``, ``viapoint.experiments`` and ``viapoint.service``.
Importing ``viapoint`` registers the gymnasium ids (``viapoint/…``), so
``gymnasium.make("viapoint:viapoint/TwoLinkPlanar-v0")`` works from a bare interpreter.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("viapoint")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+local"

from viapoint.env.envs.registration import register_envs

register_envs()

__all__ = ["__version__"]
