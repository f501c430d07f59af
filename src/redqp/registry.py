"""The one list of joint-limit constraints and QP backends, and the collision limit's defaults.

Each limit type and backend is named here once, with what it promises; the config schema's
allowed values and defaults, the loader's cross-field rules, the solvers, the metrics, the reports
and their metadata, the benchmark and ``redqp list`` all read these tables. What builds each entry
lives with what it builds, keyed by the same names: the limits in :mod:`redqp.compose.factories`
(they are built from config sections), the persistent backend workspaces in
:mod:`redqp.resolvers.qp.backends`. The secondary costs and the outer-loop methods are each one
table of self-describing specs beside what they build (:data:`redqp.costs.factory.COSTS`,
:data:`redqp.resolvers.methods.METHODS`). This module imports no other part of redqp, so any
layer may read it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class LimitSpec:
    """A joint-limit constraint type of ``outer.limits``.

    Attributes:
        name: Its ``type`` in a config.
        keeps_ranges: Whether it keeps the joints inside their ranges (a velocity or
            acceleration bound alone does not).
        description: One line for humans.
    """

    name: str
    keeps_ranges: bool
    description: str


@dataclass(frozen=True)
class BackendSpec:
    """A :mod:`qpsolvers` backend (``outer.solver``), as redqp drives it.

    Attributes:
        name: Its qpsolvers name (and ``outer.solver`` value).
        distribution: The package that provides it (whose version ``metadata.json`` records).
        settings: The settings redqp applies unless a config overrides them
            (``outer.solver_settings``); ``None``: redqp has not tuned it and passes qpsolvers'
            defaults.
        preference: Its rank when redqp picks an installed backend itself (0 first; ``None``:
            never picked), fastest first (docs/peers.md).
        warm_start: Whether its qpsolvers wrapper uses ``initvals`` (others ignore or warn about it).
        persistent: Whether redqp keeps a persistent, warm-started workspace of it from step to
            step (:mod:`redqp.resolvers.qp.backends`) instead of going through qpsolvers.
        stateful: Whether that workspace carries state between solves (a failed solve is retried
            on a fresh one); ``False`` for a backend without a persistent workspace.
    """

    name: str
    distribution: str
    settings: Mapping[str, Any] | None = None
    preference: int | None = None
    warm_start: bool = False
    persistent: bool = False
    stateful: bool = False


# ---------------------------------------------------------------------------------------------
# Limits

#: The forms of the collision limit (:mod:`redqp.resolvers.qp.collision`).
COLLISION_FORMS = ("damper", "discrete_cbf", "cbf")
#: The safety distance d_s [m] of a collision limit whose ``distance`` is not given.
COLLISION_DISTANCE = 0.02
#: The influence distance d_i [m] of a collision limit whose ``influence`` is not given (and the
#: audit's for a run without a collision limit: the zone whose time ``influence_time`` counts).
COLLISION_INFLUENCE = 0.10

LIMITS: dict[str, LimitSpec] = {
    spec.name: spec
    for spec in (
        LimitSpec("position", True, "keep q inside its range within a horizon"),
        LimitSpec("velocity_damper", True, "slow joints down near their range's ends"),
        LimitSpec("velocity", False, "bound |q̇| [rad/s]"),
        LimitSpec("acceleration", False, "bound the change of q̇ per period [rad/s²]"),
        LimitSpec("collision", False, "keep geom pairs apart: bound how fast their distance closes"),
    )
}
RANGE_LIMITS = tuple(name for name, spec in LIMITS.items() if spec.keeps_ranges)


def installed_solvers() -> list[str]:
    """The qpsolvers backends importable here (empty when qpsolvers is missing)."""
    try:
        import qpsolvers
    except ImportError:
        return []
    return sorted(qpsolvers.available_solvers)


# ---------------------------------------------------------------------------------------------
# QP backends

#: Every qpsolvers backend redqp knows, by name. The tuned settings are chosen so that a ``qp``
#: equality solve agrees with the closed-form pseudoinverse of eq. (10) to 1e-7 [rad/s]:
#:
#: - ``osqp``: ``eps_abs = eps_rel = 1e-10``, up to 1e5 ADMM iterations, no polishing (OSQP 1.1
#:   prints a notice to stdout, whatever ``verbose``, each time polishing finds no active
#:   constraint: once per control step); ``raise_error=False`` so failure is reported through
#:   the status, not an exception.
#: - ``proxqp``: ``eps_abs = 1e-10``, ``eps_rel = 0`` (ProxQP's recommended absolute-only stop).
#: - ``piqp``: ``eps_abs = 1e-10``, ``eps_rel = 1e-12`` and the same on the duality gap
#:   (``eps_duality_gap_abs/rel``): residuals alone left ~3e-5 rad/s in ``v`` on active bounds.
#: - ``clarabel``: ``tol_gap_abs = tol_gap_rel = 1e-13``, ``tol_feas = 1e-11``,
#:   ``tol_ktratio = 1e-9``: the error in ``v`` scales as the square root of the gap, so 1e-10
#:   left ~2e-6 rad/s on active bounds.
#: - ``highs``: ``qp_regularization_value = 1e-12`` (its default 1e-7 Hessian regularisation
#:   biases ``v`` by ~1e-7), ``output_flag = False``, and ``time_limit = 1`` s as a guard:
#:   tightening its feasibility tolerances to 1e-10 made HiGHS loop for minutes.
#: - ``daqp``: ``primal_tol = 1e-10`` (its default 1e-6 accepts bound violations of 1e-6).
#: - ``quadprog``: none (a dual active-set method exact to round-off).
#:
#: The rest are known only by the package that provides them (for ``metadata.json``).
BACKENDS: dict[str, BackendSpec] = {
    spec.name: spec
    for spec in (
        # the tuned ones, in the order of preference (fastest first, docs/peers.md)
        BackendSpec("daqp", "daqp", preference=0, warm_start=True, persistent=True,
                    settings={"primal_tol": 1e-10}),
        BackendSpec("quadprog", "quadprog", preference=1, settings={}),
        BackendSpec("piqp", "piqp", preference=2,
                    settings={"eps_abs": 1e-10, "eps_rel": 1e-12, "eps_duality_gap_abs": 1e-10,
                              "eps_duality_gap_rel": 1e-12}),
        BackendSpec("proxqp", "proxsuite", preference=3, warm_start=True, persistent=True, stateful=True,
                    settings={"eps_abs": 1e-10, "eps_rel": 0.0}),
        BackendSpec("osqp", "osqp", preference=4, warm_start=True, persistent=True, stateful=True,
                    settings={"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": False, "max_iter": 100_000,
                              "raise_error": False}),
        BackendSpec("clarabel", "clarabel", preference=5,
                    settings={"tol_gap_abs": 1e-13, "tol_gap_rel": 1e-13, "tol_feas": 1e-11, "tol_ktratio": 1e-9}),
        BackendSpec("highs", "highspy", preference=6,
                    settings={"qp_regularization_value": 1e-12, "output_flag": False, "time_limit": 1.0}),
        # known by their package only
        BackendSpec("cvxopt", "cvxopt"),
        BackendSpec("ecos", "ecos"),
        BackendSpec("gurobi", "gurobipy"),
        BackendSpec("hpipm", "hpipm_python"),
        BackendSpec("jaxopt_osqp", "jaxopt"),
        BackendSpec("kvxopt", "kvxopt"),
        BackendSpec("mosek", "mosek"),
        BackendSpec("qpalm", "qpalm"),
        BackendSpec("qpax", "qpax"),
        BackendSpec("qpoases", "qpoases"),
        BackendSpec("qpswift", "qpSWIFT"),
        BackendSpec("scs", "scs"),
        BackendSpec("sip", "sip_python"),
    )
}  # fmt: skip
_RANKED = {spec.preference: name for name, spec in BACKENDS.items() if spec.preference is not None}
#: The backends redqp picks from itself, most preferred first (:func:`redqp.resolvers.qp.default_backend`).
BACKEND_PREFERENCE = tuple(_RANKED[rank] for rank in sorted(_RANKED))
#: The default ``outer.solver`` (and mink's, and the start's inverse kinematics'): the most preferred.
DEFAULT_BACKEND = BACKEND_PREFERENCE[0]
#: Backends with a persistent, warm-started workspace in redqp (the rest go through qpsolvers), by name.
PERSISTENT_BACKENDS = tuple(sorted(name for name, spec in BACKENDS.items() if spec.persistent))


def backend_spec(name: str) -> BackendSpec:
    """The spec of the backend ``name``; for a backend redqp does not know, an untuned one of that name."""
    return BACKENDS.get(name) or BackendSpec(name, name)


# ---------------------------------------------------------------------------------------------
# Costs

__all__ = [
    "BACKENDS",
    "BACKEND_PREFERENCE",
    "COLLISION_FORMS",
    "DEFAULT_BACKEND",
    "LIMITS",
    "PERSISTENT_BACKENDS",
    "RANGE_LIMITS",
    "BackendSpec",
    "LimitSpec",
    "backend_spec",
    "installed_solvers",
]
