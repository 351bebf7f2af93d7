"""Experiments: one closed-loop run of any arm on any reference, described once and checked once.

An :class:`Experiment` holds the robot, the reference trajectory, the gains of the controller
(eq. 14) and observer (eq. 15), the initial state and the simulation settings. Building one
validates everything (sizes, joint names, initial state and reference inside the joint
position limits, gains positive definite), so a run never starts on a bad description.

Experiment files are TOML (paths inside are relative to the file)::

    description = "Panda, fingers locked, sinusoid about the SRDF posture"
    [robot]
    example = "panda"                 # or: urdf = "arm.urdf", package_dirs = ["meshes"], srdf = "arm.srdf"
    lock = ["panda_finger_joint1", "panda_finger_joint2"]   # or a table: {panda_finger_joint1 = 0.02}
    [trajectory]
    family = "sinusoid"               # and that family's keys (see armtrack.trajectories.spec)
    amplitude = 0.2
    frequency = 0.25
    [gains]
    Lambda1 = 2.0                     # number, list (one per joint), matrix (list of lists) or text
    K1 = "mdiag:30"                   # K1 = 30 diag(M(q0))
    L_d = 30.0
    [initial_state]
    q0 = "offset:0.05"                # "reference", "neutral", "offset:X" or joint coordinates
    [simulation]
    mode = "sampled"                  # or "continuous"
    rate = 1000.0
    t_final = 10.0
    [output]
    dir = "armtrack-out/panda"

Optional sections name the parts of the loop (see :mod:`armtrack.parts.build`): ``[controller]``,
``[observer]``, ``[plant]``, ``[sensor]``, ``[actuator]`` and ``[model]`` (the controller's
model of the arm). Without them the run is the paper's controller and observer (backstepping,
linear observer) on the arm the URDF describes (the Pinocchio plant with its ``<dynamics damping
friction>``; ``[plant] type = "ideal"`` for the rigid body alone), exact measurements, no
actuator limits.

:func:`run_experiment` simulates and writes ``trajectory.csv``, ``summary.json``,
``tracking.png`` and ``errors.png``.

The package: :mod:`~armtrack.experiment.schema` (the Experiment and the file's sections),
:mod:`~armtrack.experiment.loading` (TOML → Experiment), :mod:`~armtrack.experiment.writing`
(run and write the outputs).
"""

from armtrack.experiment.loading import (
    MAX_EXPERIMENT_BYTES,
    experiment_from_dict,
    load_experiment,
    load_robot,
    parse_gains,
)
from armtrack.experiment.schema import (
    DEFAULT_OUT_ROOT,
    DEFAULT_SETTLE_TIME,
    FIGURE_FORMATS,
    GAIN_NAMES,
    MDIAG,
    PAPER_ARM,
    PAPER_GAINS,
    ROBOT_NAMES,
    SECTIONS,
    TOP_LEVEL_KEYS,
    Experiment,
    GainValue,
    StateValue,
    resolve_gain,
)
from armtrack.experiment.writing import (
    FIGURE_STEMS,
    OUTPUT_FILES,
    check_outputs,
    open_outputs,
    output_files,
    output_paths,
    run_experiment,
)
from armtrack.io.formats import CSV_DT  # the CSV spacing, kept importable from here

__all__ = [
    "CSV_DT",
    "DEFAULT_OUT_ROOT",
    "DEFAULT_SETTLE_TIME",
    "FIGURE_FORMATS",
    "FIGURE_STEMS",
    "GAIN_NAMES",
    "MAX_EXPERIMENT_BYTES",
    "MDIAG",
    "OUTPUT_FILES",
    "PAPER_ARM",
    "PAPER_GAINS",
    "ROBOT_NAMES",
    "SECTIONS",
    "TOP_LEVEL_KEYS",
    "Experiment",
    "GainValue",
    "StateValue",
    "check_outputs",
    "experiment_from_dict",
    "load_experiment",
    "load_robot",
    "open_outputs",
    "output_files",
    "output_paths",
    "parse_gains",
    "resolve_gain",
    "run_experiment",
]
