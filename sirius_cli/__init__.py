"""sirius: record a differential-drive robot's path and recover it in reverse.

The method is the path follower of "A Path Following Control for Unicycle Robots", by the
group that built the SIRIUS wheelchair (not shipped here; docs/design.md explains it and
numbers its equations as the paper does): a minimal-distance projection in (x, y, K_φ·φ),
a motion-exigency ellipse and a Lyapunov control law.

``__version__`` is looked up on first use, so importing the package is instant (the
console script handles signals from its first line: :mod:`sirius_cli.entry`).
"""

from __future__ import annotations

__all__ = ["__version__"]


def __getattr__(name: str) -> str:
    if name != "__version__":
        raise AttributeError(f"module 'sirius_cli' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version  # noqa: PLC0415

    try:
        found = version("sirius")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        found = "0.0.0"
    globals()["__version__"] = found
    return found
