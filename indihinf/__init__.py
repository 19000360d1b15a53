"""indihinf: INDI + H-infinity multirotor flight control, from flight logs to verified controllers."""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("indihinf")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"
