"""Reference trajectories ``q_d(t), q̇_d(t), q̈_d(t)`` in joint coordinates, with a bound ``v_M``."""

from armtrack.trajectories.analytic import PAPER_CASES, ExponentialApproach, Sinusoid, paper_case
from armtrack.trajectories.base import Trajectory
from armtrack.trajectories.fourier import FourierSeries
from armtrack.trajectories.quintic import Quintic
from armtrack.trajectories.spec import parse_trajectory
from armtrack.trajectories.spline import END_VELOCITIES, Spline, load_waypoints_csv

__all__ = [
    "END_VELOCITIES",
    "PAPER_CASES",
    "ExponentialApproach",
    "FourierSeries",
    "Quintic",
    "Sinusoid",
    "Spline",
    "Trajectory",
    "load_waypoints_csv",
    "paper_case",
    "parse_trajectory",
]
