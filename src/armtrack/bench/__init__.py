"""``armtrack bench``: how fast armtrack runs its closed loops (:mod:`~armtrack.bench.measure`)."""

from armtrack.bench.measure import format_table, machine, online_latency, panda_setup, paper_setup, run_all

__all__ = ["format_table", "machine", "online_latency", "panda_setup", "paper_setup", "run_all"]
