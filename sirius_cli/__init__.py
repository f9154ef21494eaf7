"""sirius: record a differential-drive robot's path and recover it in reverse.

The method is that of Alcalá/Mazo et al.'s path follower for unicycle robots (see the
``paper.md`` shipped with the design notes): a minimal-distance projection in
(x, y, K_φ·φ), a motion-exigency ellipse and a Lyapunov control law.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("sirius")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = ["__version__"]
