"""The streaming decimator: int32 unwrapping, the Δ_max rule and stop labels (issue 4)."""

from __future__ import annotations

import doctest
import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sirius_cli.decimate as decimate_module
from sirius_cli.config import Decimation
from sirius_cli.decimate import Decimator, Unwrapper, decimate
from sirius_cli.errors import BadInputError
from sirius_cli.records import EncoderSample
from sirius_drivers import wrap_int32

INT32_MAX = 2**31 - 1


@dataclass(frozen=True)
class Stream:
    """A drive as the recorder sees it: times, true (unbounded) counts, raw int32 counts."""

    t: list[float]
    right: list[int]
    left: list[int]

    @property
    def raw_right(self) -> list[int]:
        return [wrap_int32(n) for n in self.right]

    @property
    def raw_left(self) -> list[int]:
        return [wrap_int32(n) for n in self.left]


def run_stream(
    stream: Stream, config: Decimation, tolerance: int | None = None
) -> list[EncoderSample]:
    decimator = Decimator(config, tolerance)
    out = [
        s
        for s in map(decimator.push, stream.t, stream.raw_right, stream.raw_left)
        if s is not None
    ]
    last = decimator.finish()
    if last is not None:
        out.append(last)
    return out


# -- Unwrapper ------------------------------------------------------------------------------


def test_unwrapper_crosses_int32_both_ways() -> None:
    unwrap = Unwrapper()
    true = [INT32_MAX - 2, INT32_MAX, INT32_MAX + 5, INT32_MAX + 2**20, INT32_MAX - 7]
    assert [unwrap.push(wrap_int32(n), wrap_int32(-n)) for n in true] == [(n, -n) for n in true]


def test_unwrapper_largest_steps() -> None:
    unwrap = Unwrapper()
    unwrap.push(0, 0)
    assert unwrap.push(wrap_int32(INT32_MAX), wrap_int32(-(2**31))) == (INT32_MAX, -(2**31))


def test_unwrapper_passes_unbounded_first_value() -> None:
    unwrap = Unwrapper()
    assert unwrap.push(2**40, -(2**40)) == (2**40, -(2**40))
    assert unwrap.push(2**40 + 3, -(2**40) - 3) == (2**40 + 3, -(2**40) - 3)


# -- Decimator, worked examples ----------------------------------------------------------------


def test_docstring_example() -> None:
    result = doctest.testmod(decimate_module, verbose=False)
    assert result.attempted > 0
    assert result.failed == 0


def test_first_crossing_kept_relative_to_last_kept() -> None:
    config = Decimation(delta_max=100, stop_time=10.0, still_counts=0)
    right = [0, 3, 6, 9, 12, 15, 18, 21]
    out = decimate([0.1 * k for k in range(8)], right, [0] * 8, config)
    # 9² = 81 < 100, 12² = 144 ≥ 100 → index 4 (12); from 12: 21 − 12 = 9 → only the last
    assert [s.n_right for s in out] == [0, 12, 21]
    assert not any(s.stop for s in out)


def test_long_stop_labelled_once_at_stop_time() -> None:
    config = Decimation(delta_max=100, stop_time=0.5, still_counts=0)
    t = [0.1 * k for k in range(30)]
    right = [20 * min(k, 5) for k in range(30)]  # moves until k = 5, then still for 2.4 s
    out = decimate(t, right, right, config)
    stops = [s for s in out if s.stop]
    assert len(stops) == 1
    assert math.isclose(stops[0].t, 1.0)  # 0.5 s after the chair came to rest at t = 0.5
    assert stops[0].n_right == 100
    assert out[-1] == stops[0]  # it ends inside the stop: the stop stands for the rest


def test_stop_confirmed_at_the_earliest_still_moment() -> None:
    t = [0.1 * k for k in range(20)]
    # brakes: 0, 400, 600, then creeps a count at a time and stands, then drives off
    right = [0, 400, 600, 601, 602, 603, 603, 603, 603, 603, 603, 603, 603, 603, 700, 900,
             1200, 1500, 1800, 2100]
    # within 2 counts from 601 (t = 0.3) on: still once 0.5 s of that lies behind, t = 0.8;
    # a run anchored where it happened to start (600, then 603) would wait until t = 1.0
    for tolerance, (t_stop, n_stop) in {2: (0.8, 603), 1: (0.9, 603), 0: (1.0, 603)}.items():
        out = decimate(t, right, right, Decimation(delta_max=10**5, stop_time=0.5),
                       still_tolerance=tolerance)
        assert [(round(s.t, 9), s.n_right) for s in out if s.stop] == [(t_stop, n_stop)]
        assert out[-1].t == t[-1] and not out[-1].stop


def test_constant_speed_line_is_never_a_stop() -> None:
    # 34 counts/s is 17 counts per 0.5 s: just above a tolerance of 16 (the general
    # statement is test_constant_speed_line_has_no_stop)
    t = [0.01 * k for k in range(1000)]
    counts = [int(34 * x) for x in t]
    assert not any(s.stop for s in decimate(t, counts, counts, Decimation(still_counts=16)))


def test_default_tolerance_is_the_configured_still_counts() -> None:
    # a braking chair creeps a count at a time: within still_counts that is a stop
    right = [0, 300, 600, 601, 603, 604, 606, 607, 607, 608, 608, 609, 1000, 1400]
    t = [0.1 * k for k in range(len(right))]
    creeping = decimate(t, right, right, Decimation(delta_max=10**4, stop_time=0.5))
    assert sum(s.stop for s in creeping) == 1
    exact = decimate(t, right, right, Decimation(delta_max=10**4, stop_time=0.5, still_counts=0))
    assert sum(s.stop for s in exact) == 0


def test_short_standstill_not_a_stop() -> None:
    config = Decimation(delta_max=10**6, stop_time=0.5, still_counts=0)
    t = [0.1 * k for k in range(10)]
    right = [0, 10, 20, 20, 20, 20, 20, 30, 40, 50]  # still for 0.4 s only
    out = decimate(t, right, right, config)
    assert [s.stop for s in out] == [False, False]


def test_two_stops_each_labelled() -> None:
    config = Decimation(delta_max=10**6, stop_time=0.3, still_counts=0)
    t = [0.1 * k for k in range(20)]
    right = [0] * 5 + [50] * 10 + [60] * 5  # at rest at the start, moves, rests twice
    out = decimate(t, right, right, config)
    assert [(round(s.t, 6), s.stop) for s in out] == [
        (0.0, False), (0.3, True), (0.8, True), (1.8, True),
    ]


def test_stop_with_tolerance_ignores_jitter() -> None:
    config = Decimation(delta_max=10**6, stop_time=0.5, still_counts=0)
    t = [0.1 * k for k in range(20)]
    right = [0, 100, 200] + [200 + (k % 2) for k in range(17)]
    assert not any(s.stop for s in decimate(t, right, right, config))
    out = decimate(t, right, right, config, still_tolerance=1)
    assert sum(s.stop for s in out) == 1


def test_finish_twice_and_on_empty() -> None:
    decimator = Decimator(Decimation(still_counts=0))
    assert decimator.finish() is None
    decimator.push(0.0, 0, 0)
    decimator.push(0.1, 1, 1)
    assert decimator.finish() == EncoderSample(0.1, 1, 1, False)
    assert decimator.finish() is None
    assert (decimator.pushed, decimator.kept, decimator.stops) == (2, 2, 0)


def test_single_reading_kept_once() -> None:
    assert decimate([0.0], [5], [7], Decimation()) == [EncoderSample(0.0, 5, 7, False)]


def test_numpy_inputs_give_python_ints() -> None:
    t = np.linspace(0.0, 1.0, 11)
    counts = np.arange(11, dtype=np.int32) * 1000
    out = decimate(t, counts, counts, Decimation(delta_max=1, still_counts=0))
    assert len(out) == 11
    assert all(type(s.n_right) is int and type(s.t) is float for s in out)


@pytest.mark.parametrize(
    ("times", "right", "left", "match"),
    [([], [], [], "no readings"), ([0.0, 1.0], [0], [0, 1], "2 times but 1 right")],
)
def test_bad_inputs(times: list[float], right: list[int], left: list[int], match: str) -> None:
    with pytest.raises(BadInputError, match=match):
        decimate(times, right, left, Decimation())


def test_negative_tolerance_rejected() -> None:
    with pytest.raises(BadInputError, match="tolerance"):
        Decimator(Decimation(), still_tolerance=-1)


# -- Hypothesis: random drives with wraparound and stops ----------------------------------------

_steps = st.integers(-400, 400)
_dt = st.floats(0.002, 0.2)
_moving = st.lists(st.tuples(_dt, _steps, _steps), min_size=1, max_size=30)
_start = st.one_of(
    st.integers(INT32_MAX - 3000, INT32_MAX),
    st.integers(-(2**31), -(2**31) + 3000),
    st.integers(-(2**31), INT32_MAX),
)


def _still(jitter: int) -> st.SearchStrategy[list[tuple[float, int, int]]]:
    """A standstill: counts stay within ``jitter`` of the stretch's first counts."""
    offset = st.integers(0, jitter)
    samples = st.lists(st.tuples(_dt, offset, offset), min_size=1, max_size=25)

    def steps(rows: list[tuple[float, int, int]]) -> list[tuple[float, int, int]]:
        out, prev_r, prev_l = [], 0, 0
        for dt, off_r, off_l in rows:
            out.append((dt, off_r - prev_r, off_l - prev_l))
            prev_r, prev_l = off_r, off_l
        out.append((rows[-1][0], -prev_r, -prev_l))  # back to the stretch's first counts
        return out

    return samples.map(steps)


@st.composite
def streams(draw: st.DrawFn, jitter: int = 0) -> Stream:
    """A random drive: moving and still stretches, starting near an int32 edge."""
    blocks = draw(st.lists(st.one_of(_moving, _still(jitter)), min_size=1, max_size=8))
    steps = [step for block in blocks for step in block]
    start_r, start_l = draw(_start), draw(_start)
    t, right, left = [0.0], [start_r], [start_l]
    for dt, dr, dl in steps:
        t.append(t[-1] + dt)
        right.append(right[-1] + dr)
        left.append(left[-1] + dl)
    return Stream(t, right, left)


def window_start(stream: Stream, k: int, stop_time: float) -> int | None:
    """Oracle: the first reading of reading k's window (the last at or before t_k − T)."""
    starts = [j for j in range(k + 1) if stream.t[j] <= stream.t[k] - stop_time]
    return starts[-1] if starts else None


def still_at(stream: Stream, k: int, stop_time: float, tolerance: int) -> bool:
    """Oracle: both wheels' spread over reading k's window within ``tolerance``."""
    first = window_start(stream, k, stop_time)
    if first is None:
        return False
    return all(max(c[first : k + 1]) - min(c[first : k + 1]) <= tolerance
               for c in (stream.right, stream.left))


def confirmations(stream: Stream, stop_time: float, tolerance: int) -> list[int]:
    """Oracle: the readings at which a stop is confirmed — each first still reading after
    one that was not."""
    still = [still_at(stream, k, stop_time, tolerance) for k in range(len(stream.t))]
    return [k for k in range(len(still)) if still[k] and (k == 0 or not still[k - 1])]


def delta2(stream: Stream, a: int, b: int) -> int:
    return (stream.right[b] - stream.right[a]) ** 2 + (stream.left[b] - stream.left[a]) ** 2


_configs = st.builds(
    Decimation, delta_max=st.integers(1, 400_000), stop_time=st.floats(0.05, 1.0),
    still_counts=st.sampled_from([0, 0, 1, 16]),
)


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(data=st.data(), config=_configs, tolerance=st.sampled_from([0, 0, 1, 3]))
def test_decimator_properties(data: st.DataObject, config: Decimation, tolerance: int) -> None:
    stream = data.draw(streams(jitter=tolerance))
    out = run_stream(stream, config, tolerance)
    index = {t: k for k, t in enumerate(stream.t)}  # times strictly increase
    kept = [index[s.t] for s in out]
    last = len(stream.t) - 1
    # Counts are the true unwrapped counts, in time order, first and last always kept.
    assert [(s.n_right, s.n_left) for s in out] == [(stream.right[k], stream.left[k]) for k in kept]
    assert kept == sorted(set(kept))
    assert kept[0] == 0
    # the last reading is kept unless the stream ends inside a labelled stop
    assert kept[-1] == last or still_at(stream, last, config.stop_time, tolerance)
    # A stop is labelled at each first still reading (the earliest moment), once per
    # standstill: so every labelled stop is preceded by stop_time of stillness.
    stops = [k for k, s in zip(kept, out, strict=True) if s.stop]
    assert stops == confirmations(stream, config.stop_time, tolerance)
    assert all(still_at(stream, k, config.stop_time, tolerance) for k in stops)
    # Between kept samples nothing crossed; a kept sample crosses unless it is a stop or last.
    for (prev, cur), sample in zip(itertools.pairwise(kept), out[1:], strict=True):
        assert all(delta2(stream, prev, j) < config.delta_max for j in range(prev + 1, cur))
        if not sample.stop and cur != last:
            assert delta2(stream, prev, cur) >= config.delta_max
    if kept[-1] != last:  # the stop stood for the rest: nothing finished after it
        assert out[-1].stop or still_at(stream, kept[-1], config.stop_time, tolerance)
    # The convenience function keeps the same samples.
    assert decimate(stream.t, stream.raw_right, stream.raw_left, config, tolerance) == out


@st.composite
def lines(draw: st.DrawFn) -> tuple[Stream, Decimation]:
    """A constant-speed line (wheel speeds above the stillness rate) and its settings."""
    config = draw(_configs)
    rate = (config.still_counts + 2) / config.stop_time  # counts/s: too fast to be still
    speeds = [draw(st.floats(1.0, 50.0)) * rate * draw(st.sampled_from([1, -1]))
              for _ in range(2)]
    dt = draw(st.floats(0.001, 0.05))
    n = draw(st.integers(2, 400))
    t = [dt * k for k in range(n)]
    start = draw(_start)
    return Stream(t, [start + math.floor(speeds[0] * x) for x in t],
                  [start + math.floor(speeds[1] * x) for x in t]), config


@settings(max_examples=150, deadline=None)
@given(case=lines())
def test_constant_speed_line_has_no_stop(case: tuple[Stream, Decimation]) -> None:
    """Faster than still_counts + 2 per stop_time (whole counts lose < 1) is never a stop."""
    stream, config = case
    out = run_stream(stream, config)
    assert not any(s.stop for s in out)
    assert out[-1].t == stream.t[-1]


@settings(max_examples=100, deadline=None)
@given(stream=streams(), config=_configs)
def test_wraparound_invisible(stream: Stream, config: Decimation) -> None:
    """Feeding raw int32 or the true counts gives the same kept samples."""
    assert decimate(stream.t, stream.right, stream.left, config) == run_stream(stream, config)
