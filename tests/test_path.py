"""The path model against analytic wheel-angle histories (issue 2 acceptance)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from sirius_cli import path as path_module
from sirius_cli.config import RobotGeometry, SiriusConfig
from sirius_cli.errors import BadInputError
from sirius_cli.logs import read_recording, recording_geometry
from sirius_cli.path import Piece, build_path, piece_bounds
from sirius_cli.records import EncoderSample

GEOMETRY = RobotGeometry()
# A fine encoder isolates the model's own accuracy from count quantisation.
FINE = RobotGeometry(counts_per_rev=2**22)


def samples_from(
    theta: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    n: int,
    geometry: RobotGeometry = FINE,
    stops: tuple[int, ...] = (),
) -> list[EncoderSample]:
    """Encoder samples of wheel angles θ_R(u), θ_L(u) at u = 0..1 in n steps."""
    u = np.linspace(0.0, 1.0, n)
    right, left = theta(u)
    c = geometry.counts_per_rad
    return [
        EncoderSample(float(k) * 0.05, round(right[k] * c), round(left[k] * c), k in stops)
        for k in range(n)
    ]


def line(length: float) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    angle = length / FINE.wheel_radius
    return lambda u: (angle * u, angle * u)


def circle(radius: float, turn: float = 2 * math.pi) -> Callable[..., tuple[np.ndarray, ...]]:
    d, wheel = FINE.half_track, FINE.wheel_radius
    return lambda u: ((radius + d) * turn * u / wheel, (radius - d) * turn * u / wheel)


def spin(turn: float) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    a = FINE.half_track * turn / FINE.wheel_radius
    return lambda u: (a * u, -a * u)


SAMPLE = Path(__file__).resolve().parents[1] / "sample_logs" / "bathroom.mcap"


@pytest.fixture(scope="module")
def recorded() -> tuple[Piece, ...]:
    """The pieces of a sample recording (a line, a turn on the spot, a line)."""
    recording = read_recording(SAMPLE)
    model = build_path(recording.samples, recording_geometry(recording, SiriusConfig().geometry))
    return model.pieces


@settings(max_examples=60, deadline=None)
@given(which=st.integers(0, 2), a=st.floats(-0.1, 1.1), b=st.floats(-0.1, 1.1))
def test_no_two_path_points_are_further_apart_than_the_rate_bound(
        recorded: tuple[Piece, ...], which: int, a: float, b: float) -> None:
    """|p(r₁) − p(r₂)| ≤ xy_rate |r₁ − r₂| in the plane (to rounding), prolongations
    included: the bound the carrot search trusts to skip grid points."""
    piece = recorded[which]
    ends = piece.points(np.array([a, b]) * piece.r_max)
    apart = math.hypot(ends.x[1] - ends.x[0], ends.y[1] - ends.y[0])
    assert apart <= piece.xy_rate * abs(b - a) * piece.r_max * (1 + 1e-9) + 1e-14


def test_the_rate_bound_is_the_paths_top_speed(recorded: tuple[Piece, ...]) -> None:
    """On a fine grid the path's speed in the plane reaches its bound, and never exceeds
    it (by more than rounding): the bound is tight, so the carrot search skips far."""
    for piece in recorded:
        r = np.linspace(0.0, piece.r_max, 100001)
        x, y, _ = piece.poses(r)
        speed = np.hypot(np.diff(x), np.diff(y)) / np.diff(r)
        assert speed.max() <= piece.xy_rate * (1 + 1e-9)
        assert piece.xy_rate <= 1.01 * speed.max()


def test_straight_line_length_and_end_pose() -> None:
    path = build_path(samples_from(line(3.0), 301), FINE)
    (piece,) = path.pieces
    assert abs(piece.length - 3.0) < 1e-3
    assert_allclose(piece.end_pose, (3.0, 0.0, 0.0), atol=1e-3)
    _, arrays = piece.dense()
    assert_allclose(arrays.omega, 0.0, atol=1e-12)
    assert_allclose(arrays.y, 0.0, atol=1e-9)


def test_straight_line_from_a_start_pose() -> None:
    start = (1.0, -2.0, math.pi / 3)
    path = build_path(samples_from(line(2.0), 101), FINE, start_pose=start)
    x, y, phi = path.end_pose
    assert_allclose((x, y, phi), (1.0 + 1.0, -2.0 + 2.0 * math.sin(math.pi / 3), math.pi / 3),
                    atol=1e-3)


def test_circle_curvature_and_closure() -> None:
    path = build_path(samples_from(circle(0.5), 400), FINE)
    (piece,) = path.pieces
    _, arrays = piece.dense()
    curvature = arrays.omega / arrays.nu
    assert np.max(np.abs(curvature - 2.0)) < 1e-3
    x, y, phi = piece.end_pose
    assert math.hypot(x, y) < 1e-3
    assert_allclose(phi, 2 * math.pi, atol=1e-6)
    assert_allclose(piece.length, math.pi, rtol=1e-4)
    # every point lies on the circle of centre (0, 0.5)
    assert_allclose(np.hypot(arrays.x, arrays.y - 0.5), 0.5, atol=1e-6)


def test_pure_zero_radius_turn() -> None:
    path = build_path(samples_from(spin(2 * math.pi), 200), FINE)
    (piece,) = path.pieces
    _, arrays = piece.dense()
    assert_allclose(arrays.nu, 0.0, atol=1e-12)
    assert np.all(arrays.omega > 0)
    assert_allclose(piece.end_pose[2], 2 * math.pi, atol=1e-6)
    assert np.max(np.hypot(arrays.x, arrays.y)) < 1e-3


def test_two_stops_give_three_pieces_meeting_at_fixed_points() -> None:
    def drive(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # line to u = 1/3, spin left to 2/3, line again
        a = 1.0 / FINE.wheel_radius
        turn = FINE.half_track * (math.pi / 2) / FINE.wheel_radius
        first = np.clip(u, 0, 1 / 3) * 3 * a
        spin_part = (np.clip(u, 1 / 3, 2 / 3) - 1 / 3) * 3 * turn
        last = (np.clip(u, 2 / 3, 1) - 2 / 3) * 3 * a
        return first + spin_part + last, first - spin_part + last

    samples = samples_from(drive, 301, stops=(100, 200))
    path = build_path(samples, FINE)
    assert [p.index for p in path.pieces] == [0, 1, 2]
    assert [p.first_sample for p in path.pieces] == [0, 100, 200]
    for before, after in zip(path.pieces, path.pieces[1:], strict=False):
        assert_allclose(before.end_pose, after.pose(0.0), atol=1e-9)
    assert_allclose(path.pieces[0].end_pose, (1.0, 0.0, 0.0), atol=1e-3)
    assert_allclose(path.pieces[1].end_pose, (1.0, 0.0, math.pi / 2), atol=1e-3)
    assert_allclose(path.end_pose, (1.0, 1.0, math.pi / 2), atol=1e-3)
    assert [p.index for p in path.recovery_order()] == [2, 1, 0]
    assert_allclose(path.length, 2.0, atol=1e-3)


def test_zero_length_intervals_split_pieces() -> None:
    s = [EncoderSample(0, 0, 0), EncoderSample(1, 0, 0), EncoderSample(2, 500, 500),
         EncoderSample(3, 900, 900), EncoderSample(4, 900, 900), EncoderSample(5, 1300, 1500)]
    assert piece_bounds(s) == [(1, 3), (4, 5)]
    path = build_path(s, GEOMETRY)
    assert len(path.pieces) == 2
    assert_allclose(path.pieces[0].end_pose, path.pieces[1].pose(0.0), atol=1e-12)


def creep_then_turn(pause: float, dt: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Times and wheel angles (rows θ_R, θ_L) of a line at 2 rad/s per wheel, one slow
    interval of ``pause`` s (each wheel 0.01 rad: a sluggish chair's creep), a turn on the
    spot at 2 rad/s: the decimated samples of a stop the stillness rule did not label."""
    forward = [(k * 0.1, k * 0.1) for k in range(8)]
    creep = forward[-1][0] + 0.01
    turn = [(creep + k * 0.1, creep - k * 0.1) for k in range(8)]
    theta = np.array([*forward, *turn])
    steps = [dt] * (len(forward) - 1) + [pause] + [dt] * (len(turn) - 1)
    return np.concatenate(([0.0], np.cumsum(steps))), theta


def test_a_slow_interval_between_a_line_and_a_turn_is_a_near_stop() -> None:
    t, theta = creep_then_turn(pause=0.8)  # 0.014 / 0.8 = 0.018 rad/s
    assert path_module.near_stops(t, theta, [(0, len(t) - 1)]) == [7]
    assert path_module.split_near_stops([(0, 15)], t, theta) == [(0, 7), (7, 15)]
    assert path_module.near_stops(t, theta, [(0, len(t) - 1)], limit=0.0) == []


def test_ordinary_driving_and_bursts_are_no_near_stops() -> None:
    t, theta = creep_then_turn(pause=0.05)  # the creep at 0.28 rad/s, above the limit
    assert path_module.near_stops(t, theta, [(0, len(t) - 1)]) == []
    burst = t.copy()
    burst[8:] -= 0.05  # two frames in one burst: no time passed, no speed told
    assert path_module.near_stops(burst, theta, [(0, len(t) - 1)]) == []


def test_a_near_stop_leaves_two_intervals_each_side() -> None:
    t, theta = creep_then_turn(pause=0.8)
    assert path_module.near_stops(t, theta, [(6, 15)]) == []  # one interval before the cut
    assert path_module.near_stops(t, theta, [(5, 15)]) == [7]
    assert path_module.near_stops(t, theta, [(0, 9)]) == [7]
    assert path_module.near_stops(t, theta, [(0, 8)]) == []


def test_a_near_stop_splits_the_path_model_at_a_shared_sample() -> None:
    t, theta = creep_then_turn(pause=0.8)
    c = GEOMETRY.counts_per_rad
    s = [EncoderSample(float(tk), round(r * c), round(l_ * c))
         for tk, (r, l_) in zip(t, theta, strict=True)]
    path = build_path(s, GEOMETRY)
    assert [(p.first_sample, p.last_sample) for p in path.pieces] == [(0, 7), (7, 15)]
    assert_allclose(path.pieces[0].end_pose, path.pieces[1].start_pose, atol=1e-12)
    assert len(build_path(s, GEOMETRY, near_stop_speed=0.0).pieces) == 1


def test_stop_sample_with_same_counts_is_a_zero_length_interval() -> None:
    s = [EncoderSample(0, 0, 0), EncoderSample(1, 400, 400), EncoderSample(2, 400, 400, True),
         EncoderSample(3, 800, 800)]
    assert piece_bounds(s) == [(0, 1), (2, 3)]


def test_scalar_and_vector_evaluation_agree_including_prolongation() -> None:
    path = build_path(samples_from(circle(0.8, 1.0), 50), FINE)
    (piece,) = path.pieces
    r = np.array([-3.0, -0.5, 0.0, 0.3, 7.7, 48.9, 49.0, 50.5, 55.0])
    arrays = piece.points(r)
    for k, rk in enumerate(r):
        point = piece.point(float(rk))
        assert_allclose(point, [field[k] for field in arrays], rtol=1e-12, atol=1e-12)


def test_prolongation_continues_with_constant_curvature() -> None:
    path = build_path(samples_from(circle(0.5, 1.0), 60), FINE)
    (piece,) = path.pieces
    beyond = piece.points(np.linspace(piece.r_max, piece.r_max + 20, 50))
    assert_allclose(beyond.omega / beyond.nu, 2.0, rtol=1e-3)
    assert_allclose(np.hypot(beyond.x, beyond.y - 0.5), 0.5, atol=1e-5)
    before = piece.points(np.linspace(-20, 0, 50))
    assert_allclose(np.hypot(before.x, before.y - 0.5), 0.5, atol=1e-5)
    assert np.all(beyond.dnu[1:] == 0) and np.all(before.domega[:-1] == 0)


def test_derivatives_match_finite_differences() -> None:
    path = build_path(samples_from(lambda u: (3 * u + np.sin(4 * u), 3 * u), 80), FINE)
    (piece,) = path.pieces
    r = np.linspace(1, 78, 40)
    h = 1e-5
    mid, up, down = piece.points(r), piece.points(r + h), piece.points(r - h)
    assert_allclose(mid.dnu, (up.nu - down.nu) / (2 * h), atol=1e-6)
    assert_allclose(mid.domega, (up.omega - down.omega) / (2 * h), atol=1e-6)
    assert_allclose(mid.nu * np.cos(mid.phi), (up.x - down.x) / (2 * h), atol=1e-6)
    assert_allclose(mid.omega, (up.phi - down.phi) / (2 * h), atol=1e-6)


def test_recorded_resolution_is_accurate_to_a_millimetre() -> None:
    path = build_path(samples_from(circle(0.5), 600, geometry=GEOMETRY), GEOMETRY)
    x, y, _ = path.end_pose
    assert math.hypot(x, y) < 1e-3


def test_knots_are_the_index_for_evenly_spaced_samples() -> None:
    path = build_path(samples_from(line(1.0), 51), FINE)
    (piece,) = path.pieces
    assert_allclose(piece.knots, np.arange(51), atol=1e-3)  # counts are rounded
    assert piece.r_max == pytest.approx(50.0, abs=1e-3)
    assert piece.sample_index(17.2) == 17 and piece.r_at_sample(17) == pytest.approx(17.0, abs=1e-3)


def test_a_short_last_interval_does_not_make_a_fixed_point() -> None:
    # counts step 159, 159, ..., then 49 into the stop: the decimator's typical piece end
    steps = [159] * 20 + [49]
    counts = np.concatenate(([0], np.cumsum(steps)))
    samples = [EncoderSample(0.05 * k, int(n), int(n), k == len(steps)) for k, n in
               enumerate(counts)]
    samples += [EncoderSample(2.0 + 0.05 * k, int(counts[-1] + 159 * k), int(counts[-1] - 159 * k))
                for k in range(1, 10)]
    path = build_path(samples, GEOMETRY)
    first = path.pieces[0]
    _, arrays = first.dense(32)
    assert np.all(arrays.nu > 0)  # no sign change: no spurious fixed point
    assert first.knots[-1] - first.knots[-2] == pytest.approx(49 / 159, rel=1e-9)
    assert_allclose(first.length, counts[-1] / GEOMETRY.counts_per_rad * GEOMETRY.wheel_radius,
                    rtol=1e-3)


@pytest.mark.parametrize(
    ("samples", "problem"),
    [
        ([], "0 sample"),
        ([EncoderSample(0, 0, 0)], "1 sample"),
        ([EncoderSample(0, 0, 0), EncoderSample(math.nan, 1, 1)], "non-finite time"),
        ([EncoderSample(1, 0, 0), EncoderSample(0.5, 100, 100)], "back in time"),
        ([EncoderSample(0, 5, 5), EncoderSample(1, 5, 5)], "never moved"),
    ],
)
def test_bad_samples_are_refused(samples: list[EncoderSample], problem: str) -> None:
    with pytest.raises(BadInputError, match=problem) as info:
        build_path(samples, GEOMETRY, source="drive.mcap")
    assert str(info.value).startswith("drive.mcap: ")


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(-400, 400), st.integers(-400, 400), st.booleans()),
        min_size=2, max_size=60,
    )
)
def test_pieces_are_continuous_and_cover_every_motion(
    steps: list[tuple[int, int, bool]],
) -> None:
    samples, nr, nl = [EncoderSample(0.0, 0, 0)], 0, 0
    for k, (dr, dl, stop) in enumerate(steps, start=1):
        nr, nl = nr + dr, nl + dl
        samples.append(EncoderSample(0.1 * k, nr, nl, stop and k < len(steps)))
    moving = any(dr or dl for dr, dl, _ in steps)
    if not moving:
        with pytest.raises(BadInputError):
            build_path(samples, GEOMETRY)
        return
    path = build_path(samples, GEOMETRY)
    covered = sum(p.last_sample - p.first_sample for p in path.pieces)
    assert covered == sum(1 for dr, dl, _ in steps if dr or dl)
    for before, after in zip(path.pieces, path.pieces[1:], strict=False):
        assert_allclose(before.end_pose, after.pose(0.0), atol=1e-9)
    turn = 0.5 * GEOMETRY.wheel_radius / GEOMETRY.half_track * (nr - nl) / GEOMETRY.counts_per_rad
    assert_allclose(path.end_pose[2], turn, atol=1e-9)


def test_a_creeping_stop_is_merged_into_the_interval_before() -> None:
    # 160-count steps, then a 1 mm creep of a different wheel ratio into the stop
    samples = [EncoderSample(0.1 * k, 160 * k, 120 * k) for k in range(12)]
    samples.append(EncoderSample(1.5, 160 * 11 + 18, 120 * 11 - 10, True))
    samples += [EncoderSample(2.0 + 0.1 * k, 1778 + 160 * k, 1310 + 160 * k) for k in range(1, 6)]
    path = build_path(samples, GEOMETRY)
    first = path.pieces[0]
    assert first.sample_indices == (*range(11), 12)  # sample 11 left out, the stop kept
    assert first.last_sample == 12 and first.first_sample == 0
    assert first.r_at_sample(11) == pytest.approx(0.5 * (first.knots[-2] + first.knots[-1]),
                                                  rel=0.5)
    assert_allclose(first.end_pose, path.pieces[1].pose(0.0), atol=1e-12)


# -- the check's fast evaluations give the general path's values, to the bit (issue 18) -------


def _sample_log_pieces() -> list[Piece]:
    pieces: list[Piece] = []
    for name in ("bathroom", "abrupt_turn", "five_pieces"):
        recording = read_recording(Path(__file__).parent.parent / "sample_logs" / f"{name}.mcap")
        geometry = recording_geometry(recording, SiriusConfig().geometry)
        pieces += build_path(recording.samples, geometry).pieces
    return pieces


SAMPLE_PIECES = _sample_log_pieces()


def _equal(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.array_equal(a, b))


@pytest.mark.parametrize("per_sample", [1, 3, 8, 32])
def test_dense_grids_are_the_general_evaluation_bit_for_bit(per_sample: int) -> None:
    for piece in SAMPLE_PIECES:
        r, dense = piece.dense(per_sample)
        r_in, inputs = piece.dense_inputs(per_sample)
        general = piece.points(r)
        assert _equal(r, r_in) and len(r) == per_sample * (piece.n_samples - 1) + 1
        assert all(_equal(getattr(dense, f), getattr(general, f)) for f in general._fields)
        assert all(_equal(getattr(inputs, f), getattr(general, f)) for f in inputs._fields)


def test_poses_are_those_of_points_and_fall_back_outside_the_piece() -> None:
    rng = np.random.default_rng(7)
    for piece in SAMPLE_PIECES:
        for r in (rng.uniform(0.0, piece.r_max, 500), np.array([0.0, piece.r_max]),
                  np.array([-0.5, 0.3, piece.r_max + 1.0])):
            x, y, phi = piece.poses(r)
            general = piece.points(r)
            assert _equal(x, general.x) and _equal(y, general.y) and _equal(phi, general.phi)


def test_the_tables_do_not_depend_on_the_row_shortcut(monkeypatch: pytest.MonkeyPatch) -> None:
    """With the shortcut refused (as for knots at the rounding scale), every value searches
    its interval: the piece's tables and grids are the same."""
    fast = SAMPLE_PIECES[:6]
    monkeypatch.setattr(Piece, "_in_columns", lambda self, grid: False)
    for piece in fast:
        slow = Piece(piece.index, piece.first_sample, piece.t, piece.theta_right,
                     piece.theta_left, piece.geometry, piece.start_pose, piece.sample_indices)
        assert _equal(slow._xy, piece._xy) and slow.length == piece.length
        assert all(_equal(a, b) for a, b in zip(slow.dense(8)[1], piece.dense(8)[1],
                                                 strict=True))
        assert all(_equal(a, b) for a, b in zip(slow.dense_inputs(8)[1],
                                                 piece.dense_inputs(8)[1], strict=True))


def test_the_row_shortcut_is_refused_for_a_grid_outside_its_intervals() -> None:
    piece = SAMPLE_PIECES[0]
    grid = piece._grid(4)
    assert piece._in_columns(grid)
    assert not piece._in_columns(grid + piece._widths)  # each column one interval on
    assert not piece._in_columns(grid - 1e-9)  # row 0 a hair before its knots


def test_gauss_nodes_are_numpys_to_the_bit() -> None:
    x, w = np.polynomial.legendre.leggauss(3)
    assert _equal(path_module._GAUSS_X, x) and _equal(path_module._GAUSS_W, w)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=40))
def test_median_is_numpys(values: list[float]) -> None:
    assert path_module.median(np.array(values)) == float(np.median(values))


def test_the_velocity_is_the_complex_exponentials_to_the_bit() -> None:
    # path tables built from ν e^{iφ} (as before issue 18's speed-up) are the same bits
    rng = np.random.default_rng(3)
    phi, nu = rng.uniform(-500.0, 500.0, 200_000), rng.uniform(-1.0, 1.0, 200_000)
    unit = np.exp(1j * phi)
    vx, vy = path_module._velocity(nu, phi)
    assert _equal(vx, nu * unit.real) and _equal(vy, nu * unit.imag)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.integers(-5000, 5000), min_size=2, max_size=12, unique=True),
                min_size=1, max_size=4),
       st.lists(st.floats(-60.0, 60.0), min_size=1, max_size=8))
def test_one_x_finds_the_interval_many_do(grids: list[list[int]], xs: list[float]) -> None:
    """``StackedGrids.interval_of`` (one trial, a replay) is ``interval`` (the batch), on
    grids spaced as path grids are (far above the rounding of their stacked keys)."""
    stacked = path_module.StackedGrids(tuple(np.array(sorted(g)) / 100.0 for g in grids))
    for which in range(len(grids)):
        many = stacked.interval(np.full(len(xs), which, dtype=np.intp), np.array(xs))
        assert [stacked.interval_of(which, x) for x in xs] == many.tolist()


def test_pieces_splined_together_are_each_as_built_alone() -> None:
    """build_path splines all pieces at once; a piece built on its own has the same knots,
    tables and (X, Y) table to the bit."""
    for piece in SAMPLE_PIECES:
        alone = Piece(piece.index, piece.first_sample, piece.t, piece.theta_right,
                      piece.theta_left, piece.geometry, piece.start_pose, piece.sample_indices)
        assert _equal(alone.knots, piece.knots) and _equal(alone._s, piece._s)
        assert _equal(alone._p, piece._p) and _equal(alone._xy, piece._xy)


def test_sub_node_rows_before_the_table_are_the_tables_to_the_bit() -> None:
    """A point's Hermite rows, computed alone before the whole (X, Y, X', Y') table is (what
    ``sirius check`` does for its few poses), are the table's rows; the table waits."""
    for piece in SAMPLE_PIECES[:8]:
        fresh = Piece(piece.index, piece.first_sample, piece.t, piece.theta_right,
                      piece.theta_left, piece.geometry, piece.start_pose, piece.sample_indices)
        rows = [fresh._xy_rows(j) for j in range(len(fresh._xy_nodes) - 1)]
        _ = fresh.end_pose
        assert "_xy" not in fresh.__dict__  # a pose did not need the table
        table = fresh._xy
        assert all(row == table[j : j + 2].ravel().tolist() for j, row in enumerate(rows))
        assert _equal(table, piece._xy)


def test_sub_node_rows_without_the_row_shortcut_are_the_tables(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(Piece, "_in_columns", lambda self, grid: False)
    for piece in SAMPLE_PIECES[:3]:
        fresh = Piece(piece.index, piece.first_sample, piece.t, piece.theta_right,
                      piece.theta_left, piece.geometry, piece.start_pose, piece.sample_indices)
        rows = [fresh._xy_rows(j) for j in range(len(fresh._xy_nodes) - 1)]
        table = fresh._xy
        assert all(row == table[j : j + 2].ravel().tolist() for j, row in enumerate(rows))
        assert _equal(table, piece._xy)
