"""Per-step QP outer loops: formulations, velocity limits, the solver layer and the resolver.

- :mod:`.inputs` holds what a formulation is built from (:class:`QPInputs`, :class:`QPWeights`);
- :mod:`.limits` turns joint limits into velocity bounds, and :mod:`.limit_set` intersects them
  (for one state, or for a stack of runs' states at once);
- :mod:`.formulations` writes the built-in QPs into workspaces (and derives their
  :class:`qpsolvers.Problem`); :mod:`.plugins` is the interface for users' own;
- :mod:`.workspace` holds one QP's preallocated arrays (or a stack of them, one per run of a
  batch); :mod:`.assembly` brings any formulation's problem into one;
- :mod:`.checks` validates problems and checks answers; :mod:`.solvers` and :mod:`.backends`
  call a backend;
- :mod:`.resolver` runs them as :class:`QPResolver`, with a documented fallback.
"""

from redqp.resolvers.qp.assembly import InPlaceFormulation, StructuredAssembler
from redqp.resolvers.qp.checks import PrimalResiduals, check_solution, primal_residuals, validate_problem
from redqp.resolvers.qp.formulations import (
    FORMULATIONS,
    BuiltinFormulation,
    HierarchyFormulation,
    as_formulation,
    formulation_from_name,
    hierarchy_target,
    qp,
    qp_hierarchy,
    qp_hierarchy_level1,
    qp_hierarchy_level2,
    qp_slack,
    qp_soft,
)
from redqp.resolvers.qp.inputs import QPInputs, QPWeights, weight_matrix
from redqp.resolvers.qp.limit_set import LimitSet, as_limit_set
from redqp.resolvers.qp.limits import (
    AccelerationLimit,
    Bounds,
    ElementwiseLimit,
    Limit,
    PositionLimit,
    VelocityDamper,
    VelocityLimit,
)
from redqp.resolvers.qp.plugins import (
    CustomFormulation,
    Formulation,
    StagedFormulation,
    velocity_and_slack,
    velocity_only,
)
from redqp.resolvers.qp.resolver import WEIGHT_ALIASES, QPResolver, fallback_velocity, weights_from_mapping
from redqp.resolvers.qp.solvers import (
    CallableSolver,
    QPSolver,
    QpsolversSolver,
    ReducedProblem,
    as_solver,
    default_backend,
    eliminate_fixed_variables,
)
from redqp.resolvers.qp.workspace import QPWorkspace

__all__ = [
    "FORMULATIONS",
    "WEIGHT_ALIASES",
    "AccelerationLimit",
    "Bounds",
    "BuiltinFormulation",
    "CallableSolver",
    "CustomFormulation",
    "ElementwiseLimit",
    "Formulation",
    "HierarchyFormulation",
    "InPlaceFormulation",
    "Limit",
    "LimitSet",
    "PositionLimit",
    "PrimalResiduals",
    "QPInputs",
    "QPResolver",
    "QPSolver",
    "QPWeights",
    "QPWorkspace",
    "QpsolversSolver",
    "ReducedProblem",
    "StagedFormulation",
    "StructuredAssembler",
    "VelocityDamper",
    "VelocityLimit",
    "as_formulation",
    "as_limit_set",
    "as_solver",
    "check_solution",
    "default_backend",
    "eliminate_fixed_variables",
    "fallback_velocity",
    "formulation_from_name",
    "hierarchy_target",
    "primal_residuals",
    "qp",
    "qp_hierarchy",
    "qp_hierarchy_level1",
    "qp_hierarchy_level2",
    "qp_slack",
    "qp_soft",
    "validate_problem",
    "velocity_and_slack",
    "velocity_only",
    "weight_matrix",
    "weights_from_mapping",
]
