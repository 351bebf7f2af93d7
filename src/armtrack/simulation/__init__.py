"""The closed loop: one run (:func:`simulate`, continuous or sampled) and many in lockstep
(:func:`simulate_batch`), their results, and the executors that spread many runs over processes
(:mod:`~armtrack.simulation.executors`)."""

from armtrack.simulation._validate import StiffLoopWarning
from armtrack.simulation.batch import simulate_batch
from armtrack.simulation.batch_result import BatchResult
from armtrack.simulation.result import CSV_FIELDS, Metrics, SimulationResult
from armtrack.simulation.simulate import MODES, InitialState, initial_state, simulate

__all__ = [
    "CSV_FIELDS",
    "MODES",
    "BatchResult",
    "InitialState",
    "Metrics",
    "SimulationResult",
    "StiffLoopWarning",
    "initial_state",
    "simulate",
    "simulate_batch",
]
