"""The ``redqp`` command line: run comparisons, regenerate reports, validate configs, list choices.

Usage::

    redqp run CONFIG.yaml [--out DIR] [--only NAME ...] [--jobs N] [--rerun] [--no-report]
                          [--strict] [--allow-failures] [--no-video]
                          [--executor local|dask] [--scheduler tcp://HOST:PORT] [--engine batched|serial]
    redqp report DIR [--jobs N] [--no-video]
    redqp validate CONFIG.yaml [CONFIG.yaml ...] [--strict]
    redqp inspect CONFIG_OR_MODEL [--keyframe NAME | --q-deg DEG ...] [--site NAME | --body NAME]
                  [--joints NAME ...] [--package-dir DIR ...] [--run NAME] [--json]
    redqp list [--defaults]
    redqp bench [--json FILE] [--quick] [--report DIR]
    redqp render DIR --run RUN [--run ...] [--out FILE.mp4|FILE.gif] [--fps F] [--size WxH] [--camera NAME]
                 [--start S] [--end S] [--speed X]
    redqp view DIR --run RUN [--speed X]

``python -m redqp`` is the same program. Exit codes (:data:`EXIT_CODES`, also in ``--help``):

- 0: success (for ``run``: every run ``ok``, or ``--allow-failures``);
- 1: redqp itself crashed (a Python traceback: a bug to report);
- 2: bad input: an invalid config (with ``--strict``, also one that cannot work as intended), an
  ``--only`` that matches nothing, a results folder that is a file, read-only, locked by another
  process or unreadable, bad arguments;
- 3: ``run`` finished but some run is not ``ok`` (``lost_tracking``, ``limit_violated``,
  ``solver_degraded``, ``diverged`` or ``error``; see the summary and results.csv);
- 130 / 143: interrupted by SIGINT / SIGTERM (finished runs are kept, the interrupted one is
  not; rerun the same command to resume).

Each subcommand is a handler ``_<name>`` (its docstring is the command's help) and a function
``_<name>_arguments`` adding its arguments, named together in :data:`COMMANDS`; a new subcommand
is one more :class:`Command` there. A handler imports what it runs inside itself (each such
import says ``# lazy:``): nothing may import MuJoCo before :func:`main` has chosen its GL backend
(:func:`redqp.render.backend.choose_backend`).
"""

from __future__ import annotations

import argparse
import gc
import inspect
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from redqp.errors import RedqpError
from redqp.interrupts import Interrupted, signals_raise
from redqp.progress import RunProgress
from redqp.registry import installed_solvers
from redqp.render.backend import choose_backend, has_display
from redqp.status import RunStatus
from redqp.version import __version__

if TYPE_CHECKING:
    from redqp.robots.inspection import Inspection

EXIT_OK = 0
EXIT_CRASH = 1
EXIT_BAD_INPUT = 2
EXIT_NOT_OK = 3

#: Every exit code with its meaning (the ``--help`` epilog).
EXIT_CODES: dict[int | str, str] = {
    EXIT_OK: "success (run: every run ok, or --allow-failures)",
    EXIT_CRASH: "redqp crashed (a traceback: please report it)",
    EXIT_BAD_INPUT: "bad input: config, --only, --out folder, arguments (--strict: also configs that cannot work)",
    EXIT_NOT_OK: "run: some run is not ok (lost_tracking, limit_violated, solver_degraded, diverged, error)",
    "130/143": "interrupted by SIGINT/SIGTERM; finished runs are kept, rerun to resume",
}

SubParsers = Any  # argparse._SubParsersAction, private in typeshed


def _error(message: str) -> None:
    """Print ``message`` to stderr, each of its lines (one problem each) led by ``error:``."""
    for line in message.splitlines() or [""]:
        print(f"error: {line}", file=sys.stderr)


# ---------------------------------------------------------------------------------------------
# run


def _run_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", type=Path, help="comparison or run config (YAML)")
    p.add_argument("--out", type=Path, help="output folder (default: results/<comparison name>)")
    p.add_argument("--only", nargs="+", metavar="NAME", help="only these runs: names, glob patterns or experiments")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (0: one per CPU; default 1)")
    p.add_argument("--rerun", action="store_true", help="recompute runs that are already complete")
    p.add_argument("--no-report", action="store_true", help="do not (re)write the report")
    p.add_argument("--no-video", action="store_true", help="write the report without rendering its videos")
    p.add_argument("--strict", action="store_true", help="refuse configs the control checks warn about (exit 2)")
    p.add_argument(
        "--allow-failures", action="store_true", help="exit 0 even when some run is not ok (default: exit 3)"
    )
    p.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="local: worker processes here (default); dask: Dask tasks (needs redqp[dask])",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="with --executor dask: a running scheduler, tcp://HOST:PORT (default: a local cluster of --jobs workers)",
    )
    # lazy: nothing may import MuJoCo before main() has chosen its GL backend
    from redqp.execution.batched import ENGINES

    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="batched",
        help="batched: runs that share robot, method, period and duration step in lockstep on mujoco.batch "
        "(default); serial: every run on its own loop",
    )


def _workers(jobs: int) -> int:
    """The worker processes ``--jobs`` asks for: ``jobs``, or one per CPU for 0."""
    if jobs < 0:
        raise _ArgumentError(f"--jobs {jobs}: must be >= 0 (0: one per CPU)")
    return jobs or os.cpu_count() or 1


def _warn(lines: Sequence[str]) -> None:
    for line in lines:
        _warn_one(line)


def _warn_one(line: str) -> None:
    print(f"warning: {line}", file=sys.stderr)


def _plural(count: int, word: str) -> str:
    return f"{count} {word}{'' if count == 1 else 's'}"


def _run(args: argparse.Namespace) -> int:
    """Run every run of a config, write results and the report.

    Run every run of a comparison (or a single run config) into an output folder: traces/,
    results.csv, metadata.json, then report.md, report.html and figures/. Runs already complete
    (same config, trace present) are skipped unless --rerun.
    """
    # lazy: nothing may import MuJoCo before main() has chosen its GL backend
    from redqp.config.comparison import load_plan
    from redqp.execution.dask_executor import check_executor
    from redqp.execution.execute import preflight, run_plan, select
    from redqp.report.metadata import collect_metadata, execution_metadata
    from redqp.results.store import ResultsStore

    jobs = _workers(args.jobs)
    check_executor(args.executor, args.scheduler)
    plan = load_plan(args.config)
    selected = select(plan, args.only)
    _warn(preflight(plan, selected, strict=args.strict))
    out = args.out if args.out is not None else Path("results") / plan.name
    store = ResultsStore(out)
    with store.lock():
        store.remove_temporaries()
        bars = RunProgress()
        started = time.perf_counter()

        def start(todo: int, skipped: int) -> None:
            nonlocal started
            if todo or not store.metadata_json.is_file():
                meta = {**collect_metadata(), "comparison": plan.name, "description": plan.description}
                meta["engine"] = args.engine
                store.write_metadata({**meta, "config": str(args.config)})
            bars.start(todo)
            started = time.perf_counter()

        try:
            outcome = run_plan(
                plan,
                store,
                selected,
                jobs=jobs,
                rerun=args.rerun,
                executor=args.executor,
                scheduler=args.scheduler,
                engine=args.engine,
                on_start=start,
                progress=bars.finished,
                run_progress=bars.step,
            )
        except Interrupted as stop:
            bars.close()
            print(
                f"\ninterrupted by {stop}: finished runs are kept in {store.results_csv}; "
                "run the same command again to resume",
                file=sys.stderr,
            )
            return stop.exit_code
        bars.close()
        if outcome.ran:
            names = set(outcome.ran)
            ran = [r for r in selected if r.name in names]
            record = execution_metadata(ran, time.perf_counter() - started, jobs, args.executor)
            store.write_metadata({**store.read_metadata(), "execution": record})
        if not args.no_report:
            from redqp.report.render import render_report  # lazy: matplotlib loads only when a report is written

            render_report(store.root, plan.report, jobs=jobs, videos=not args.no_video, warn=_warn_one)
    counts = ", ".join(f"{status.value} {count}" for status, count in outcome.counts().items())
    print(
        f"{_plural(len(selected), 'run')}: {len(outcome.ran)} ran, {len(outcome.skipped)} already complete"
        + (f"; {counts}" if counts else "")
        + f"; results in {store.results_csv}"
        + ("" if args.no_report else f", report in {store.root / 'report.md'}")
    )
    rows = {r["run"]: r for r in store.read_rows()}
    not_ok = [r.name for r in selected if outcome.statuses.get(r.name, RunStatus.OK) is not RunStatus.OK]
    for name in not_ok:
        row = rows[name]
        print(f"  {row['status']}: {name}: {row.get('detail', '')}", file=sys.stderr)
    return EXIT_NOT_OK if not_ok and not args.allow_failures else EXIT_OK


# ---------------------------------------------------------------------------------------------
# report, validate, list


def _report_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", type=Path, help="results folder written by `redqp run`")
    p.add_argument(
        "--jobs", type=int, default=0, help="worker processes drawing the figures (0: one per CPU; default 0)"
    )
    p.add_argument("--no-video", action="store_true", help="do not render the report's videos (existing ones stay)")


def _report(args: argparse.Namespace) -> int:
    """Regenerate the report of a results folder.

    Rewrite DIR/report.md, DIR/report.html and DIR/figures/ from DIR/results.csv,
    DIR/metadata.json and DIR/traces/ alone (identical bytes for identical results).
    """
    # lazy: nothing may import MuJoCo before main() has chosen its GL backend
    from redqp.report.render import render_report
    from redqp.results.store import ResultsStore

    jobs = _workers(args.jobs)
    store = ResultsStore(args.dir)
    if not store.results_csv.is_file():
        raise _ArgumentError(f"{args.dir}: no results.csv; allowed: a folder written by `redqp run`")
    with store.lock():
        paths = render_report(store.root, jobs=jobs, videos=not args.no_video, warn=_warn_one)
    print(f"wrote {paths[0]}, {paths[1]} and {len(paths) - 2} figures")
    return EXIT_OK


def _validate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", type=Path, nargs="+")
    p.add_argument("--strict", action="store_true", help="treat the control checks' warnings as errors (exit 2)")


def _validate(args: argparse.Namespace) -> int:
    """Check a config without running it.

    Load and validate comparison or run configs, expand them and build every run; print the run
    names with the estimated wall time and trace size, warnings about settings that cannot work as
    intended (gains against the control period, the reachable workspace, the start in the joint
    ranges and on the path, unbounded torques), or every problem of each file. Every file is
    checked, past a bad one; exit code 2 if any failed.
    """
    # lazy: nothing may import MuJoCo before main() has chosen its GL backend
    from redqp.compose.build import build
    from redqp.compose.checks import estimate
    from redqp.config.comparison import load_plan
    from redqp.execution.execute import preflight

    failed = 0
    for path in args.config:
        try:
            plan = load_plan(path)
            _warn(preflight(plan, plan.runs, strict=args.strict))
            estimates = [(run.name, *estimate(build(run.config))) for run in plan.runs]
        except RedqpError as exc:
            _error(str(exc))
            failed += 1
            continue
        print(f"{path}: ok, {_plural(len(plan.runs), 'run')}")
        for name, wall, size in estimates:
            print(f"  {name}  (~{wall:.3g} s, trace {size / 1e6:.3g} MB)")
    if failed and len(args.config) > 1:
        print(f"{failed} of {len(args.config)} files failed", file=sys.stderr)
    return EXIT_BAD_INPUT if failed else EXIT_OK


def _inspect_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", type=Path, help="a run config or comparison (YAML), or an MJCF/URDF file")
    start = p.add_mutually_exclusive_group()
    start.add_argument("--keyframe", metavar="NAME", help="start at this keyframe of the file")
    start.add_argument("--q-deg", type=float, nargs="+", metavar="DEG", help="start at these joint angles [deg]")
    tool = p.add_mutually_exclusive_group()
    tool.add_argument("--site", help="model file: the tool frame is this site")
    tool.add_argument("--body", help="model file: the tool frame is this body's origin")
    p.add_argument("--joints", nargs="+", metavar="NAME", help="model file: the joints a run controls (robot.joints)")
    p.add_argument(
        "--package-dir", type=Path, action="append", default=[], metavar="DIR", help="URDF: as robot.package_dirs"
    )
    p.add_argument("--run", metavar="NAME", help="comparison: the run to inspect (default: its first)")
    p.add_argument("--json", action="store_true", help="print JSON (angles in degrees) for scripts")


#: Suffixes of the files ``redqp inspect`` reads as model files (anything else: a config).
MODEL_SUFFIXES = (".xml", ".mjcf", ".urdf")


def _inspect(args: argparse.Namespace) -> int:
    """What a robot file holds, to write a config for it.

    Print the joints (type, range, continuous), what the plant makes of the actuators (the drive:
    kept, replaced or added torque inputs and their bounds), sites, bodies, keyframes, cameras,
    the contacts at the start and the tool's position and orientation (quaternion [w, x, y, z]
    and roll-pitch-yaw, R = Rz Ry Rx) at the start configuration: for a config its initial one
    (the first run of a comparison, or --run), for a model file a keyframe, --q-deg or qpos0.
    A model file also gets a run config to start from.
    """
    import json

    # lazy: nothing may import MuJoCo before main() has chosen its GL backend
    from redqp.robots.inspection import inspect_file
    from redqp.robots.toolframe import ToolFrame

    if not args.source.is_file():
        what = "a directory" if args.source.is_dir() else "no such file"
        raise _ArgumentError(f"{args.source}: {what}; allowed: a run config, a comparison or an MJCF/URDF file")
    if args.source.suffix.lower() in MODEL_SUFFIXES:
        tool = None
        if args.site is not None or args.body is not None:
            tool = ToolFrame(site=args.site, body=args.body)
        found = inspect_file(args.source, tool, args.joints, args.keyframe, args.q_deg, args.package_dir)
    else:
        for flag in ("site", "body", "joints"):
            if getattr(args, flag):
                raise _ArgumentError(f"--{flag} is for model files; a config sets robot.{flag}")
        if args.package_dir:
            raise _ArgumentError("--package-dir is for model files; a config sets robot.package_dirs")
        found = _inspect_config(args)
    if args.json:
        print(json.dumps(found.as_dict(), indent=1))
        return EXIT_OK
    print(found.text(), end="")
    if args.source.suffix.lower() in MODEL_SUFFIXES:
        print("\na run config to start from (save it in the current folder: robot.mjcf is relative to the config")
        print("file; then `redqp validate` and `redqp run` it):")
        print("".join(f"  {line}\n" for line in found.starter(str(args.source)).splitlines()), end="")
    return EXIT_OK


def _inspect_config(args: argparse.Namespace) -> Inspection:
    """:func:`_inspect` for a config: its run built, at its start or the one asked for."""
    import numpy as np

    # lazy: nothing may import MuJoCo before main() has chosen its GL backend
    from redqp.compose.build import build, tool_frame
    from redqp.config.comparison import load_plan
    from redqp.robots.inspection import inspect_robot

    plan = load_plan(args.source)
    names = [run.name for run in plan.runs]
    if args.run is not None and args.run not in names:
        raise _ArgumentError(f"--run {args.run!r}: no such run in {args.source}; allowed: {', '.join(names)}")
    run = plan.runs[names.index(args.run) if args.run is not None else 0]
    where = f"{args.source}: " + (f"run {run.name!r}: " if plan.is_comparison else "")
    try:
        setup = build(run.config)
    except RedqpError as exc:  # as `validate` says it: the file, the run, then the key
        raise _ArgumentError(f"{where}{exc}") from None
    robot, initial = setup.robot, run.config.initial
    keyframe = args.keyframe if args.q_deg is None else None
    if args.q_deg is not None:
        q, start = robot.check_q(np.radians(args.q_deg), "--q-deg"), "--q-deg"
    elif args.keyframe is not None:
        q, start = robot.keyframe(args.keyframe), f"keyframe {args.keyframe!r}"
    else:
        q, keyframe = setup.q0, initial.keyframe
        start = (
            f"initial.keyframe {keyframe!r}"
            if keyframe
            else "initial.q_deg"
            if initial.q_deg
            else "initial.ik on x_d(0)"
        )
    source = f"{args.source}" + (f", run {run.name!r}" if plan.is_comparison else "")
    return inspect_robot(robot, q, setup.plant.drive, (start, keyframe), tool_frame(run.config), source)


def _list_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--defaults", action="store_true", help="print the config keys and defaults (Markdown)")


def _list(args: argparse.Namespace) -> int:
    """Built-in robots, methods, costs and installed solvers.

    List the choices a config can name; --defaults prints every config key with its default.
    """
    # lazy: nothing may import MuJoCo before main() has chosen its GL backend
    from redqp.config.describe import schema_markdown
    from redqp.costs.factory import COSTS
    from redqp.resolvers.methods import METHODS
    from redqp.robots.registry import builtin_robot_names

    if args.defaults:
        print(schema_markdown(), end="")
        return EXIT_OK
    sections = {
        "robots": builtin_robot_names(),
        "methods": list(METHODS),
        "costs": list(COSTS),
        "solvers": installed_solvers(),
    }
    for title, items in sections.items():
        print(f"{title}: {', '.join(items) if items else '(none)'}")
    return EXIT_OK


# ---------------------------------------------------------------------------------------------
# bench


def _bench_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", type=Path, metavar="FILE", help="write the measurements and ratios (JSON)")
    p.add_argument("--quick", action="store_true", help="a smoke run under 30 s (fewer models, backends, samples)")
    p.add_argument("--report", type=Path, metavar="DIR", help="write DIR/README.md and DIR/step_time.png")
    p.add_argument(
        "--comparison",
        type=Path,
        default=None,
        help="the paper comparison's plan (default: comparisons/paper/comparison.yaml)",
    )


def _bench(args: argparse.Namespace) -> int:
    """Time the control step, its parts and the peers side by side.

    Time, in this process: the bare mj_step of each model, every outer loop with every installed
    backend, the inner loop, the full two-loop step, mink.solve_ik on the same IK problem, and the
    paper comparison's real-time factor. Prints the ratios; --json writes every measurement,
    --report writes README.md and a plot into DIR (`make bench`).
    """
    import json

    # lazy: nothing may import MuJoCo before main() has chosen its GL backend
    from redqp.bench import options, run_benchmark
    from redqp.bench.report import write_report
    from redqp.bench.suite import unjudged

    opts = options(quick=args.quick, comparison=args.comparison)
    if not opts.comparison.is_file():
        raise _ArgumentError(f"{opts.comparison}: no such comparison file; give --comparison PATH")
    document = run_benchmark(opts)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(document, indent=1, sort_keys=False) + "\n", encoding="utf-8")
    if args.report is not None:
        write_report(document, args.report)
    width = max(len(name) for name in document["ratios"])
    cannot = unjudged(opts)
    if opts.quick:
        print(
            f"--quick: indicative numbers ({opts.rounds} rounds of {opts.block} calls, models "
            f"{', '.join(opts.models)}); the targets are set on `make bench`, and --quick cannot judge "
            f"{len(cannot)} of them (marked)"
        )
    for target in document["targets"]:
        sign = ">=" if target["at_least"] else "<="
        verdict = "met" if target["met"] else f"NOT met; it compares {target['description']}"
        if target["name"] in cannot:
            verdict = f"not judged: {cannot[target['name']]}"
        print(f"{target['name']:<{width}}  {target['value']:8.2f}  (target {sign} {target['bound']:g}: {verdict})")
    return EXIT_OK


# ---------------------------------------------------------------------------------------------
# render, view


def _size(text: str) -> tuple[int, int]:
    """``WxH`` as (width, height) [px]."""
    width, sep, height = text.lower().partition("x")
    if not (sep and width.isdigit() and height.isdigit()):
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT in pixels, e.g. 640x480")
    return int(width), int(height)


def _render_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", type=Path, help="results folder written by `redqp run` (with its traces/)")
    p.add_argument(
        "--run",
        action="append",
        required=True,
        metavar="RUN",
        help="a run name or glob pattern of results.csv; repeat (or match several) for tiles side by side",
    )
    p.add_argument("--out", type=Path, help="the video, .mp4 or .gif (default: DIR/videos/<first run>.mp4)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    p.add_argument(
        "--size", type=_size, default=(640, 480), metavar="WxH", help="size of one tile [px] (default 640x480)"
    )
    p.add_argument(
        "--camera", metavar="NAME", help="a camera of the model's file (default: one framing the arm and path)"
    )
    p.add_argument("--start", type=float, help="first instant shown [s] of the run's time (default: its start)")
    p.add_argument("--end", type=float, help="last instant shown [s] (default: the end of the longest run)")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second of video (default 1)")


def _render(args: argparse.Namespace) -> int:
    """Render runs of a results folder into a video.

    Replay each run's trace on its own model (rebuilt from the run's config) offscreen, with the
    reference path, the tool's path and, for pose tasks, the desired and actual tool frames; several
    runs are tiles of one video, each labelled with its method and α. The same traces and options
    give the same bytes on one machine. Headless, it needs libEGL or OSMesa (see README).
    """
    # lazy: nothing may import MuJoCo before main() has chosen its GL backend
    from redqp.config.plan import UNSAFE
    from redqp.render.replay import load_replays
    from redqp.render.video import VideoOptions, write_video

    width, height = args.size
    options = VideoOptions(args.fps, width, height, args.camera, args.start, args.end, args.speed)
    if args.out is not None:
        options.check(args.out.suffix.lower())  # before the runs are loaded
    replays = load_replays(args.dir, args.run)
    out = args.out or args.dir / "videos" / f"{UNSAFE.sub('_', replays[0].name.replace('/', '__'))}.mp4"
    summary = write_video(replays, out, options)
    print(
        f"wrote {summary.path}: {_plural(summary.frames, 'frame')} of {summary.width}x{summary.height} at "
        f"{args.fps:g} fps, {_plural(len(replays), 'run')}"
    )
    return EXIT_OK


def _view_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", type=Path, help="results folder written by `redqp run` (with its traces/)")
    p.add_argument("--run", required=True, metavar="RUN", help="the run's name in results.csv")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second (default 1)")


def _view(args: argparse.Namespace) -> int:
    """Replay a run in MuJoCo's interactive viewer.

    Open the run's model in MuJoCo's viewer and replay its trace with the reference and tool paths:
    space plays or pauses, the right and left arrow keys step one second forward or back, Home goes
    to the start. Needs a display; headless, use `redqp render`.
    """
    if not has_display():
        raise _ArgumentError(
            "redqp view needs a display (DISPLAY and WAYLAND_DISPLAY are unset); headless, use `redqp render` "
            "for a video"
        )
    # lazy: nothing may import MuJoCo before main() has chosen its GL backend
    from redqp.render.replay import load_replays
    from redqp.render.viewer import view

    view(load_replays(args.dir, [args.run])[0], speed=args.speed)
    return EXIT_OK


# ---------------------------------------------------------------------------------------------

Handler = Callable[[argparse.Namespace], int]


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, the function adding its arguments, and its handler.

    The handler's docstring is the command's help: its first line the one-line help of
    ``redqp --help`` (lower-cased and without the full stop, as argparse's own help lines are),
    the paragraphs after it the description of ``redqp NAME --help``.
    """

    name: str
    arguments: Callable[[argparse.ArgumentParser], None]
    handler: Handler

    def register(self, sub: SubParsers) -> None:
        """Add this command's parser to ``sub``, with its arguments and its handler."""
        summary, _, details = (inspect.getdoc(self.handler) or "").partition("\n\n")
        brief = summary[:1].lower() + summary[1:].rstrip(".")
        p = sub.add_parser(self.name, help=brief, description=" ".join(details.split()))
        self.arguments(p)
        p.set_defaults(handler=self.handler)


#: Every subcommand, in the order of ``redqp --help``; add one to add a command.
COMMANDS = (
    Command("run", _run_arguments, _run),
    Command("report", _report_arguments, _report),
    Command("validate", _validate_arguments, _validate),
    Command("inspect", _inspect_arguments, _inspect),
    Command("list", _list_arguments, _list),
    Command("bench", _bench_arguments, _bench),
    Command("render", _render_arguments, _render),
    Command("view", _view_arguments, _view),
)


class _ArgumentError(RedqpError):
    """A command-line argument is invalid (exit code 2)."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(
        prog="redqp",
        description="Redundancy resolution compared on a MuJoCo plant: run comparisons and write reports.",
        epilog="exit codes:\n" + "\n".join(f"  {code:<8} {meaning}" for code, meaning in EXIT_CODES.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"redqp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (see the module docstring)."""
    choose_backend()  # before anything imports MuJoCo: its GL backend is fixed at import
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code) if isinstance(exc.code, int) else EXIT_BAD_INPUT
    try:
        with signals_raise():
            return int(args.handler(args))
    except RedqpError as exc:
        _error(str(exc))
        return EXIT_BAD_INPUT
    except Interrupted as stop:  # `run` says more itself; any other command stops here
        print(f"\ninterrupted by {stop}", file=sys.stderr)
        return stop.exit_code


def entry() -> NoReturn:
    """The ``redqp`` / ``python -m redqp`` entry point: exit with :func:`main`'s code.

    After an interrupt everything is already written and the lock released, so the process ends
    at once (:func:`os._exit` after a garbage collection and flushing stdout and stderr) instead
    of spending up to a second of a loaded machine on tearing down the interpreter's modules.
    """
    code = main()
    if code >= 128:
        gc.collect()  # frees a stopped worker pool, whose locks then leave the resource tracker
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    entry()
