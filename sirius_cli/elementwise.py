"""Elementwise functions for formulas written once for floats and for numpy arrays.

Every formula of sirius (the path, the projection, the law, the chair, the odometry) is one
function that runs on plain floats — one replay, at the speed of :mod:`math` — and on numpy
arrays — the batch engine, many trials in lock step (:mod:`sirius_cli.fleet`). The functions
here dispatch on their first argument: a float (or numpy scalar) goes to :mod:`math`, an
array to the numpy ufunc. :func:`select` is the branch of such a formula: ``a if cond else
b`` for a float, ``numpy.where`` for arrays; both branches are evaluated, so a formula must
keep both finite (guard its denominators with :func:`select` too).
"""

from __future__ import annotations

import math
from typing import Any, TypeAlias, overload

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Real: TypeAlias = Any
"""A float, or an array of floats (one per trial). ``Any`` to the type checker: the formulas
take both, and numpy's operator stubs cannot express "float in, float out; array in, array
out" for a whole expression."""


def is_array(value: object) -> bool:
    """Whether ``value`` is a numpy array (not a float or numpy scalar)."""
    return isinstance(value, np.ndarray)


def cos(x: Real) -> Real:
    """cos x."""
    return np.cos(x) if isinstance(x, np.ndarray) else math.cos(x)


def sin(x: Real) -> Real:
    """sin x."""
    return np.sin(x) if isinstance(x, np.ndarray) else math.sin(x)


def sqrt(x: Real) -> Real:
    """√x (x ≥ 0)."""
    return np.sqrt(x) if isinstance(x, np.ndarray) else math.sqrt(x)


def exp(x: Real) -> Real:
    """eˣ (numpy's for floats too: :mod:`math`'s differs from it in the last bit)."""
    return np.exp(x) if isinstance(x, np.ndarray) else float(np.exp(x))


def log(x: Real) -> Real:
    """ln x (x > 0; numpy's for floats too, as :func:`exp`)."""
    return np.log(x) if isinstance(x, np.ndarray) else float(np.log(x))


def fabs(x: Real) -> Real:
    """|x|."""
    return np.abs(x) if isinstance(x, np.ndarray) else abs(x)


def floor(x: Real) -> Real:
    """⌊x⌋ as a float (or array of floats)."""
    return np.floor(x) if isinstance(x, np.ndarray) else float(math.floor(x))


def hypot(x: Real, y: Real) -> Real:
    """√(x² + y²) without overflow."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.hypot(x, y)
    return float(np.hypot(x, y))  # math.hypot differs from numpy's in the last bit


def copysign(x: Real, y: Real) -> Real:
    """|x| with the sign of y."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.copysign(x, y)
    return math.copysign(x, y)


def minimum(x: Real, y: Real) -> Real:
    """The smaller of x and y, elementwise; NaN if either is NaN (as numpy)."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.minimum(x, y)
    return x if (x <= y or math.isnan(x)) else y


def maximum(x: Real, y: Real) -> Real:
    """The larger of x and y, elementwise; NaN if either is NaN (as numpy)."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.maximum(x, y)
    return x if (x >= y or math.isnan(x)) else y


def clip(x: Real, lo: Real, hi: Real) -> Real:
    """x limited to [lo, hi]; NaN stays NaN."""
    return minimum(maximum(x, lo), hi)


def negate(cond: Any) -> Any:
    """Logical not of a bool, or of a bool array."""
    return ~cond if isinstance(cond, np.ndarray) else not cond


def isfinite(x: Real) -> Any:
    """Whether x is finite (a bool, or a bool array)."""
    return np.isfinite(x) if isinstance(x, np.ndarray) else math.isfinite(x)


@overload
def select(cond: bool, a: float, b: float) -> float: ...
@overload
def select(cond: Any, a: Any, b: Any) -> Any: ...


def select(cond: Any, a: Any, b: Any) -> Any:
    """``a`` where ``cond`` else ``b``: the branch of a formula, for floats and arrays alike.

    A single condition (a bool) picks ``a`` or ``b`` whole, as ``if`` does.
    """
    if isinstance(cond, np.ndarray):
        return np.where(cond, a, b)
    return a if cond else b


def any_true(cond: Any) -> bool:
    """Whether ``cond`` holds anywhere (a bool, or any element of a bool array)."""
    return bool(cond.any()) if isinstance(cond, np.ndarray) else bool(cond)
