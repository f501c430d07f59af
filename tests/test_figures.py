"""What the report's figures decide, tested as functions: axis ranges, drawn bounds, planes, titles, labels, cells.

No pixel is compared: each test asserts a choice a reader sees (which bound of a joint range a
panel draws and how far its axis reaches, which plane the arm is drawn in and what it is called,
where the method and α are written, which rows an error figure has) on small synthetic runs.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from redqp.config.schema import RunConfig
from redqp.report import figures, strobe
from redqp.report.canvas import style
from redqp.report.data import NO_RANGES, violation_cell
from redqp.report.runs import RunView
from redqp.simulation.trace import Trace

CONFIGS = Path(__file__).resolve().parents[1] / "src" / "redqp" / "experiments"


def test_a_small_motion_in_a_wide_range_fills_its_panel() -> None:
    """A 7-dof joint moving 10° … 14° in ±170°: no bound drawn, the axis spans the motion and 8 % on each side."""
    view = figures.joint_view(10.0, 14.0, -170.0, 170.0)
    assert (view.lower, view.upper) == (False, False)
    assert (view.bottom, view.top) == pytest.approx((10.0 - 0.32, 14.0 + 0.32))


def test_the_nearer_bound_is_drawn_and_reached() -> None:
    """Motion 120° … 145° in [−150°, 150°]: the upper bound, 5° beyond, is drawn; the lower one, 270° away, is not."""
    view = figures.joint_view(120.0, 145.0, -150.0, 150.0)
    assert (view.lower, view.upper) == (False, True)
    assert view.bottom == pytest.approx(120.0 - 0.08 * 30.0)
    assert view.top == pytest.approx(150.0 + 0.08 * 30.0)
    just_out = figures.joint_view(120.0, 145.0, -150.0, 145.0 + 25.0 * figures.NEAR_BOUND_SPANS + 0.1)
    assert not just_out.upper  # one motion span beyond the motion and a little: left out


def test_a_crossed_bound_is_always_drawn() -> None:
    """The paper's q1 passing its 360° bound (355.7° … 375.8°): drawn; its 180° bound is far and left out."""
    view = figures.joint_view(355.7, 375.8, 180.0, 360.0)
    assert (view.lower, view.upper) == (False, True)
    assert view.bottom < 355.7 < 375.8 < view.top


def test_a_joint_without_a_range_or_motion() -> None:
    """No range: nothing drawn; a joint at rest still gets a panel of the minimum span around it."""
    view = figures.joint_view(42.0, 42.0, -math.inf, math.inf)
    assert (view.lower, view.upper) == (False, False)
    assert view.top - view.bottom == pytest.approx(1.16 * figures.MIN_JOINT_SPAN_DEG)
    assert 0.5 * (view.top + view.bottom) == pytest.approx(42.0)
    assert figures.range_text(-math.inf, math.inf) == "no range"
    assert figures.range_text(-150.0, 150.0) == "range -150 … 150°"
    assert figures.range_text(-175.97, -3.9999) == "range -176 … -4°"  # to 0.1°


def test_a_planar_arm_is_drawn_in_its_task_plane() -> None:
    """Task plane xy: the x–y plane, x across and y up."""
    drawn = strobe.projection(np.zeros((4, 3)), "xy")
    assert (drawn.names, drawn.plane, drawn.labels) == (("x", "y"), "x–y plane", ("x [m]", "y [m]"))
    np.testing.assert_array_equal(drawn.basis, [[1, 0], [0, 1], [0, 0]])


def test_points_near_a_world_plane_are_drawn_in_it_with_z_up() -> None:
    """Points spread mostly along z, then y, a little x: the y–z plane, y across and z up (not 'principal axis 1')."""
    rng = np.random.default_rng(3)
    points = rng.normal(size=(60, 3)) * [0.01, 0.2, 0.5]
    drawn = strobe.projection(points)
    assert (drawn.names, drawn.plane) == (("y", "z"), "y–z plane")
    np.testing.assert_array_equal(drawn.basis, [[0, 0], [1, 0], [0, 1]])


def test_a_tilted_plane_states_its_directions() -> None:
    """Points in the plane spanned by (1, 1, 0)/√2 and z: axes u, v, and the title gives their world directions."""
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(2, 80)) * [[0.5], [0.2]]
    points = np.outer(a, [1, 1, 0]) / math.sqrt(2) + np.outer(b, [0, 0, 1])
    drawn = strobe.projection(points)
    assert drawn.names == ("u", "v")
    assert drawn.plane == "principal plane, in world x, y, z:\nu = (0.71, 0.71, 0.00), v = (0.00, 0.00, 1.00)"
    np.testing.assert_allclose(drawn.basis.T @ drawn.basis, np.eye(2), atol=1e-12)


def _runs(task_rows: int = 2, alphas: tuple[float, ...] = (0.0, -20.0), oriented: bool = False) -> list[RunView]:
    """Runs of the paper's joint-limit experiment under two methods with short synthetic traces."""
    config = RunConfig.model_validate(yaml.safe_load((CONFIGS / "paper_joint_limits.yaml").read_text()))
    steps = 40
    out = []
    for method in ("damped_pseudoinverse", "pseudoinverse"):
        for alpha in alphas:
            trace = Trace.allocate(steps, 3, task_rows, task_rows)
            trace.length = steps
            t = np.linspace(0.0, 10.0, steps)
            trace.data["t"][:] = t
            trace.data["q"][:] = np.radians([355.7, 13.8, 125.5]) + 0.2 * np.sin(t)[:, None]
            trace.data["x"][:] = trace.data["x_d"][:] = np.c_[0.3 + 0.1 * np.cos(t), 0.25 + 0.1 * np.sin(t)]
            trace.data["error_norm"][:] = 1e-6 + 1e-3 * np.exp(-t)
            trace.data["orientation_error"][:] = 2e-5 + np.exp(-t) if oriented else np.nan
            trace.meta = {
                "lower": [math.pi, -2.6, -2.6],
                "upper": [2 * math.pi, 2.6, 2.6],
                "joint_names": ["q1", "q2", "q3"],
            }
            out.append(RunView(f"e/{method}/alpha={alpha:g}", "e", method, alpha, {}, trace, config))
    return out


def test_strobe_titles_name_alpha_over_columns_and_the_method_beside_rows() -> None:
    """Long method names no longer share a title with α: the titles, drawn, do not overlap; the plane is named."""
    runs = _runs()
    with style():
        fig = strobe.strobe_figure(runs)
        assert fig is not None
        fig.canvas.draw()
        axes = np.asarray(fig.axes).reshape(2, 2)
        assert [ax.get_title() for ax in axes[0]] == ["α = 0", "α = -20"]
        assert [ax.get_title() for ax in axes[1]] == ["", ""]
        assert [ax.get_ylabel() for ax in axes[:, 0]] == ["damped_pseudoinverse\ny [m]", "pseudoinverse\ny [m]"]
        assert fig.get_suptitle() == "x–y plane"
        renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
        boxes = [ax.title.get_window_extent(renderer) for ax in axes[0]]
        assert not boxes[0].overlaps(boxes[1])


def test_a_pose_task_gets_an_orientation_error_row() -> None:
    """Position error [m] over orientation error [rad] for a pose task; one row of the whole error otherwise."""
    with style():
        plain = figures.error_figure(_runs(), 1.0)
        pose = figures.error_figure(_runs(oriented=True), 1.0)
    assert [ax.get_ylabel() for ax in plain.axes if ax.get_ylabel()] == list(figures.ERROR_LABELS)
    assert [ax.get_ylabel() for ax in pose.axes if ax.get_ylabel()] == list(figures.POSE_ERROR_LABELS)
    assert len(pose.axes) == 2 * len(plain.axes)
    assert figures.oriented(_runs(oriented=True))
    assert not figures.oriented(_runs())


def test_the_joint_panels_title_their_ranges() -> None:
    """Each joint panel's title gives its range (degrees); α heads the first row."""
    with style():
        fig = figures.joints_figure(_runs(alphas=(0.0,)))
    assert [ax.get_title() for ax in fig.axes] == [
        "α = 0; q1: range 180 … 360°",
        "q2: range -149 … 149°",
        "q3: range -149 … 149°",
    ]


def test_the_violation_cell_says_when_there_is_no_range() -> None:
    """NaN after tracking: the arm has no range ('no ranges'); NaN untracked (an error row): '—'; else degrees."""

    def run(violation: float, tracked: float) -> RunView:
        values = {"max_limit_violation": violation, "tracked_s": tracked}
        return RunView("r", "e", "pseudoinverse", 0.0, {}, values=values)

    assert violation_cell(run(math.nan, 20.0)) == NO_RANGES == "no ranges"
    assert violation_cell(run(math.nan, 0.0)) == "—"
    assert violation_cell(run(0.2760201401197415, 20.0)) == "15.8"
    assert violation_cell(run(0.0, 20.0)) == "0"
