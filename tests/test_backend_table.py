"""The QP backends are one table (:data:`redqp.registry.BACKENDS`); the solvers, schema, metadata and bench read it."""

from __future__ import annotations

from importlib import metadata as importlib_metadata

import qpsolvers
import qpsolvers.solvers

from redqp.bench import tables
from redqp.config.schema import OuterConfig
from redqp.registry import BACKEND_PREFERENCE, BACKENDS, DEFAULT_BACKEND, PERSISTENT_BACKENDS, backend_spec
from redqp.report.metadata import collect_metadata
from redqp.resolvers.mink_peer import MinkResolver
from redqp.resolvers.qp import QpsolversSolver, default_backend
from redqp.resolvers.qp.backends import PERSISTENT


def test_every_backend_of_the_table_is_a_qpsolvers_backend() -> None:
    """Each name is one qpsolvers can drive (its ``<name>_solve_problem`` exists, ``None`` when not installed)."""
    unknown = [name for name in BACKENDS if not hasattr(qpsolvers.solvers, f"{name}_solve_problem")]
    assert unknown == []
    assert all(spec.name == name for name, spec in BACKENDS.items())


def test_every_installed_backend_is_in_the_table_with_its_package() -> None:
    """An installed backend is known, and its ``distribution`` is an installed package (metadata.json's version)."""
    installed = list(qpsolvers.available_solvers)
    assert installed
    assert [name for name in installed if name not in BACKENDS] == []
    for name in installed:
        assert importlib_metadata.version(BACKENDS[name].distribution)


def test_metadata_records_each_installed_backend_by_its_package() -> None:
    """``metadata.json`` names every installed backend with the version of the package the table names."""
    backends = collect_metadata()["backends"]
    assert sorted(backends) == sorted(qpsolvers.available_solvers)
    assert "not installed" not in backends.values()


def test_persistent_backends_have_a_workspace_and_only_they() -> None:
    """The persistent backends are those :mod:`redqp.resolvers.qp.backends` builds; the stateful ones are among them."""
    assert set(PERSISTENT) == set(PERSISTENT_BACKENDS)
    assert all(BACKENDS[name].persistent for name in BACKENDS if BACKENDS[name].stateful)
    assert all(BACKENDS[name].warm_start for name in PERSISTENT_BACKENDS)


def test_preference_ranks_are_distinct_and_only_of_tuned_backends() -> None:
    """Each rank is used once (a repeated one would drop a backend); redqp picks only backends it has tuned."""
    ranked = [spec for spec in BACKENDS.values() if spec.preference is not None]
    assert len(BACKEND_PREFERENCE) == len(ranked)
    assert {spec.name for spec in ranked} == {spec.name for spec in BACKENDS.values() if spec.settings is not None}
    assert BACKEND_PREFERENCE[0] == DEFAULT_BACKEND


def test_the_defaults_are_the_table_s() -> None:
    """``outer.solver``, mink's solver and the automatic choice default to the table's first preference."""
    assert OuterConfig().solver == DEFAULT_BACKEND
    assert MinkResolver.__init__.__defaults__ is not None
    assert DEFAULT_BACKEND in MinkResolver.__init__.__defaults__
    if DEFAULT_BACKEND in qpsolvers.available_solvers:
        assert default_backend() == DEFAULT_BACKEND


def test_the_solver_applies_the_table_s_settings_and_flags() -> None:
    """:class:`QpsolversSolver` takes a backend's tuned settings (overridable) and its warm-start and state flags."""
    name = next(n for n in PERSISTENT_BACKENDS if n in qpsolvers.available_solvers)
    spec = BACKENDS[name]
    solver = QpsolversSolver(name)
    assert spec.settings is not None
    assert solver.settings == dict(spec.settings)
    assert (solver.warm_start, solver.persistent, solver.stateful) == (spec.warm_start, True, spec.stateful)
    key = next(iter(spec.settings))
    assert QpsolversSolver(name, **{key: 0.5}).settings[key] == 0.5


def test_an_unknown_backend_is_untuned() -> None:
    """A name outside the table gets no settings, no warm start, no persistent workspace."""
    spec = backend_spec("nosuch")
    assert (spec.settings, spec.preference, spec.warm_start, spec.persistent) == (None, None, False, False)


def test_the_bench_keys_name_the_backend_the_bench_runs() -> None:
    """The bench runs its reference rows on the default backend; the keys its tables read name that backend."""
    read = {label for _, label in tables._BEFORE_AFTER} | {label for _, label, _ in tables._PEER_ROWS}
    assert {f"qp/{DEFAULT_BACKEND}", f"mink/{DEFAULT_BACKEND}"} <= read
