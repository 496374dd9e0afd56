"""The paper's theory, evaluated: the constants ``w``, ``theta``, Theorems 1, 2, 4 and Corollary 1,
``tau``, ``beta_1``, ``beta_2``, and the exact local stability of the sampled periodic loop (the
linearised one-period map).

Where each piece lives (every name is importable from here as well):

* ``w``, ``theta`` (Assumptions 2 and 4, labels ``as2``, ``as4``):
  :func:`robots_nash.model.operator.estimate_constants`.
* Theorem 1 (eq. ``csur``) and Corollary 1 (digraphs): :func:`.conditions.theorem1`.
* Theorem 2 (eq. ``dsur``, periodic) and eq. ``tau``: :func:`.conditions.theorem2`,
  :func:`.conditions.tau_bound`.
* Theorem 4 (eqs. ``eta`` and ``der``), ``beta_1``, ``beta_2``: :func:`.conditions.theorem4`,
  :func:`.conditions.event_betas`.
* Gains that meet Theorem 1, 2 or 4: :func:`.conditions.propose_gains`.
* Periodic communication exactly, near the NE (``rho(Delta)``, the limit ``Delta*``):
  :func:`.periodic.linearise_sampled_loop`, :func:`.periodic.periodic_stability_limit`.
* All of it for a scenario, as data and as the text ``robots-nash check`` prints:
  :func:`.report.theory_report`.

The pseudo-gradient calculus (Jacobians, ``w``, ``theta``, the pull's derivative) sits beside this
package, in :mod:`robots_nash.model.operator`: the NE solver (:mod:`robots_nash.model.nash`) needs it
for its step and the theory needs the NE solver, so the operator imports neither, the solver imports
the operator, and the theory imports both.
"""
from ..operator import (
    AUGMENTED_MAX_SIZE,
    STRUCTURED_MIN_COORDS,
    Constants,
    aggregative_constants_at,
    aggregative_jacobian,
    augmented_jacobian_norm,
    default_region,
    estimate_constants,
    estimate_gradient_jacobian,
    pseudo_gradient_jacobian,
    pseudo_gradient_lipschitz,
    pull_derivative,
)
from .conditions import Condition, TheoremCheck, event_betas, propose_gains, tau_bound, theorem1, theorem2, theorem4
from .periodic import (
    LoopLinearisation,
    PeriodicLimit,
    consensus_period_limit,
    default_max_period,
    grounded_consensus_period_limit,
    linearise_sampled_loop,
    periodic_spectral_radius,
    periodic_stability_limit,
)
from .report import (
    LINEARISATION_MAX_STATES,
    TheoryReport,
    periodic_linearisation_summary,
    periodic_text,
    theory_report,
)

__all__ = ["AUGMENTED_MAX_SIZE", "Condition", "Constants", "LINEARISATION_MAX_STATES", "LoopLinearisation",
           "PeriodicLimit", "STRUCTURED_MIN_COORDS", "TheoremCheck", "TheoryReport", "aggregative_constants_at",
           "aggregative_jacobian", "augmented_jacobian_norm", "consensus_period_limit",
           "default_max_period", "default_region", "estimate_constants", "estimate_gradient_jacobian",
           "event_betas", "grounded_consensus_period_limit", "linearise_sampled_loop", "pseudo_gradient_lipschitz",
           "periodic_linearisation_summary", "periodic_spectral_radius", "periodic_stability_limit",
           "periodic_text", "propose_gains", "pseudo_gradient_jacobian", "pull_derivative", "tau_bound", "theorem1",
           "theorem2", "theorem4", "theory_report"]
