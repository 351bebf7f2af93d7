"""The closed-loop simulator and its results."""

from armtrack.simulation.result import CSV_FIELDS, Metrics, SimulationResult
from armtrack.simulation.simulate import MODES, InitialState, initial_state, simulate

__all__ = ["CSV_FIELDS", "MODES", "InitialState", "Metrics", "SimulationResult", "initial_state", "simulate"]
