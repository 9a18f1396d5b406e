"""trackstamp: track-based self-supervised classification of dynamic obstacles (Katz et al.)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("trackstamp")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = ["__version__"]
