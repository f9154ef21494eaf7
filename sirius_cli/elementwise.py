"""Elementwise functions for formulas written once for floats and for numpy arrays.

Every formula of sirius (the path, the projection, the law, the chair, the odometry) is one
function that runs on plain floats — one replay, at the speed of :mod:`math` — and on numpy
arrays — the batch engine, many trials in lock step (:mod:`sirius_cli.fleet`). The functions
here dispatch on their first argument: a float (or numpy scalar) goes to :mod:`math`, an
array to the numpy ufunc. :func:`select` is the branch of such a formula: ``a if cond else
b`` for a float, ``numpy.where`` for arrays; both branches are evaluated, so a formula must
keep both finite (guard its denominators with :func:`select` too).

**Types.** A formula is typed with the type variable :data:`R`: float in, float out; array
in, array out; :data:`FloatOrArray` (either) in, the same out. mypy checks the body of such
a formula once for each, so numpy's operator stubs check the array version and :mod:`math`'s
the float one. The operands of one formula are all of one kind; plain float constants (a
limit, 0.0) may join an array formula where a parameter says ``R | float``. Conditions are
:data:`Truth` (a bool, or a bool array) and status codes :data:`Code` (an int, or an int
array). All of this is annotation only: at run time these are the same calls as untyped.

Where the kind is decided at run time rather than by a formula's operands — the engine's
values, floats for a replay's one trial and arrays for a batch's many — a value is
:data:`Real`, and :func:`as_array` and :func:`as_float` narrow it, checking, where a caller
knows which it has.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, TypeAlias, cast, overload

import numpy as np
from numpy.typing import NDArray
from typing_extensions import TypeIs, TypeVar  # R's default (PEP 696), TypeIs: Python 3.13

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]
FloatOrArray: TypeAlias = float | NDArray[np.floating]
"""A float, or an array of floats (one per trial). Any width of float to the type checker
(they are all float64 here): numpy's stubs type some float64 results, such as
``2.0 * bool_array``, as floating of unknown width."""
Real: TypeAlias = FloatOrArray
"""A float or an array of floats, where a value's kind is decided at run time rather than
by a formula's operands: the engine's values, floats for one trial and arrays for many."""
Truth: TypeAlias = bool | BoolArray
"""A condition: a bool, or a bool array (one per trial)."""
Code: TypeAlias = int | IntArray
"""A :class:`~enum.IntEnum` code (status, law, verdict): an int, or an int array."""
R = TypeVar("R", float, FloatArray, FloatOrArray, default=FloatOrArray)
"""The kind of a formula's operands and result: float, float array, or either
(:data:`FloatOrArray`, also the default)."""
R_co = TypeVar("R_co", float, FloatArray, FloatOrArray, covariant=True, default=FloatOrArray)
""":data:`R` of read-only attributes: a protocol's (gains, limits, geometry, a path point) and a
named tuple's (a projection, a controller step) — so that a step of floats is also a step of
floats or arrays, as the engine, which decides the kind at run time, holds it."""
Field: TypeAlias = FloatOrArray | Code | tuple[FloatOrArray, ...]
"""A field of :func:`select_fields`' tuples: a value, a code, or a tuple of values."""
Fields = TypeVar("Fields", bound=tuple[Any, ...])
"""The tuple type of :func:`select_fields`' arguments and result (fields of any type: values,
codes, path points)."""


def is_array(value: object) -> TypeIs[NDArray[Any]]:
    """Whether ``value`` is a numpy array (not a float or numpy scalar)."""
    return isinstance(value, np.ndarray)


def as_array(value: FloatOrArray) -> FloatArray:
    """``value``, known to be an array (many trials' values), checked: float64, as all here.

    For values whose kind is decided at run time (:data:`Real`: the engine's, floats for one
    trial and arrays for many), where a caller knows it has many.
    """
    assert isinstance(value, np.ndarray)
    return cast(FloatArray, value)  # numpy's stubs widen some float64 results to floating


def as_float(value: FloatOrArray) -> float:
    """``value``, known to be one trial's (a float or numpy float), checked: :func:`as_array`'s
    counterpart."""
    assert not isinstance(value, np.ndarray)
    return value


def cos(x: R) -> R:
    """cos x."""
    return np.cos(x) if isinstance(x, np.ndarray) else math.cos(x)


def sin(x: R) -> R:
    """sin x."""
    return np.sin(x) if isinstance(x, np.ndarray) else math.sin(x)


def sqrt(x: R) -> R:
    """√x (x ≥ 0)."""
    return np.sqrt(x) if isinstance(x, np.ndarray) else math.sqrt(x)


def exp(x: R) -> R:
    """eˣ (numpy's for floats too: :mod:`math`'s differs from it in the last bit)."""
    return np.exp(x) if isinstance(x, np.ndarray) else float(np.exp(x))


def log(x: R) -> R:
    """ln x (x > 0; numpy's for floats too, as :func:`exp`)."""
    return np.log(x) if isinstance(x, np.ndarray) else float(np.log(x))


def fabs(x: R) -> R:
    """|x|."""
    return np.abs(x) if isinstance(x, np.ndarray) else abs(x)


if TYPE_CHECKING:
    def absolute(x: R) -> R:
        """|x|: the builtin :func:`abs` (both types have ``__abs__``), typed as a formula."""
else:
    absolute = abs  # the builtin itself: no call in between (the wheel model is per step)


def floor(x: R) -> R:
    """⌊x⌋ as a float (or array of floats)."""
    return np.floor(x) if isinstance(x, np.ndarray) else float(math.floor(x))


def hypot(x: R, y: R | float) -> R:
    """√(x² + y²) without overflow."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.hypot(x, y)
    return float(np.hypot(x, y))  # math.hypot differs from numpy's in the last bit


def atan2(y: R, x: R | float) -> R:
    """The angle of (x, y), rad in [−π, π] (numpy's for floats too: :mod:`math`'s differs from
    it in the last bit)."""
    if isinstance(y, np.ndarray) or isinstance(x, np.ndarray):
        return np.arctan2(y, x)
    return float(np.arctan2(y, x))


def copysign(x: R, y: R | float) -> R:
    """|x| with the sign of y."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.copysign(x, y)
    return math.copysign(x, y)


def minimum(x: R, y: R | float) -> R:
    """The smaller of x and y, elementwise; NaN if either is NaN (as numpy)."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.minimum(x, y)
    return x if (x <= y or math.isnan(x)) else y


def maximum(x: R, y: R | float) -> R:
    """The larger of x and y, elementwise; NaN if either is NaN (as numpy)."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.maximum(x, y)
    return x if (x >= y or math.isnan(x)) else y


def clip(x: R, lo: R | float, hi: R | float) -> R:
    """x limited to [lo, hi]; NaN stays NaN."""
    return minimum(maximum(x, lo), hi)


@overload
def negate(cond: bool) -> bool: ...
@overload
def negate(cond: BoolArray) -> BoolArray: ...
@overload
def negate(cond: Truth) -> Truth: ...
def negate(cond: Truth) -> Truth:
    """Logical not of a bool, or of a bool array."""
    return ~cond if isinstance(cond, np.ndarray) else not cond


@overload
def isfinite(x: float) -> bool: ...
@overload
def isfinite(x: FloatArray) -> BoolArray: ...
@overload
def isfinite(x: FloatOrArray) -> Truth: ...
def isfinite(x: FloatOrArray) -> Truth:
    """Whether x is finite (a bool, or a bool array)."""
    return np.isfinite(x) if isinstance(x, np.ndarray) else math.isfinite(x)


@overload
def select(cond: BoolArray, a: FloatOrArray, b: FloatOrArray) -> FloatArray: ...  # type: ignore[overload-overlap]
@overload
def select(cond: Truth, a: float, b: float) -> float: ...  # type: ignore[overload-overlap]
@overload
def select(cond: Truth, a: R | float, b: R | float) -> R: ...
def select(cond: Truth, a: FloatOrArray, b: FloatOrArray) -> FloatOrArray:
    """``a`` where ``cond`` else ``b``: the branch of a formula, for floats and arrays alike.

    A single condition (a bool) picks ``a`` or ``b`` whole, as ``if`` does.

    To the type checker, a condition known only as :data:`Truth` (bool or bool array) is of
    the kind of the values it chooses between — as it is inside a formula, whose operands
    are all of one kind (:data:`R`). That overlaps the first overload for two floats (hence
    its ``type: ignore``): a bool *array* choosing between two floats gives an array.
    :func:`select_code` and :func:`select_truth` are this function for codes and conditions.
    """
    if isinstance(cond, np.ndarray):
        return np.where(cond, a, b)
    return a if cond else b


if TYPE_CHECKING:
    @overload
    def select_code(cond: bool, a: int, b: int) -> int: ...
    @overload
    def select_code(cond: BoolArray, a: Code, b: Code) -> IntArray: ...
    @overload
    def select_code(cond: Truth, a: Code, b: Code) -> Code: ...
    def select_code(cond: Truth, a: Code, b: Code) -> Code:
        """:func:`select` between two codes (status, law, verdict)."""

    @overload
    def select_truth(cond: bool, a: bool, b: bool) -> bool: ...
    @overload
    def select_truth(cond: BoolArray, a: Truth, b: Truth) -> BoolArray: ...
    @overload
    def select_truth(cond: Truth, a: Truth, b: Truth) -> Truth: ...
    def select_truth(cond: Truth, a: Truth, b: Truth) -> Truth:
        """:func:`select` between two conditions."""
else:  # the same function: only the types differ (an int is a float to the type checker)
    select_code = select_truth = select


def select_fields(cond: BoolArray, new: Fields, old: Fields) -> Fields:
    """:func:`select` of two tuples of values field by field (a path point: its fields too).

    The one cast of the formulas: a tuple rebuilt from a generator is ``tuple[Any, ...]`` to
    the type checker, though it has the fields of ``new``.
    """
    return cast(Fields, tuple(_select_field(cond, n, o) for n, o in zip(new, old, strict=True)))


def _select_field(cond: BoolArray, new: Field, old: Field) -> Field:
    if isinstance(new, tuple):  # then so is old, the same field of the other tuple
        pairs = zip(new, cast("tuple[FloatOrArray, ...]", old), strict=True)
        return type(new)(*(np.where(cond, n, o) for n, o in pairs))
    return np.where(cond, new, cast("FloatOrArray | Code", old))


def any_true(cond: Truth) -> bool:
    """Whether ``cond`` holds anywhere (a bool, or any element of a bool array)."""
    return bool(cond.any()) if isinstance(cond, np.ndarray) else bool(cond)
