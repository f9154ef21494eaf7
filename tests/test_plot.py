"""sirius_cli.plot: figure contents, tables equal to the run log, valid deterministic files."""

from __future__ import annotations

import csv
import io
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.testing import assert_allclose
from PIL import Image

from sirius_cli import plot
from sirius_cli.bound import KIND_STOP, CheckReport, CheckSettings, check_path
from sirius_cli.cli import run
from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BadInputError
from sirius_cli.logs import (
    Recording,
    RecordingWriter,
    RunLog,
    RunLogWriter,
    read_recording,
    read_run_log,
)
from sirius_cli.path import PathModel, build_path
from sirius_cli.records import EncoderSample, Event, ReplayState
from tests.conftest import segment_samples

GEOMETRY = RobotGeometry()
LEGS = [("line", 2.0, 200), ("spin", math.pi / 2, 100), ("line", 1.0, 100)]


@dataclass(frozen=True)
class Files:
    """One recording, a completed replay of it and an aborted one (made once per module)."""

    recording: Recording
    model: PathModel
    report: CheckReport
    run: RunLog
    aborted: RunLog


def write_recording(path: Path, samples: list[EncoderSample]) -> Path:
    geometry = {"wheel_radius": GEOMETRY.wheel_radius, "half_track": GEOMETRY.half_track,
                "counts_per_rev": GEOMETRY.counts_per_rev}
    with RecordingWriter(path, {"geometry": geometry}) as writer:
        for sample in samples:
            writer.add(sample)
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Files:
    folder = tmp_path_factory.mktemp("plot")
    rec = write_recording(folder / "three.mcap", segment_samples(GEOMETRY, LEGS))
    good, bad = folder / "three.run.mcap", folder / "abort.run.mcap"
    assert run(["replay", str(rec), "-o", str(good), "--initial-error", "0,0.05,0.1"]) == 0
    assert run(["replay", str(rec), "-o", str(bad), "--initial-error", "0,0.2,0"]) == 1
    recording = read_recording(rec)
    model = build_path(recording.samples, GEOMETRY)
    report = check_path(model, CheckSettings())
    return Files(recording, model, report, read_run_log(good), read_run_log(bad))


def all_lines(fig: Figure) -> list[Line2D]:
    return [line for ax in fig.axes for line in ax.get_lines()]


def labelled(fig: Figure, label: str) -> list[Line2D]:
    return [line for line in all_lines(fig) if line.get_label() == label]


def texts(fig: Figure) -> list[str]:
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def main_axes(fig: Figure) -> list[Axes]:
    """The figure's stacked axes, top to bottom."""
    return list(fig.axes)


def state(t: float, piece: int) -> ReplayState:
    return ReplayState(t, piece, *([0.0] * 16))


# -- pure helpers -----------------------------------------------------------------------------


def test_piece_spans_cover_the_run_without_gaps() -> None:
    states = [state(t, p) for t, p in enumerate([2, 2, 1, 1, 1, 0])]
    assert plot.piece_spans(states) == [(2, 0, 2), (1, 2, 5), (0, 5, 5)]
    assert plot.piece_spans([]) == []


def test_state_at_takes_the_last_state_not_after_t() -> None:
    states = [state(t, 0) for t in (0.0, 0.5, 1.0)]
    assert plot.state_at(states, 0.7) is states[1]
    assert plot.state_at(states, -1.0) is states[0]
    assert plot.state_at(states, 9.0) is states[2]
    assert plot.state_at([], 0.0) is None


def test_plane_height_keeps_equal_scales_within_limits() -> None:
    style = plot.PlotStyle(width=9.0)
    wide, tall = plot.plane_height((8.0, 3.0), style, 1), plot.plane_height((1.0, 10.0), style, 1)
    assert_allclose(wide, (9.0 - 1.0) * 3.0 / 8.0 + 0.9 + 0.2)
    assert tall == 1.4 * 9.0
    assert plot.plane_height((10.0, 0.1), style, 1) == 0.4 * 9.0
    assert plot.plane_height((0.0, 0.0), style, 0) == (9.0 - 1.0) + 0.9  # 0.5 m floor, square


# -- tables -----------------------------------------------------------------------------------


@pytest.mark.slow
def test_trace_table_equals_the_run_log(files: Files) -> None:
    log, table = files.run, plot.trace_table(files.run)
    assert table.columns[:4] == ("t_s", "piece", "r", "e_x_m")
    assert table.columns[-3:] == ("x_true_m", "y_true_m", "phi_true_rad")
    for field, name in plot.TRACE_COLUMNS:
        assert list(table.column(name)) == [getattr(s, field) for s in log.states]
    assert_allclose(np.array(table.column("x_true_m"), float), [p.x for p in log.truth])


def test_csv_reads_back_exactly(files: Files) -> None:
    log = files.run
    rows = list(csv.reader(io.StringIO(plot.table_csv(plot.trace_table(log)))))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert header[:3] == ["t_s", "piece", "r"] and "e_phi_rad" in header
    assert "wheel_left_rad_per_s" in header and "k_mov_m_per_s" in header
    assert body.shape == (len(log.states), len(header))
    for field, name in plot.TRACE_COLUMNS:
        want = [getattr(s, field) for s in log.states]
        assert_allclose(body[:, header.index(name)], want, rtol=0, atol=0)


def test_table_cells_bools_and_missing() -> None:
    table = plot.Table(("a", "b", "c"), ([True, False], [None, 1], [0.1, 2.5e-300]))
    assert plot.table_csv(table) == "a,b,c\n1,,0.1\n0,1,2.5e-300\n"


def test_sample_table_poses_match_the_singular_points(files: Files) -> None:
    table = plot.sample_table(files.model)
    samples = files.recording.samples
    assert list(table.column("n_right_counts")) == [s.n_right for s in samples]
    assert list(table.column("stop")) == [s.stop for s in samples]
    stops = [p for p in files.report.singular_points if p.kind == KIND_STOP]
    assert len(stops) == 2
    for p in stops:
        got = [table.column(name)[p.index] for name in ("x_m", "y_m", "phi_rad")]
        assert_allclose(got, p.pose, atol=1e-9)
    assert_allclose([table.column("x_m")[-1], table.column("y_m")[-1]], (2.0, 1.0), atol=1e-3)


# -- figures ----------------------------------------------------------------------------------


@pytest.mark.slow
def test_error_figure_shows_errors_in_cm_and_degrees(files: Files) -> None:
    log = files.run
    fig = plot.error_figure(log)
    ax_xy, ax_phi, ax_k = main_axes(fig)
    assert "(cm)" in ax_xy.get_ylabel() and "(°)" in ax_phi.get_ylabel()
    assert "(m/s)" in ax_k.get_ylabel() and "(s)" in ax_k.get_xlabel()
    (e_y,) = labelled(fig, "$e_y$")
    assert_allclose(e_y.get_ydata(), [100 * s.e_y for s in log.states])
    (e_phi,) = labelled(fig, r"$e_\varphi$")
    assert_allclose(e_phi.get_ydata(), [math.degrees(s.e_phi) for s in log.states])
    (k_mov,) = labelled(fig, "$K_{mov}$")
    assert_allclose(k_mov.get_ydata(), [s.k_mov for s in log.states])
    limit = labelled(fig, r"$\pm e_{y,\max}$")[0]
    assert_allclose(limit.get_ydata(), [10.0, 10.0])  # e_y_max = 0.1 m from the run's settings


def test_pieces_are_shaded_and_jumps_marked(files: Files) -> None:
    log = files.run
    fig = plot.error_figure(log)
    ax = main_axes(fig)[0]
    spans = plot.piece_spans(log.states)
    assert [s[0] for s in spans] == [2, 1, 0]
    assert len(ax.patches) == len(spans)
    colours = [patch.get_facecolor()[:3] for patch in ax.patches]
    assert colours == [mpl.colors.to_rgb(plot.piece_colour(p)) for p, _, _ in spans]
    jumps = [e.t for e in log.events if e.kind == "jump"]
    assert len(jumps) == 2
    dashed = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert sorted(line.get_xdata()[0] for line in dashed) == jumps
    (top,) = ax.child_axes  # the secondary x axis naming the pieces
    assert [t.get_text() for t in top.get_xticklabels()] == ["piece 2", "piece 1", "piece 0"]
    assert_allclose(top.get_xticks(), [0.5 * (t0 + t1) for _, t0, t1 in spans])


@pytest.mark.slow
def test_many_pieces_get_short_names(files: Files) -> None:
    fig = plot.error_figure(files.run, plot.PlotStyle(long_labels=2))
    (top,) = fig.axes[0].child_axes
    assert [t.get_text() for t in top.get_xticklabels()] == ["2", "1", "0"]
    assert top.get_xlabel() == "piece"


@pytest.mark.slow
def test_an_aborted_run_plots_with_the_abort_marked(files: Files) -> None:
    log = files.aborted
    assert log.meta["outcome"] == "aborted"
    (event,) = [e for e in log.events if e.kind == "abort"]
    for make in (plot.error_figure, plot.inputs_figure):
        fig = make(log)
        (line,) = labelled(fig, "abort")
        assert line.get_xdata()[0] == event.t
        assert any(text.startswith(" abort: e_y") for text in texts(fig))
        assert "aborted" in fig.get_suptitle()
    fig = plot.xy_figure(log, files.model, files.report)
    (marker,) = labelled(fig, "abort")
    last = log.states[-1]
    assert_allclose(np.ravel(marker.get_data()), (last.x, last.y))


def test_xy_figure_has_equal_scales_and_every_trace(files: Files) -> None:
    log = files.run
    fig = plot.xy_figure(log, files.model, files.report)
    (ax,) = fig.axes
    assert ax.get_aspect() == 1.0
    (odometry,) = labelled(fig, "replay: odometry")
    assert_allclose(odometry.get_xdata(), [s.x for s in log.states])
    (truth,) = labelled(fig, "replay: true pose (simulated chair)")
    assert_allclose(truth.get_ydata(), [p.y for p in log.truth])
    assert labelled(fig, "recorded path (a colour per piece)")
    stops = labelled(fig, "stop (labelled)")
    assert len(stops) == 1  # one legend entry for the kind ...
    rings = [line for line in ax.get_lines() if line.get_marker() == "o"
             and line.get_markerfacecolor() == "white"]
    assert len(rings) == 2  # ... and a marker at each stop
    assert {t.get_text() for t in fig.legends[0].get_texts()} >= {"replay start", "replay end"}


def test_xy_figure_without_the_recording_draws_the_desired_poses(files: Files) -> None:
    fig = plot.xy_figure(files.run)
    (desired,) = labelled(fig, "desired poses (recording not found)")
    assert_allclose(desired.get_xdata(), [s.x_des for s in files.run.states])


def test_a_recording_plots_with_its_singular_points(files: Files) -> None:
    fig = plot.path_figure(files.recording, files.model, files.report)
    (ax,) = fig.axes
    assert ax.get_aspect() == 1.0
    assert "3 piece(s)" in ax.get_title() and "may be recovered" in ax.get_title()
    markers = [line for line in ax.get_lines() if line.get_markerfacecolor() == "white"
               and line.get_marker() == "o"]
    got = sorted(tuple(np.ravel(line.get_data())) for line in markers)
    want = sorted(p.pose[:2] for p in files.report.singular_points)
    assert len(want) == 2
    assert_allclose(got, want)
    pieces = [str(line.get_label()) for line in ax.get_lines()
              if str(line.get_label()).startswith("piece ")]
    assert pieces == ["piece 0: 2.00 m, +0°, 10.0 s", "piece 1: 0.00 m, +90°, 5.0 s",
                      "piece 2: 1.00 m, +0°, 5.0 s"]


def test_violations_are_highlighted(tmp_path: Path) -> None:
    samples = [EncoderSample(s.t, s.n_right, s.n_left) for s in segment_samples(GEOMETRY, LEGS)]
    recording = read_recording(write_recording(tmp_path / "nostops.mcap", samples))
    model = build_path(recording.samples, GEOMETRY)
    report = check_path(model, CheckSettings())
    assert report.violations
    fig = plot.path_figure(recording, model, report)
    (ring,) = labelled(fig, "check violation")
    assert_allclose(np.ravel(ring.get_data()), report.violations[0].pose[:2])
    assert "may not be recovered" in fig.axes[0].get_title()
    assert labelled(fig, "curvature jump")


def test_inputs_figure_traces(files: Files) -> None:
    fig = plot.inputs_figure(files.run)
    (nu,) = labelled(fig, r"$\nu$")
    assert_allclose(nu.get_ydata(), [s.nu for s in files.run.states])
    (left,) = labelled(fig, r"left $\dot\theta_L$")
    assert_allclose(left.get_ydata(), [s.wheel_left for s in files.run.states])
    assert [ax.get_ylabel() for ax in main_axes(fig)] == [
        r"linear speed $\nu$ (m/s)", r"turn rate $\omega$ (rad/s)", "wheel speed (rad/s)"]


@pytest.mark.slow
def test_a_run_log_without_states_still_plots(tmp_path: Path) -> None:
    path = tmp_path / "empty.run.mcap"
    with RunLogWriter(path, {}) as writer:
        writer.add_event(Event(0.0, "abort", "no encoder frame for 200 ms"))
        writer.set_outcome("aborted", "no encoder frame for 200 ms")
    log = read_run_log(path)
    fig = plot.error_figure(log)
    assert "no control step was logged" in texts(fig)
    assert labelled(fig, "abort")
    plot.render(fig, "png")
    plot.render(plot.xy_figure(log), "png")
    assert plot.table_csv(plot.trace_table(log)).count("\n") == 1


# -- files ------------------------------------------------------------------------------------


def test_png_has_the_size_asked_for(files: Files, tmp_path: Path) -> None:
    style = plot.PlotStyle(width=6.0, height=4.0, dpi=50)
    path = plot.save(plot.error_figure(files.run, style), tmp_path / "e.png", "png")
    with Image.open(path) as image:
        assert image.format == "PNG"
        assert image.size == (300, 200)
    fig = plot.xy_figure(files.run, files.model, files.report, style)
    with Image.open(io.BytesIO(plot.render(fig, "png"))) as image:
        assert image.size[0] == 300
        assert abs(image.size[1] - fig.get_figheight() * 50) < 1  # pixels are whole


@pytest.mark.slow
def test_svg_and_pdf_are_valid_and_undated(files: Files) -> None:
    fig = plot.error_figure(files.run)
    svg = plot.render(fig, "svg")
    root = ET.fromstring(svg)
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    assert b"<dc:date>" not in svg and b"Matplotlib v" not in svg
    pdf = plot.render(fig, "pdf")
    assert pdf.startswith(b"%PDF-") and pdf.rstrip().endswith(b"%%EOF")
    assert b"CreationDate" not in pdf and b"Producer" not in pdf


@pytest.mark.slow
@pytest.mark.parametrize("fmt", plot.FIGURE_FORMATS)
def test_same_input_same_bytes(files: Files, fmt: str) -> None:
    first = plot.render(plot.xy_figure(files.run, files.model, files.report), fmt)
    second = plot.render(plot.xy_figure(files.run, files.model, files.report), fmt)
    assert first == second


@pytest.mark.slow
def test_the_users_matplotlibrc_does_not_change_the_file(files: Files) -> None:
    plain = plot.render(plot.error_figure(files.run), "svg")
    with mpl.rc_context({"lines.linewidth": 7.0, "font.size": 20, "axes.grid": False,
                         "svg.hashsalt": "other", "figure.dpi": 33}):
        styled = plot.render(plot.error_figure(files.run), "svg")
    assert styled == plain


def test_save_refuses_unknown_formats_and_unwritable_paths(files: Files, tmp_path: Path) -> None:
    fig = plot.inputs_figure(files.aborted)
    with pytest.raises(BadInputError, match="jpg"):
        plot.save(fig, tmp_path / "x.jpg", "jpg")
    with pytest.raises(BadInputError, match="cannot write"):
        plot.save(fig, tmp_path / "missing" / "x.png", "png")
    with pytest.raises(BadInputError, match="cannot write"):
        plot.save_table(plot.trace_table(files.aborted), tmp_path)
