"""The benchmark itself: every measurement of ``redqp bench``, gathered into one JSON document.

All timings of one model are taken in one process and, where they are compared, interleaved
(:func:`~redqp.bench.timing.interleaved`): the bare ``mj_step`` with the full control steps, the
pseudoinverse with every QP outer loop and backend and with mink. The document holds tidy rows
(one per measured quantity) and the ``ratios`` and ``targets`` derived from them.

What each quantity times:

- ``mj_step``: one ``mujoco.mj_step`` of the plant model, from the state the full step starts in;
- ``outer``: one ``resolve`` of an outer loop on a recorded closed-loop state (the states of a
  run of the model under ``qp``, replayed in order, so warm starts see consecutive states);
- ``inner``: one torque of the model-based inner loop (11) at such a state;
- ``full_step``: one :meth:`~redqp.simulation.loop.ControlLoop.step`, the control period
  :func:`redqp.simulation.simulate` runs, without the trace recording: read ``q, q̇`` from the
  plant's ``MjData`` and check them, sample the reference, kinematics, outer step, inner-loop
  torque, the evaluation (task error, cost, limit violation, ``‖J‖₂``), saturation and ``mj_step``;
- ``runner_step``: a whole :func:`~redqp.simulation.simulate` run divided by its steps (the full
  step plus the trace recording and the tally);
- ``mink_solve_ik``: ``mink.solve_ik`` alone on mink's IK problem (position task and
  configuration limit) with mink's configuration already updated; ``mink_outer`` the whole
  :class:`~redqp.resolvers.mink_peer.MinkResolver` step; ``mink_problem`` redqp's ``qp`` outer
  loop on the same problem (same limit, no secondary task) and backend;
- ``collision_limit``: the collision limit's rows per step and mink's ``CollisionAvoidanceLimit``
  on the same pairs (:mod:`redqp.bench.collision`);
- ``stage``: the parts of one full step (:data:`~redqp.simulation.loop.STAGES`, the loop's
  ``on_stage`` hook) and of one QP outer step, measured inside it.
"""

from __future__ import annotations

import itertools
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import qpsolvers

from redqp.bench.batched import (
    BATCH_SIZES,
    COLLISION_BATCH,
    COLLISION_STEPS,
    HEADLINE,
    batched_ratios,
    binding_ratio,
    collision_batch_ratio,
    measure_batched,
    measure_binding,
    measure_collision_batch,
    scaling,
)
from redqp.bench.cases import GAIN, MODELS, PERIOD, mink_problem_resolvers, outer_cases, run_config
from redqp.bench.collision import collision_values, measure_collision
from redqp.bench.rows import TARGETS, Rows, ratios
from redqp.bench.timing import StageClock, Stats, Timed, interleaved, staged
from redqp.compose.build import RunSetup, build
from redqp.compose.build import run as run_config_trace
from redqp.config.comparison import load_plan
from redqp.config.schema import setting_name
from redqp.controllers.velocity import ModelBasedVelocityController
from redqp.registry import DEFAULT_BACKEND, PERSISTENT_BACKENDS
from redqp.report.metadata import collect_metadata
from redqp.resolvers.methods import CLOSED_FORM, QP_METHODS
from redqp.resolvers.pseudoinverse import task_velocity
from redqp.resolvers.qp import QPResolver
from redqp.simulation.loop import STAGES, ControlLoop

#: Where the paper comparison's plan lives, relative to the repository root.
PAPER_COMPARISON = Path("comparisons") / "paper" / "comparison.yaml"


@dataclass(frozen=True)
class BenchOptions:
    """How much to measure.

    Attributes:
        quick: The CI smoke setting (under 30 s): fewer models, backends and samples.
        models: Models measured.
        backends: QP backends measured with every QP method.
        rounds: Interleaved rounds (see :func:`~redqp.bench.timing.interleaved`).
        block: Consecutive timed calls of one function per round; ``rounds × block`` samples.
        record_steps: Closed-loop states recorded per model for the outer-loop replay.
        runner_steps: Steps of each timed :func:`simulate` run.
        paper_duration: Tracking time per paper run for the real-time factor; ``None``: as
            configured (the whole comparison).
        paper_runs: At most this many paper runs (``None``: all).
        comparison: The paper comparison's plan file.
        breakdown_models: Models whose full step is timed stage by stage.
        batch_sizes: Batch sizes of the batched engine measured (see :data:`~redqp.bench.batched.LARGEST_BATCH`).
        batch_steps: Control periods of each timed batched run.
        batch_rounds: Timed batched runs per model, method and batch size.
        binding_batch: Batch size of the binding case (:func:`~redqp.bench.batched.measure_binding`).
    """

    quick: bool = False
    models: tuple[str, ...] = MODELS
    backends: tuple[str, ...] = ()
    rounds: int = 40
    block: int = 25
    record_steps: int = 600
    runner_steps: int = 2000
    paper_duration: float | None = None
    paper_runs: int | None = None
    comparison: Path = PAPER_COMPARISON
    breakdown_models: tuple[str, ...] = ("paper_arm", "planar_30")
    batch_sizes: tuple[int, ...] = BATCH_SIZES
    batch_steps: int = 500
    batch_rounds: int = 3
    binding_batch: int = HEADLINE


def default_comparison() -> Path:
    """:data:`PAPER_COMPARISON` from the working directory, else from redqp's source checkout."""
    if PAPER_COMPARISON.is_file():
        return PAPER_COMPARISON
    checkout = Path(__file__).resolve().parents[3] / PAPER_COMPARISON
    return checkout if checkout.is_file() else PAPER_COMPARISON


def options(quick: bool = False, comparison: Path | None = None) -> BenchOptions:
    """The full benchmark, or the ``--quick`` one."""
    installed = tuple(b for b in qpsolvers.available_solvers)
    comparison = comparison or default_comparison()
    if quick:
        return BenchOptions(
            quick=True,
            models=("paper_arm", "planar_30"),
            backends=tuple(b for b in PERSISTENT_BACKENDS if b in installed),
            rounds=8,
            block=20,
            record_steps=160,
            runner_steps=300,
            paper_duration=0.5,
            paper_runs=4,
            comparison=comparison,
            breakdown_models=("paper_arm",),
            batch_sizes=(4, 64),
            batch_steps=100,
            batch_rounds=1,
            binding_batch=64,
        )
    preferred = [b for b in PERSISTENT_BACKENDS if b in installed]
    return BenchOptions(backends=(*preferred, *sorted(set(installed) - set(preferred))), comparison=comparison)


def unjudged(opts: BenchOptions) -> dict[str, str]:
    """The targets of :data:`TARGETS` a benchmark with ``opts`` measures but cannot judge, and why.

    A target is set on the full benchmark's conditions: the real-time factor on the whole paper
    comparison (a few runs of a fraction of a second are dominated by building them), the
    batched ratios at B = :data:`~redqp.bench.batched.HEADLINE` (smaller batches spread the
    batched period's fixed cost over fewer simulations). Empty for the full benchmark.
    """
    out: dict[str, str] = {}
    if opts.paper_duration is not None or opts.paper_runs is not None:
        runs = "all" if opts.paper_runs is None else str(opts.paper_runs)
        length = "" if opts.paper_duration is None else f" of {opts.paper_duration:g} s"
        out["realtime_factor_paper"] = (
            f"{runs} paper runs{length}, where building each run weighs; the target is the whole comparison"
        )
    if max(opts.batch_sizes) < HEADLINE:
        why = f"batches of up to {max(opts.batch_sizes)}; the target is at B = {HEADLINE}"
        for name in ("batched_pinv_step_over_mj_step", "batched_qp_step_over_mj_step", "batched_over_serial_pinv"):
            out[name] = why
    return out


def _log(message: str) -> None:
    print(f"[bench] {message}", file=sys.stderr, flush=True)


# -- closed-loop states ---------------------------------------------------------------------------


@dataclass
class _States:
    q: np.ndarray
    qd: np.ndarray
    t: np.ndarray
    v: np.ndarray


def _record(setup: RunSetup, steps: int) -> _States:
    trace = setup.simulate(steps * setup.config.control_period, with_approach=False)
    if trace.status != "ok":
        raise RuntimeError(f"the recording run of the benchmark failed: {trace.status}")
    return _States(trace["q"].copy(), trace["qd"].copy(), trace["t"].copy(), trace["v_d"].copy())


class _Replay:
    """Cycles through recorded states; :meth:`advance` (untimed) moves to the next one.

    The robot's kinematics are evaluated at the new state, as the control loop does before its
    outer step (so the robot's position-stage cache is where the step finds it).
    """

    def __init__(self, robot: Any, trajectory: Any, states: _States) -> None:
        self.robot = robot
        self.trajectory = trajectory
        self.states = states
        self.k = -1
        self.advance()

    def advance(self) -> None:
        self.k = (self.k + 1) % len(self.states.t)
        s = self.states
        self.q, self.qd, self.v = s.q[self.k], s.qd[self.k], s.v[self.k]
        self.ref = self.trajectory.sample(float(s.t[self.k]))
        self.state = self.robot.kinematics(self.q)


# -- the full step --------------------------------------------------------------------------------


def _loop(setup: RunSetup) -> ControlLoop:
    """The run's closed loop without the approach, reset: what :func:`simulate` steps."""
    loop = ControlLoop(
        setup.plant, setup.robot, setup.resolver, setup.inner, setup.trajectory, setup.q0,
        setup.config.control_period, None, setup.cost, setup.sensor,
    )  # fmt: skip
    loop.reset()
    return loop


def _stepper(loop: ControlLoop) -> Callable[[], object]:
    """``loop.step`` on consecutive periods ``k = 0, 1, …``."""
    step, periods = loop.step, itertools.count()
    return lambda: step(next(periods))


def _full_step_labels(backends: Sequence[str]) -> list[tuple[str, str, str]]:
    labels = [("pseudoinverse", "pseudoinverse", DEFAULT_BACKEND)]
    labels += [(f"qp/{b}", "qp", b) for b in backends if b in PERSISTENT_BACKENDS]
    labels.append((f"mink/{DEFAULT_BACKEND}", "mink", DEFAULT_BACKEND))
    return labels


def _measure_full_steps(model: str, opts: BenchOptions, rows: Rows) -> None:
    setups = {
        label: build(run_config(model, method, backend, duration=100.0))
        for label, method, backend in _full_step_labels(opts.backends)
    }
    steppers = {label: _stepper(_loop(setup)) for label, setup in setups.items()}
    first = next(iter(setups.values()))
    plant = first.plant
    n = first.robot.n
    scratch = mujoco.MjData(plant.model)

    def restore() -> None:  # the bare step starts from the state the closed loop is in
        mujoco.mj_copyData(scratch, plant.model, plant.data)

    funcs: dict[str, Timed] = {"mj_step": (restore, lambda: mujoco.mj_step(plant.model, scratch))}
    funcs.update({label: (None, stepper) for label, stepper in steppers.items()})
    stats = interleaved(funcs, opts.rounds, opts.block)
    rows.add(model, n, "mj_step", "mj_step", stats.pop("mj_step"))
    for label, st in stats.items():
        rows.add(model, n, "full_step", label, st)


def _measure_runner(model: str, opts: BenchOptions, rows: Rows, labels: Sequence[tuple[str, str, str]]) -> None:
    cp = PERIOD
    for label, method, backend in labels:
        per_step = []
        for _ in range(3):
            setup = build(run_config(model, method, backend, duration=opts.runner_steps * cp))
            t0 = time.perf_counter()
            setup.simulate(opts.runner_steps * cp, with_approach=False)
            per_step.append((time.perf_counter() - t0) / opts.runner_steps * 1e9)
        rows.add(model, setup.robot.n, "runner_step", label, Stats.of(np.array(per_step)))


def _measure_breakdown(model: str, opts: BenchOptions, rows: Rows, states: _States) -> None:
    backend = DEFAULT_BACKEND if DEFAULT_BACKEND in opts.backends else opts.backends[0]
    for label, method in ((f"qp/{backend}", "qp"), ("pseudoinverse", "pseudoinverse")):
        setup = build(run_config(model, method, backend, duration=100.0))
        loop = _loop(setup)
        clock = StageClock()
        loop.on_stage = clock
        stepper = _stepper(loop)

        def body(stamps: list[int], stepper: Callable[[], object] = stepper, clock: StageClock = clock) -> None:
            clock.start(stamps)
            stepper()

        stats = staged(len(STAGES), body, opts.rounds * opts.block, warmup=100)
        for stage, st in zip(STAGES, stats, strict=True):
            rows.add(model, setup.robot.n, "stage", label, st, stage=stage)
    _measure_qp_stages(model, opts, rows, backend, states)


def _measure_qp_stages(model: str, opts: BenchOptions, rows: Rows, backend: str, states: _States) -> None:
    """The stages of one QP outer step (:data:`QPResolver.STAGES`, its ``on_stage`` hook) on the recorded states.

    A step that falls back reports fewer stages; it is not a sample: the next state is taken.
    """
    setup = build(run_config(model, "qp", backend, duration=1.0))
    resolver = setup.resolver
    assert isinstance(resolver, QPResolver)
    replay = _Replay(setup.robot, setup.trajectory, states)
    clock = StageClock()
    resolver.on_stage = clock
    expected = len(QPResolver.STAGES) + 1

    def body(stamps: list[int]) -> None:
        for _ in range(len(states.t)):
            replay.advance()
            clock.start(stamps)
            resolver.resolve(replay.state, replay.ref, replay.qd)
            if len(stamps) == expected:
                return
        raise RuntimeError(f"{model}: every recorded state fell back; no QP stage to time")

    stats = staged(len(QPResolver.STAGES), body, opts.rounds * opts.block, warmup=100)
    for stage, st in zip(QPResolver.STAGES, stats, strict=True):
        rows.add(model, setup.robot.n, "qp_stage", f"qp/{backend}", st, stage=stage)


# -- the outer and inner loops --------------------------------------------------------------------


def _measure_outer(model: str, opts: BenchOptions, rows: Rows) -> _States:
    rec_backend = DEFAULT_BACKEND if DEFAULT_BACKEND in opts.backends else opts.backends[0]
    states = _record(build(run_config(model, "qp", rec_backend, duration=1.0)), opts.record_steps)
    setup = build(run_config(model, "qp", rec_backend, duration=1.0))  # a fresh robot, same model
    robot, trajectory = setup.robot, setup.trajectory
    cases, _ = outer_cases(robot, opts.backends, CLOSED_FORM + QP_METHODS)
    inner = ModelBasedVelocityController(robot, robot.n, setup.config.inner.kv, PERIOD)
    mink_backend = DEFAULT_BACKEND if DEFAULT_BACKEND in qpsolvers.available_solvers else rec_backend
    qp_mink, peer = mink_problem_resolvers(robot, mink_backend)
    _, bare = mink_problem_resolvers(robot, mink_backend)
    import mink

    funcs: dict[str, Timed] = {}

    def replayed(resolver: Any) -> Timed:
        replay = _Replay(robot, trajectory, states)
        return replay.advance, lambda: resolver.resolve(replay.state, replay.ref, replay.qd)

    for case in cases:
        funcs[f"outer:{case.label}"] = replayed(case.resolver)
    funcs[f"mink_problem:qp/{mink_backend}"] = replayed(qp_mink)
    funcs[f"mink_outer:mink/{mink_backend}"] = replayed(peer)

    bare_replay = _Replay(robot, trajectory, states)
    qpos = robot.mj_model.qpos0.copy()

    def prepare_bare() -> None:  # what MinkResolver.resolve does before mink.solve_ik
        bare_replay.advance()
        qpos[robot.qpos_adr] = bare_replay.q
        bare.configuration.update(qpos)
        u = task_velocity(robot.task, bare.gain, bare_replay.ref.x_d, bare_replay.ref.xd_dot, bare_replay.state.x)
        bare.frame_task.set_target(bare.frame_target(u))

    funcs[f"mink_solve_ik:mink/{mink_backend}"] = (
        prepare_bare,
        lambda: mink.solve_ik(
            bare.configuration, bare.tasks, bare.control_period, bare.solver, damping=bare.damping, limits=bare.limits
        ),
    )
    inner_replay = _Replay(robot, trajectory, states)

    def prepare_inner() -> None:
        inner_replay.advance()
        inner.reset()  # v̇_d by backward difference: keep it from differencing replayed commands

    funcs["inner:inner"] = (prepare_inner, lambda: inner.torque(inner_replay.q, inner_replay.qd, inner_replay.v))
    stats = interleaved(funcs, opts.rounds, opts.block)
    for key, st in stats.items():
        kind, _, label = key.partition(":")
        rows.add(model, robot.n, kind, label, st)
    # a resolver falling back would time its fallback: count its fallbacks over the recorded states
    for case in cases:
        replay = _Replay(robot, trajectory, states)
        case.resolver.reset()
        failed = 0
        for _ in range(len(states.t)):
            failed += bool(case.resolver.resolve(replay.state, replay.ref, replay.qd).failed)
            replay.advance()
        row = rows.get(model, "outer", case.label)
        assert row is not None
        row["fallbacks"] = failed
        row["states"] = len(states.t)
    return states


# -- the paper comparison ---------------------------------------------------------------------------


def _realtime(opts: BenchOptions) -> dict[str, Any]:
    plan = load_plan(opts.comparison)
    runs = list(plan.runs)
    if opts.paper_runs is not None:  # one run per method first: a representative subset
        by_method: dict[str, Any] = {}
        for r in runs:
            by_method.setdefault(setting_name(r.config.outer.method), r)
        runs = list(by_method.values())[: opts.paper_runs]
    simulated = 0.0
    wall = 0.0
    per_run = []
    for r in runs:
        config = r.config
        if opts.paper_duration is not None:
            config = config.model_copy(update={"duration": opts.paper_duration})
        t0 = time.perf_counter()
        trace = run_config_trace(config)
        elapsed = time.perf_counter() - t0
        sim = trace.length * config.control_period
        simulated += sim
        wall += elapsed
        per_run.append(
            {"run": r.name, "method": setting_name(config.outer.method), "simulated_s": sim, "wall_s": elapsed}
        )
    return {
        "comparison": str(opts.comparison),
        "runs": len(runs),
        "subset": opts.paper_runs is not None or opts.paper_duration is not None,
        "simulated_s": simulated,
        "wall_s": wall,
        "processes": 1,
        "factor": simulated / wall if wall > 0 else float("nan"),
        "per_run": per_run,
    }


def _machine() -> dict[str, Any]:
    meta = collect_metadata()
    meta["cpus"] = os.cpu_count()
    meta["load_average"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    meta["machine"] = platform.machine()
    return meta


def run_benchmark(opts: BenchOptions) -> dict[str, Any]:
    """Run every measurement and return the benchmark document (see the module docstring)."""
    start = time.perf_counter()
    meta = _machine()
    rows = Rows()
    for model in opts.models:
        _log(f"{model}: outer and inner loops")
        states = _measure_outer(model, opts, rows)
        _log(f"{model}: full steps and mj_step")
        _measure_full_steps(model, opts, rows)
        labels = [
            lab for lab in _full_step_labels(opts.backends) if lab[0] in ("pseudoinverse", f"qp/{DEFAULT_BACKEND}")
        ]
        _measure_runner(model, opts, rows, labels)
        if model in opts.breakdown_models:
            _measure_breakdown(model, opts, rows, states)
    for model in opts.models:
        _log(f"{model}: batched engine by batch size")
        measure_batched(model, rows, steps=opts.batch_steps, rounds=opts.batch_rounds, sizes=opts.batch_sizes)
    _log("paper_arm: the collision limit and mink's")
    measure_collision(rows, steps=opts.record_steps, rounds=opts.rounds, block=opts.block)
    _log(f"paper arm: batched qp with a binding limit, B = {opts.binding_batch}")
    measure_binding(rows, size=opts.binding_batch, rounds=opts.batch_rounds)
    _log(f"paper arm: batched qp with the collision limit beside a post, B = {COLLISION_BATCH}")
    measure_collision_batch(rows, rounds=opts.batch_rounds, steps=min(opts.batch_steps, COLLISION_STEPS))
    _log("paper comparison (real-time factor)")
    realtime = _realtime(opts)
    values, what = ratios(rows, realtime)
    engine, engine_what = batched_ratios(rows, opts.models)
    collision, collision_what = collision_values(rows)
    binding, binding_what = binding_ratio(rows)
    collision_batch, collision_batch_what = collision_batch_ratio(rows)
    values = values | engine | collision | binding | collision_batch
    what = what | engine_what | collision_what | binding_what | collision_batch_what
    targets = [
        {
            "name": t.name,
            "description": t.description,
            "bound": t.bound,
            "at_least": t.at_least,
            "value": values[t.name],
            "compares": what[t.name],
            "met": t.met(values[t.name]),
        }
        for t in TARGETS
    ]
    meta["load_average_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    meta["bench_wall_s"] = time.perf_counter() - start
    meta["quick"] = opts.quick
    meta["backends_measured"] = list(opts.backends)
    meta["models"] = list(opts.models)
    meta["samples_per_quantity"] = opts.rounds * opts.block
    meta["rounds"] = opts.rounds
    meta["block"] = opts.block
    return {
        "meta": meta,
        "ratios": values,
        "ratio_definitions": what,
        "targets": targets,
        "realtime": realtime,
        "results": rows.rows,
        "batch_scaling": scaling(rows),
        "gain": GAIN,
    }
