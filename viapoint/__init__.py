"""viapoint: robot trajectory planning as optimisation (CLI and version)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("viapoint")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+local"

__all__ = ["__version__"]
