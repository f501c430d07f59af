"""The ``redqp`` command line: run comparisons, regenerate reports, validate configs, list choices.

Usage::

    redqp run CONFIG.yaml [--out DIR] [--only NAME ...] [--jobs N] [--rerun] [--no-report]
              [--executor local|dask] [--scheduler tcp://HOST:PORT]
    redqp report DIR
    redqp validate CONFIG.yaml
    redqp list [--defaults]
    redqp bench [--json FILE] [--quick] [--report DIR]

``python -m redqp`` is the same program. Exit codes: 0 success; 1 some run failed (its row has
status ``error: ...``; a diverged run is a result, not a failure); 2 bad input (an invalid config,
an ``--only`` that matches nothing, a results folder locked by another process or unreadable,
bad arguments); 130 / 143 interrupted by SIGINT / SIGTERM (finished runs are kept, rerun the same
command to resume).

Each subcommand is one ``_add_<name>`` function registering its parser and handler; a new
subcommand is one more function appended to :data:`COMMANDS`.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from redqp.errors import RedqpError

EXIT_OK = 0
EXIT_RUN_FAILED = 1
EXIT_BAD_INPUT = 2

SubParsers = Any  # argparse._SubParsersAction, private in typeshed


def _error(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)


# ---------------------------------------------------------------------------------------------
# run


def _add_run(sub: SubParsers) -> None:
    p = sub.add_parser(
        "run",
        help="run every run of a config, write results and the report",
        description="Run every run of a comparison (or a single run config) into an output folder: "
        "traces/, results.csv, metadata.json, then report.md, report.html and figures/. Runs already "
        "complete (same config, trace present) are skipped unless --rerun.",
    )
    p.add_argument("config", type=Path, help="comparison or run config (YAML)")
    p.add_argument("--out", type=Path, help="output folder (default: results/<comparison name>)")
    p.add_argument("--only", nargs="+", metavar="NAME", help="only these runs: names, glob patterns or experiments")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (0: one per CPU; default 1)")
    p.add_argument("--rerun", action="store_true", help="recompute runs that are already complete")
    p.add_argument("--no-report", action="store_true", help="do not (re)write the report")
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
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from redqp.config.comparison import load_plan
    from redqp.report.metadata import collect_metadata
    from redqp.report.render import render_report
    from redqp.results.dask_executor import check_executor
    from redqp.results.execute import Interrupted, preflight, run_plan, select
    from redqp.results.store import ResultsStore

    if args.jobs < 0:
        raise _ArgumentError(f"--jobs {args.jobs}: must be >= 0 (0: one per CPU)")
    jobs = args.jobs or os.cpu_count() or 1
    check_executor(args.executor, args.scheduler)
    plan = load_plan(args.config)
    selected = select(plan, args.only)
    preflight(plan, selected)
    out = args.out if args.out is not None else Path("results") / plan.name
    store = ResultsStore(out)
    with store.lock():
        store.remove_temporaries()
        bar: Any = None

        def start(todo: int, skipped: int) -> None:
            nonlocal bar
            if todo or not store.metadata_json.is_file():
                meta = {**collect_metadata(), "comparison": plan.name, "description": plan.description}
                store.write_metadata({**meta, "config": str(args.config)})
            bar = tqdm(total=todo, desc="redqp run", unit="run", disable=None, file=sys.stderr)

        try:
            outcome = run_plan(
                plan,
                store,
                selected,
                jobs=jobs,
                rerun=args.rerun,
                executor=args.executor,
                scheduler=args.scheduler,
                on_start=start,
                progress=lambda count: bar.update(count - bar.n),
            )
        except Interrupted as stop:
            print(
                f"\ninterrupted by {stop}: finished runs are kept in {store.results_csv}; "
                "run the same command again to resume",
                file=sys.stderr,
            )
            return stop.exit_code
        finally:
            if bar is not None:
                bar.close()
        if not args.no_report:
            render_report(store.root)
    print(
        f"{len(selected)} runs: {len(outcome.ran)} ran, {len(outcome.skipped)} already complete, "
        f"{len(outcome.failed)} failed; results in {store.results_csv}"
        + ("" if args.no_report else f", report in {store.root / 'report.md'}")
    )
    for name in outcome.failed:
        row = next(r for r in store.read_rows() if r["run"] == name)
        print(f"  failed: {name}: {row['status']}", file=sys.stderr)
    return EXIT_RUN_FAILED if outcome.failed else EXIT_OK


# ---------------------------------------------------------------------------------------------
# report, validate, list


def _add_report(sub: SubParsers) -> None:
    p = sub.add_parser(
        "report",
        help="regenerate the report of a results folder",
        description="Rewrite DIR/report.md, DIR/report.html and DIR/figures/ from DIR/results.csv, "
        "DIR/metadata.json and DIR/traces/ alone (identical bytes for identical results).",
    )
    p.add_argument("dir", type=Path, help="results folder written by `redqp run`")
    p.set_defaults(handler=_report)


def _report(args: argparse.Namespace) -> int:
    from redqp.report.render import render_report
    from redqp.results.store import ResultsStore

    store = ResultsStore(args.dir)
    if not store.results_csv.is_file():
        raise _ArgumentError(f"{args.dir}: no results.csv; allowed: a folder written by `redqp run`")
    with store.lock():
        paths = render_report(store.root)
    print(f"wrote {paths[0]}, {paths[1]} and {len(paths) - 2} figures")
    return EXIT_OK


def _add_validate(sub: SubParsers) -> None:
    p = sub.add_parser(
        "validate",
        help="check a config without running it",
        description="Load and validate a comparison or run config, expand it and build every run; "
        "print the run names, or the first problem (exit code 2).",
    )
    p.add_argument("config", type=Path)
    p.set_defaults(handler=_validate)


def _validate(args: argparse.Namespace) -> int:
    from redqp.config.comparison import load_plan
    from redqp.results.execute import preflight

    plan = load_plan(args.config)
    preflight(plan, plan.runs)
    print(f"{args.config}: ok, {len(plan.runs)} run{'s' if len(plan.runs) != 1 else ''}")
    for run in plan.runs:
        print(f"  {run.name}")
    return EXIT_OK


def _add_list(sub: SubParsers) -> None:
    p = sub.add_parser(
        "list",
        help="built-in robots, methods, costs and installed solvers",
        description="List the choices a config can name; --defaults prints every config key with its default.",
    )
    p.add_argument("--defaults", action="store_true", help="print the config keys and defaults (Markdown)")
    p.set_defaults(handler=_list)


def _list(args: argparse.Namespace) -> int:
    from redqp.config.loader import installed_solvers, schema_markdown
    from redqp.config.schema import COSTS, METHODS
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


def _add_bench(sub: SubParsers) -> None:
    p = sub.add_parser(
        "bench",
        help="time the control step, its parts and the peers side by side",
        description="Time, in this process: the bare mj_step of each model, every outer loop with every "
        "installed backend, the inner loop, the full two-loop step, mink.solve_ik on the same IK problem, "
        "and the paper comparison's real-time factor. Prints the ratios; --json writes every measurement, "
        "--report writes README.md and a plot into DIR (`make bench`).",
    )
    p.add_argument("--json", type=Path, metavar="FILE", help="write the measurements and ratios (JSON)")
    p.add_argument("--quick", action="store_true", help="a smoke run under 30 s (fewer models, backends, samples)")
    p.add_argument("--report", type=Path, metavar="DIR", help="write DIR/README.md and DIR/step_time.png")
    p.add_argument(
        "--comparison",
        type=Path,
        default=None,
        help="the paper comparison's plan (default: comparisons/paper/comparison.yaml)",
    )
    p.set_defaults(handler=_bench)


def _bench(args: argparse.Namespace) -> int:
    import json

    from redqp.bench import options, run_benchmark
    from redqp.bench.report import write_report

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
    for target in document["targets"]:
        sign = ">=" if target["at_least"] else "<="
        verdict = "met" if target["met"] else "NOT met"
        print(f"{target['name']:<{width}}  {target['value']:8.2f}  (target {sign} {target['bound']:g}: {verdict})")
    return EXIT_OK


# ---------------------------------------------------------------------------------------------

#: Functions that each register one subcommand (parser + ``handler``); add one to add a command.
COMMANDS: list[Callable[[SubParsers], None]] = [_add_run, _add_report, _add_validate, _add_list, _add_bench]


class _ArgumentError(RedqpError):
    """A command-line argument is invalid (exit code 2)."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand of :data:`COMMANDS`."""
    from redqp import __version__

    parser = argparse.ArgumentParser(
        prog="redqp",
        description="Redundancy resolution compared on a MuJoCo plant: run comparisons and write reports.",
    )
    parser.add_argument("--version", action="version", version=f"redqp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (see the module docstring)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code) if isinstance(exc.code, int) else EXIT_BAD_INPUT
    try:
        return int(args.handler(args))
    except RedqpError as exc:
        _error(str(exc))
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
