"""Many closed loops in lockstep on Pinocchio's parallel algorithms (``rneaInParallel``,
``abaInParallel``): sweeps over initial states, gains or trajectory parameters."""

from armtrack.batch.engine import GainSet, simulate_batch
from armtrack.batch.result import BatchResult

__all__ = ["BatchResult", "GainSet", "simulate_batch"]
