"""The closed loop: one run (:func:`simulate`, continuous or sampled) and many in lockstep
(:func:`simulate_batch`), how they run (:class:`SimulationSettings`, :class:`BatchSettings`), the
one sample period (:class:`~armtrack.simulation.period.Period`), their results, and the executors
that spread many runs over processes (:mod:`~armtrack.simulation.executors`)."""

from armtrack.simulation._validate import StiffLoopWarning
from armtrack.simulation.batch import simulate_batch
from armtrack.simulation.batch_result import BatchResult
from armtrack.simulation.period import ContinuousRhs, Period
from armtrack.simulation.result import CSV_FIELDS, Metrics, SimulationResult
from armtrack.simulation.settings import BatchSettings, SimulationSettings
from armtrack.simulation.simulate import MODES, InitialState, initial_state, simulate

__all__ = [
    "CSV_FIELDS",
    "MODES",
    "BatchResult",
    "BatchSettings",
    "ContinuousRhs",
    "InitialState",
    "Metrics",
    "Period",
    "SimulationResult",
    "SimulationSettings",
    "StiffLoopWarning",
    "initial_state",
    "simulate",
    "simulate_batch",
]
