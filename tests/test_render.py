"""Rendered videos of recorded runs (`redqp render`, report.video) and the viewer's headless refusal.

The rendering tests need an OpenGL backend (EGL or OSMesa headless; chosen in conftest.py before
MuJoCo is imported); where none can be had they are skipped with the reason printed.
"""

from __future__ import annotations

import ctypes.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest
import yaml
from PIL import Image

from redqp.cli import main
from redqp.compose.build import rebuild_robot
from redqp.config.schema import RunConfig
from redqp.errors import RenderError
from redqp.render.replay import load_replays
from redqp.render.scene import bare_bodies, camera_axes, fit_view, geom_groups
from redqp.render.video import frame_times, open_renderer
from redqp.render.viewer import KEY_LEFT, KEY_RIGHT, KEY_SPACE, Clock
from redqp.report.render import render_report
from redqp.robots.arm7 import arm7_xml
from redqp.robots.paper_arm import paper_arm_xml

PAPER_JOINT_LIMITS = Path(__file__).parents[1] / "src/redqp/experiments/paper_joint_limits.yaml"
MENAGERIE = Path(__file__).parents[1] / "robots/menagerie"


def _gl_reason() -> str | None:
    try:
        open_renderer(mujoco.MjModel.from_xml_string(paper_arm_xml()), 32, 32).close()
    except RenderError as exc:
        return str(exc)
    return None


GL_MISSING = _gl_reason()
if GL_MISSING:
    print(f"test_render: rendering tests skipped: {GL_MISSING}")
needs_gl = pytest.mark.skipif(GL_MISSING is not None, reason=f"no OpenGL backend: {GL_MISSING}")


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results folder: 2 s runs of the paper arm with q3's range tightened to [-150, 130] deg.

    The pseudoinverse and qp (holding the range) at α = 0, and 0.4 s pose runs of the 7-dof arm.
    """
    root = tmp_path_factory.mktemp("render")
    comparison = {
        "name": "render_fixture",
        "experiments": {
            "tight": {
                "config": str(PAPER_JOINT_LIMITS),
                "set": {"robot.limits_deg": {"q3": [-150, 130]}, "duration": 2.0, "transient": 0.5},
            },
            "pose": {
                "set": {
                    "robot": {"builtin": "arm7", "task": "pose"},
                    "trajectory": {
                        "type": "circle",
                        "center": [0.5, 0.0, 0.45],
                        "radius": 0.05,
                        "period": 2.0,
                        "axes": [[0, 1, 0], [0, 0, 1]],
                    },
                    "initial": {"ik": {"seed_deg": [0, 30, 0, 75, 0, 75, 0]}},
                    "duration": 0.4,
                    "transient": 0.1,
                }
            },
        },
        "grid": {"outer.method": ["pseudoinverse", "qp"]},
        "overrides": [{"when": {"outer.method": ["qp"]}, "set": {"outer.limits": [{"type": "position"}]}}],
        "report": {"video": ["tight/*"], "figures": ["error"]},
    }
    config = root / "comparison.yaml"
    config.write_text(yaml.safe_dump(comparison), encoding="utf-8")
    out = root / "out"
    assert main(["run", str(config), "--out", str(out), "--no-video", "--allow-failures"]) == 0
    return out


def _render(results: Path, out: Path, *runs: str, extra: tuple[str, ...] = ()) -> Path:
    args = ["render", str(results), *(a for r in runs for a in ("--run", r)), "--out", str(out)]
    assert main([*args, "--fps", "10", "--speed", "2", "--size", "160x120", *extra]) == 0
    return out


@needs_gl
@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_decodes_with_the_asked_size_and_moving_frames(results: Path, tmp_path: Path, suffix: str):
    """About 2 s at 10 fps and 2x speed: a frame per 0.2 s of 160x120, showing the arm (not blank) and moving."""
    path = _render(results, tmp_path / f"v{suffix}", "tight/qp")
    frames = iio.imread(path, index=None)[..., :3].astype(float)
    t = np.load(results / "traces" / "tight__qp.npz")["t"]
    assert t[-1] - t[0] > 1.99
    assert frames.shape == (int((t[-1] - t[0]) / 0.2 + 1e-9) + 1, 120, 160, 3)
    assert all(f.std() > 10 for f in frames)  # the arm on the backdrop, not a flat frame
    dark = (frames.sum(axis=-1) < 150).mean(axis=(1, 2))
    assert all(d > 0.01 for d in dark)  # the joint discs and the label box
    moves = [np.abs(frames[k + 1] - frames[k]).mean() for k in range(len(frames) - 1)]
    assert min(moves) > 0.05  # every frame differs from the one before: the arm moves, the clock runs


@needs_gl
def test_video_bytes_are_the_same_twice(results: Path, tmp_path: Path):
    for suffix in (".mp4", ".gif"):
        a = _render(results, tmp_path / f"a{suffix}", "tight/*")
        b = _render(results, tmp_path / f"b{suffix}", "tight/*")
        assert a.read_bytes() == b.read_bytes()


@needs_gl
def test_runs_are_tiles_side_by_side_each_labelled(results: Path, tmp_path: Path):
    """Two runs of a glob: one frame 2 tiles wide, one camera for both; each tile its own arm, labelled top-left."""
    both = iio.imread(_render(results, tmp_path / "both.gif", "tight/*"), index=None)[..., :3].astype(int)
    assert both.shape[1:3] == (120, 320)
    label = (slice(0, 18), slice(0, 110))
    left, right = both[:, :, :160], both[:, :, 160:]
    assert np.abs(left[0, 30:95] - right[0, 30:95]).mean() < 1  # the same start under the same camera ...
    assert np.abs(left[-1, 30:95] - right[-1, 30:95]).mean() > 4  # ... apart at the end: pinv and qp differ
    assert np.abs(left[-1][label] - right[-1][label]).mean() > 5  # different labels
    for tile in (left[-1], right[-1]):
        box = tile[label]
        assert (box.sum(axis=-1) > 600).mean() > 0.03  # white letters ...
        assert (box.sum(axis=-1) < 150).mean() > 0.3  # ... on a dark box


@needs_gl
def test_a_joint_out_of_range_is_marked_red(results: Path, tmp_path: Path):
    """The pseudoinverse leaves q3's tightened range late in the run, qp holds it: only its tile shows red."""
    q = np.load(results / "traces" / "tight__pseudoinverse.npz")["q"]
    assert np.degrees(q[-1, 2]) > 130 or np.degrees(q[-1, 0]) > 360  # the fixture's premise
    frame = iio.imread(_render(results, tmp_path / "end.gif", "tight/*", extra=("--start", "1.99")), index=None)
    rgb = frame[-1, ..., :3].astype(int)

    def red(tile: np.ndarray) -> float:
        return float(((tile[..., 0] > 180) & (tile[..., 1] < 80) & (tile[..., 2] < 80)).mean())

    assert red(rgb[:, :160]) > 1e-3
    assert red(rgb[:, 160:]) == 0


@needs_gl
def test_render_errors_are_one_line_and_exit_2(results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    cases = {
        ("--run", "nothing/*"): "matches no run",
        ("--run", "tight/qp", "--camera", "nope"): "has no such camera",
        ("--run", "tight/qp", "--size", "161x120"): "even width and height",
        ("--run", "tight/qp", "--start", "50"): "--start 50",
    }
    for args, message in cases.items():
        capsys.readouterr()
        assert main(["render", str(results), *args, "--out", str(tmp_path / "x.mp4")]) == 2
        err = capsys.readouterr().err
        assert message in err
        assert len(err.strip().splitlines()) == 1
    assert main(["render", str(results), "--run", "tight/qp", "--out", str(tmp_path / "x.avi")]) == 2
    assert "allowed: .mp4, .gif" in capsys.readouterr().err


def test_render_without_traces_says_how_to_write_them(results: Path, tmp_path: Path, capsys):
    """A folder as committed (results.csv, no traces) names the command that writes the traces."""
    folder = tmp_path / "committed"
    shutil.copytree(results, folder, ignore=shutil.ignore_patterns("traces"))
    assert main(["render", str(folder), "--run", "tight/qp", "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err.strip()
    config = json.loads((folder / "metadata.json").read_text())["config"]
    assert f"`redqp run {config} --out DIR` writes them, then `redqp render DIR --run tight/qp`" in err
    assert len(err.splitlines()) == 1


def test_view_refuses_headless_with_one_line(results: Path, monkeypatch: pytest.MonkeyPatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(results), "--run", "tight/qp"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "needs a display" in err
    assert "redqp render" in err


def test_viewer_clock_plays_pauses_and_scrubs():
    clock = Clock(0.0, 10.0, 0.0)
    clock.advance(2.5)
    assert clock.time == 2.5
    assert clock.playing
    clock.key(KEY_SPACE)
    clock.advance(1.0)
    assert clock.time == 2.5
    assert not clock.playing
    clock.key(KEY_RIGHT)
    assert clock.time == 3.5
    for _ in range(5):
        clock.key(KEY_LEFT)
    assert clock.time == 0.0  # clamped at the start
    clock.key(KEY_SPACE)
    clock.advance(20.0)
    assert clock.time == 10.0
    assert not clock.playing


def test_frame_times_cover_the_interval_at_the_asked_rate():
    t = frame_times(1.0, 3.0, fps=10.0, speed=2.0)
    assert len(t) == 11
    assert t[0] == 1.0
    assert t[-1] == pytest.approx(3.0)
    assert np.allclose(np.diff(t), 0.2)
    assert len(frame_times(1.0, 1.0, 30.0, 1.0)) == 1


def test_default_camera_sees_every_point_with_the_margin():
    """Every point projects inside the view (|X|, |Y| ≤ tan(fovy/2)·(d + Z), aspect on X), and one touches its edge."""
    rng = np.random.default_rng(3)
    points = rng.normal(size=(200, 3)) * [0.3, 0.1, 0.5] + [0.4, -0.2, 0.6]
    view = fit_view(points, azimuth=120.0, elevation=-25.0, fovy_deg=45.0, aspect=4 / 3)
    forward, up, right = camera_axes(view.azimuth, view.elevation)
    eye = np.asarray(view.lookat) - view.distance * forward
    rel = points - eye
    depth, x, y = rel @ forward, rel @ right, rel @ up
    tan = np.tan(np.radians(22.5))
    assert np.all(depth > 0)
    used = np.maximum(np.abs(y) / (tan * depth), np.abs(x) / (tan * 4 / 3 * depth))
    assert used.max() <= 1.0 + 1e-9
    assert used.max() > 0.8  # not further than it needs to be (the margin is 1.15)


def test_builtin_arms_render_with_their_own_coloured_geoms_and_menagerie_files_with_theirs():
    arm7 = mujoco.MjModel.from_xml_string(arm7_xml())
    links = {tuple(np.round(c, 3)) for c in arm7.geom_rgba[arm7.geom_bodyid > 0]}
    assert len(links) >= 8  # seven link colours and the joint-axis marks
    assert not np.any(arm7.geom_contype)
    assert not np.any(arm7.geom_conaffinity)
    assert geom_groups(arm7) == (0, 1, 2)
    assert not bare_bodies(arm7).any()
    panda = mujoco.MjModel.from_xml_path(str(MENAGERIE / "panda_nomesh.xml"))
    assert 3 in geom_groups(panda)  # only collision primitives left: show them
    gen3 = mujoco.MjModel.from_xml_path(str(MENAGERIE / "gen3_nomesh.xml"))
    assert bare_bodies(gen3)[1:].all()  # no geom at all: drawn as a skeleton


def test_rebuilt_robot_is_the_runs_own(results: Path):
    """The arm replayed is rebuilt from the trace's config: the tightened range included."""
    replay = load_replays(results, ["tight/qp"])[0]
    assert np.degrees(replay.robot.upper[2]) == pytest.approx(130.0)
    config = RunConfig.model_validate(yaml.safe_load(PAPER_JOINT_LIMITS.read_text()))
    assert rebuild_robot(config).n == replay.robot.n == 3


@needs_gl
def test_report_video_poster_and_links_kept_without_traces(results: Path, tmp_path: Path):
    """report.video writes an MP4 and its poster in figures/, linked from report.md, played in report.html.

    A copy without traces keeps the video, links it and writes the same report.
    """
    folder = tmp_path / "out"
    shutil.copytree(results, folder)
    assert main(["report", str(folder), "--jobs", "1"]) == 0
    video, poster = folder / "figures/video_tight__all.mp4", folder / "figures/video_tight__all.png"
    assert video.is_file()
    assert poster.is_file()
    assert iio.imread(video, index=None).shape[1:3] == (240, 640)
    assert Image.open(poster).size == (640, 240)
    md = (folder / "report.md").read_text()
    html = (folder / "report.html").read_text()
    assert "[![tight: video](figures/video_tight__all.png)](figures/video_tight__all.mp4)" in md
    assert '<video controls preload="none" poster="figures/video_tight__all.png"' in html
    assert '<source src="figures/video_tight__all.mp4" type="video/mp4">' in html
    before = {p.name: p.read_bytes() for p in [video, poster, folder / "report.md", folder / "report.html"]}
    shutil.rmtree(folder / "traces")
    assert main(["report", str(folder), "--jobs", "1"]) == 0
    after = {p.name: p.read_bytes() for p in [video, poster, folder / "report.md", folder / "report.html"]}
    assert after == before


def test_report_without_gl_warns_and_still_writes(results: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """No GL backend: one warning naming what to install; the report is written, without the video."""
    import redqp.render.video as video

    def no_gl(*_args: object) -> None:
        raise RenderError("no OpenGL backend for offscreen rendering (test); " + video.INSTALL_HINT)

    monkeypatch.setattr(video, "open_renderer", no_gl)
    folder = tmp_path / "out"
    shutil.copytree(results, folder)
    warnings: list[str] = []
    render_report(folder, jobs=1, warn=warnings.append)
    assert len(warnings) == 1
    assert "libegl1" in warnings[0]
    assert "libosmesa6" in warnings[0]
    assert (folder / "report.md").is_file()
    assert "video" not in (folder / "report.md").read_text()
    assert not list((folder / "figures").glob("*.mp4"))
    render_report(folder, jobs=1, videos=False, warn=warnings.append)  # --no-video: nothing tried
    assert len(warnings) == 1


@pytest.mark.parametrize(
    ("video", "message"),
    [
        ([], "report.video: an empty list; allowed: auto, or run names and glob patterns"),
        (["a/*", "a/*"], "report.video[1]: 'a/*' is listed twice"),
        ("all", "report.video"),
    ],
)
def test_report_video_setting_is_checked(tmp_path: Path, video: object, message: str, capsys):
    config = tmp_path / "c.yaml"
    comparison = {"name": "c", "experiments": {"e": str(PAPER_JOINT_LIMITS)}, "report": {"video": video}}
    config.write_text(yaml.safe_dump(comparison), encoding="utf-8")
    assert main(["validate", str(config)]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert str(config) in err


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is not None, reason="OSMesa is installed here")
def test_render_without_a_gl_library_says_what_to_install(results: Path, tmp_path: Path):
    """MUJOCO_GL=osmesa where libOSMesa is missing: exit 2, one line naming both Debian packages, no file."""
    out = tmp_path / "x.mp4"
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    command = [sys.executable, "-m", "redqp", "render", str(results), "--run", "tight/qp", "--out", str(out)]
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "no OpenGL backend" in lines[0]
    assert "libegl1" in lines[0]
    assert "libosmesa6" in lines[0]
    assert not out.exists()
    assert not list(tmp_path.iterdir())
