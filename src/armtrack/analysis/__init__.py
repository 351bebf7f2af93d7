"""The paper's Section 4 turned into numbers, for any robot.

* :func:`robot_constants` — m_m, m_M (eq. 3) and c_M (eq. 6) over a region of joint space,
  with where each was found and how it was searched.
* :func:`check_conditions`, :func:`certify` — the three sufficient conditions (after eq. 28),
  their margins and the certified level set V < V0_max of V (eq. 16); :func:`lyapunov_V`.
* :func:`empirical_region` — the region of attraction observed in simulation, next to the
  certified one (:func:`plot_region`).
* :func:`design_gains` — Λ1, K1, L_d that satisfy the conditions for a given initial radius.
* :func:`sampled_loop_check`, :func:`warn_if_unstable` — spectral radius of the linearised
  sampled (zero-order-hold) loop and its largest stable period.
"""

from armtrack.analysis.conditions import (
    FORMS,
    Certificate,
    Conditions,
    GainSet,
    certify,
    check_conditions,
    error_coordinates,
    lyapunov_V,
    paper_certificate_summary,
    required_k_m,
    required_l_m,
)
from armtrack.analysis.constants import Extremum, Region, RobotConstants, resolve_region, robot_constants
from armtrack.analysis.design import GainDesign, design_gains
from armtrack.analysis.empirical import EmpiricalRegion, empirical_region, initial_state_from_errors
from armtrack.analysis.region_plot import plot_region
from armtrack.analysis.sampled import (
    SampledCheck,
    SampledLoopWarning,
    check_loop,
    one_period_jacobian,
    sampled_loop_check,
    warn_if_unstable,
)

__all__ = [
    "FORMS",
    "Certificate",
    "Conditions",
    "EmpiricalRegion",
    "Extremum",
    "GainDesign",
    "GainSet",
    "Region",
    "RobotConstants",
    "SampledCheck",
    "SampledLoopWarning",
    "certify",
    "check_conditions",
    "check_loop",
    "design_gains",
    "empirical_region",
    "error_coordinates",
    "initial_state_from_errors",
    "lyapunov_V",
    "one_period_jacobian",
    "paper_certificate_summary",
    "plot_region",
    "required_k_m",
    "required_l_m",
    "resolve_region",
    "robot_constants",
    "sampled_loop_check",
    "warn_if_unstable",
]
