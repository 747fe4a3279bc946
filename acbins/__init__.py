"""acbins: datasets, models and evaluation for approach-constrained grasp learning.

The conventions (frames, axes, bins) live in :mod:`acbins.conventions`; everything else imports
them from there.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("acbins")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
