"""sirius: record a differential-drive robot's path and recover it in reverse.

The method is the path follower of "A Path Following Control for Unicycle Robots", by the
group that built the SIRIUS wheelchair (not shipped here; docs/design.md explains it and
numbers its equations as the paper does): a minimal-distance projection in (x, y, K_φ·φ),
a motion-exigency ellipse and a Lyapunov control law.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("sirius")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = ["__version__"]
