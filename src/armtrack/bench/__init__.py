"""``armtrack bench``: how fast armtrack runs its closed loops.

:mod:`~armtrack.bench.setups` (the arms, references and gains measured, and the hand-written
loop they are measured against) → :mod:`~armtrack.bench.measure` (the sections, ``run_all``)
and :mod:`~armtrack.bench.compiled` (the compiled period, continuous mode, MuJoCo, the floor),
both timed by :mod:`~armtrack.bench.timing` → :mod:`~armtrack.bench.table` (the printed tables).
"""

from armtrack.bench.measure import online_latency, run_all
from armtrack.bench.setups import Setup, bare_loop, panda_setup, paper_setup
from armtrack.bench.table import format_table
from armtrack.bench.timing import machine

__all__ = ["Setup", "bare_loop", "format_table", "machine", "online_latency", "panda_setup", "paper_setup", "run_all"]
