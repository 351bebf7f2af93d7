"""``armtrack compare``: the paper's scheme against the position-only alternatives, on ideal and
realistic loops, with fair tuning (robots → schemes → scenarios → runs → report). Schemes and
scenarios are tables of parts built by the registry, the runs go to the study executors."""

from armtrack.compare.comparison import Comparison, run_comparison
from armtrack.compare.robots import CASES, RobotCase, robot_case
from armtrack.compare.runner import Task, run_chunk, run_task
from armtrack.compare.scenarios import PRESETS, Scenario, load_scenarios, resolve_scenarios, scenario_from_table
from armtrack.compare.schemes import (
    BANDWIDTH_GRID,
    SAME_BANDWIDTH,
    SCHEMES,
    Scheme,
    resolve_schemes,
    rule_value,
    scheme_from_table,
)

__all__ = [
    "BANDWIDTH_GRID",
    "CASES",
    "PRESETS",
    "SAME_BANDWIDTH",
    "SCHEMES",
    "Comparison",
    "RobotCase",
    "Scenario",
    "Scheme",
    "Task",
    "load_scenarios",
    "resolve_scenarios",
    "resolve_schemes",
    "robot_case",
    "rule_value",
    "run_chunk",
    "run_comparison",
    "run_task",
    "scenario_from_table",
    "scheme_from_table",
]
