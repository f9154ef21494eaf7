"""Streaming decimation of encoder pairs: the Δ_max rule and stop labels (paper section 6).

While the user drives, the chair's two free-running int32 encoder registers are read at the
bus rate (up to about 8,000 frames/s). Only a few of those pairs are kept:

* the first pair, always, and the last unless the stream ends inside a labelled stop;
* a pair (N_R, N_L) whose increments relative to the **last kept pair** satisfy

      (ΔN_R)² + (ΔN_L)² ≥ Δ_max                                   (paper, section 6)

  — the first sample that crosses the threshold is the one kept;
* one pair per **stop**, labelled ``stop=True``, where the chair came to rest. The wheels are
  *still* at reading time t when, over the last ``stop_time`` T (the readings from the last
  one at or before t − T up to t), each wheel's counts stayed within ``still_counts`` of each
  other (max − min ≤ tolerance: a sliding window, so a creeping or jittering wheel is judged
  by its spread, not by where a run of readings happened to start). The stop is labelled on
  the first reading at which that holds — the earliest moment the standstill is known — so
  every stop is preceded by ``stop_time`` of stillness, and the braking creep inside that
  window (at most ``still_counts`` per wheel) is folded into the stop: it ends the piece it
  belongs to as its last, short interval. A stop is labelled once however long the wheels
  stay still; it ends when a window is no longer still. ``docs/fixed_points.md`` says why
  the label goes there and how large the tolerance may be.

Nothing else is kept. Counts are unwrapped across the int32 wraparound first
(:class:`Unwrapper`), so kept counts are unbounded Python ints; consecutive raw readings must
differ by less than 2³¹ counts (at 15,872 counts per wheel turn that is 135,000 turns
between two frames).

Consequences worth knowing (the path model handles them: it splits at zero-length intervals
and drops one-sample pieces): when the sample at which the chair came to rest itself crossed
Δ_max, the stop label lands on a later sample with the same counts; and a recording that ends
inside a labelled stop ends on the stop — a last reading after it, with the wheels still
creeping within ``still_counts``, would make a piece of its own of that creep.

Recordings made before this rule (a stop labelled ``stop_time`` after the first of a run of
readings within the tolerance of that first one) read and split exactly as before: the
label is stored with its sample, and the path model only asks where it is.

The module is pure: no I/O, no clock. :meth:`Decimator.push` is the hot path of
``sirius record`` and is kept to a few integer operations.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import TypeVar

from sirius_cli.config import Decimation
from sirius_cli.errors import BadInputError
from sirius_cli.records import EncoderSample

_HALF_SPAN = 2**31
_MASK = 2**32 - 1
_T = TypeVar("_T", int, float)


class Unwrapper:
    """Unwrap a pair of free-running int32 counters into unbounded counts.

    The first reading is taken as it is (so an already unbounded count passes through
    unchanged); each later reading adds the signed int32 difference to the previous one,
    ``((raw − previous + 2³¹) mod 2³²) − 2³¹``, which is exact while the true step is in
    [−2³¹, 2³¹).

    Attributes
    ----------
    n_right, n_left
        The latest unwrapped counts (0 before the first reading).
    """

    __slots__ = ("_raw_left", "_raw_right", "_started", "n_left", "n_right")

    def __init__(self) -> None:
        self._started = False
        self._raw_right = 0
        self._raw_left = 0
        self.n_right = 0
        self.n_left = 0

    def push(self, raw_right: int, raw_left: int) -> tuple[int, int]:
        """Take one raw reading (int32 counts) and return the unwrapped (N_R, N_L)."""
        if self._started:
            self.n_right += ((raw_right - self._raw_right + _HALF_SPAN) & _MASK) - _HALF_SPAN
            self.n_left += ((raw_left - self._raw_left + _HALF_SPAN) & _MASK) - _HALF_SPAN
        else:
            self._started = True
            self.n_right = raw_right
            self.n_left = raw_left
        self._raw_right = raw_right
        self._raw_left = raw_left
        return self.n_right, self.n_left


class Decimator:
    """The recorder's streaming decimator: push every raw pair, write what it returns.

    Parameters
    ----------
    config
        Δ_max (counts²) and the stop time (s).
    still_tolerance
        Largest spread of a wheel's counts over the last ``stop_time`` that still counts as
        standing still (counts, ≥ 0);
        ``None`` takes ``config.still_counts``.

    Examples
    --------
    >>> from sirius_cli.config import Decimation
    >>> d = Decimator(Decimation(delta_max=100, stop_time=0.5))
    >>> d.push(0.0, 0, 0)
    EncoderSample(t=0.0, n_right=0, n_left=0, stop=False)
    >>> d.push(0.1, 5, 5) is None          # 25 + 25 < 100
    True
    >>> d.push(0.2, 8, 6)                  # 64 + 36 ≥ 100: the first crossing is kept
    EncoderSample(t=0.2, n_right=8, n_left=6, stop=False)
    >>> d.finish() is None                 # the last sample is already kept
    True
    """

    __slots__ = (
        "_delta_max",
        "_hi_left",
        "_hi_right",
        "_kept_left",
        "_kept_right",
        "_last",
        "_last_kept",
        "_lo_left",
        "_lo_right",
        "_still",
        "_stop_time",
        "_tolerance",
        "_unwrap",
        "_window",
        "kept",
        "pushed",
        "stops",
    )

    def __init__(self, config: Decimation, still_tolerance: int | None = None) -> None:
        if still_tolerance is None:
            still_tolerance = config.still_counts
        if still_tolerance < 0:
            raise BadInputError(f"still tolerance {still_tolerance} must be ≥ 0 counts")
        self._delta_max = int(config.delta_max)
        self._stop_time = float(config.stop_time)
        self._tolerance = int(still_tolerance)
        self._unwrap = Unwrapper()
        self._kept_right = self._kept_left = 0
        self._window: deque[tuple[int, float]] = deque()
        """(index, t) of the readings of the last ``stop_time`` (from the last one at or
        before t − T)."""
        # monotone deques of (index, count): each wheel's largest and smallest in the window
        self._hi_right: deque[tuple[int, int]] = deque()
        self._lo_right: deque[tuple[int, int]] = deque()
        self._hi_left: deque[tuple[int, int]] = deque()
        self._lo_left: deque[tuple[int, int]] = deque()
        self._still = False
        self._last: tuple[float, int, int] | None = None
        self._last_kept = False
        self.pushed = 0
        """Number of pairs pushed."""
        self.kept = 0
        """Number of samples returned (pushed and finished)."""
        self.stops = 0
        """Number of stops labelled."""

    def push(self, t: float, n_right_raw: int, n_left_raw: int) -> EncoderSample | None:
        """Take one reading at time ``t`` (s) with raw int32 counts; return it if it is kept."""
        nr, nl = self._unwrap.push(n_right_raw, n_left_raw)
        self._last = (t, nr, nl)
        self.pushed += 1
        if self._slide(t, nr, nl):
            if not self._still:
                self._still = True
                self.stops += 1
                return self._keep(t, nr, nl, True)
        else:
            self._still = False
        dr = nr - self._kept_right
        dl = nl - self._kept_left
        if self.pushed == 1 or dr * dr + dl * dl >= self._delta_max:
            return self._keep(t, nr, nl, False)
        self._last_kept = False
        return None

    @property
    def last_reading(self) -> tuple[float, int, int] | None:
        """(t s, N_R, N_L) of the last pushed reading, unwrapped, kept or not; None before
        the first."""
        return self._last

    def finish(self) -> EncoderSample | None:
        """End of the stream: the last pushed sample if it was not kept and the stream does
        not end inside a labelled stop, else ``None``."""
        if self._last is None or self._last_kept or self._still:
            return None
        t, nr, nl = self._last
        return self._keep(t, nr, nl, False)

    def _slide(self, t: float, nr: int, nl: int) -> bool:
        """Add the reading to the window; whether the wheels were still over the last
        ``stop_time`` (each wheel's spread within the tolerance)."""
        index = self.pushed
        window = self._window
        window.append((index, t))
        cut = t - self._stop_time
        while len(window) > 1 and window[1][1] <= cut:
            window.popleft()
        first, t_first = window[0]
        spread_r = _extend(self._hi_right, self._lo_right, index, nr, first)
        spread_l = _extend(self._hi_left, self._lo_left, index, nl, first)
        return t_first <= cut and spread_r <= self._tolerance and spread_l <= self._tolerance

    def _keep(self, t: float, nr: int, nl: int, stop: bool) -> EncoderSample:
        self._kept_right = nr
        self._kept_left = nl
        self._last_kept = True
        self.kept += 1
        return EncoderSample(t, nr, nl, stop)


def _extend(hi: deque[tuple[int, int]], lo: deque[tuple[int, int]], index: int, count: int,
            first: int) -> int:
    """Push ``count`` (reading ``index``) into a wheel's monotone max/min deques, drop the
    entries before the window's ``first`` reading, and return the spread max − min, counts."""
    while hi and hi[-1][1] <= count:
        hi.pop()
    hi.append((index, count))
    while lo and lo[-1][1] >= count:
        lo.pop()
    lo.append((index, count))
    while hi[0][0] < first:
        hi.popleft()
    while lo[0][0] < first:
        lo.popleft()
    return hi[0][1] - lo[0][1]


def decimate(
    times: Sequence[float],
    counts_right: Sequence[int],
    counts_left: Sequence[int],
    config: Decimation,
    still_tolerance: int | None = None,
) -> list[EncoderSample]:
    """Decimate a whole stream at once (what ``record`` keeps from the same frames).

    Parameters
    ----------
    times
        Reading times, s, non-decreasing.
    counts_right, counts_left
        Raw int32 counts (or already unbounded counts), same length as ``times``.
    config, still_tolerance
        As for :class:`Decimator`.

    Returns
    -------
    list of EncoderSample
        The kept samples with unwrapped counts; the first and last reading always among them.

    Raises
    ------
    BadInputError
        Empty or unequal-length inputs.
    """
    if not len(times) == len(counts_right) == len(counts_left):
        raise BadInputError(
            f"decimate: {len(times)} times but {len(counts_right)} right and "
            f"{len(counts_left)} left counts"
        )
    if len(times) == 0:
        raise BadInputError("decimate: no readings")
    decimator = Decimator(config, still_tolerance)
    push = decimator.push
    kept = [
        s
        for s in map(push, _as_list(times), _as_list(counts_right), _as_list(counts_left))
        if s is not None
    ]
    last = decimator.finish()
    if last is not None:
        kept.append(last)
    return kept


def _as_list(values: Sequence[_T]) -> list[_T]:
    """Plain Python numbers (numpy scalars would make the hot loop several times slower)."""
    tolist = getattr(values, "tolist", None)
    return tolist() if callable(tolist) else list(values)
