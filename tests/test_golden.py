"""The numbers a restructuring keeps: every run of ``tests/golden/generate.py`` (experiment
files with every registered part, batches, the online Tracker, the sampled-loop check; paper
arm, Panda, Kinova; compiled and Python sample periods) against ``tests/golden/golden.npz``,
written by the code before the structure issue.

On the platform that wrote the file (same CPU model, numpy and Pinocchio) every series must be
identical to the last bit (SHA-256 of its float64 values); elsewhere the stored samples must
agree to round-off (a different CPU may take other SIMD paths in numpy and Eigen).
"""

from __future__ import annotations

import importlib.util
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import generate

#: the compiled sample period is built, and not disabled for this test run
COMPILED = importlib.util.find_spec("_armtrack_native") is not None and os.environ.get("ARMTRACK_NO_NATIVE", "") in (
    "",
    "0",
)

STORED = np.load(generate.GOLDEN)
META = json.loads(str(STORED["__meta__"]))
SAME_PLATFORM = META["platform"] == generate.platform_key()


def _cases() -> list:
    out = []
    for case, python in generate.cases():
        marks = [] if python else [pytest.mark.skipif(not COMPILED, reason="compiled period not built or disabled")]
        out.append(pytest.param(case, python, id=f"{case}-{'py' if python else 'native'}", marks=marks))
    return out


#: the cases whose parts gained a compiled form after the runs were stored: their ``native/``
#: entries were produced by the Python fallback (the parts had no compiled form then) and now
#: run in C++, the same arithmetic in another order (Eigen instead of numpy, ABA in Pinocchio's
#: WORLD convention), so they agree with the stored run to round-off, not to the bit: positions
#: to 1e-12 rad, velocities and torques to 1e-10 of their size (as tests/test_native.py holds the
#: compiled path to the Python one); the time and the reference stay identical to the bit
NEWLY_COMPILED = (
    "paper_model_based",
    "paper_backward_difference",
    "paper_kalman",
    "paper_high_gain",
    "paper_true_velocity",
    "paper_computed_torque",
    "paper_pd_gravity",
    "paper_slotine_li",
)
TOL_Q = 1e-12  # rad
#: of those, the runs behind an encoder on the rigid arm (no friction): the controller sees
#: quantised samples, blind to differences of 1e-15 rad, so the arm runs open loop at that scale
#: and its dynamics amplify round-off ~1e4-fold over the 2 s: the Python path itself moves by
#: 1e-11 to 3e-11 rad when q(0) moves by 1e-15 rad. There each series of the compiled run is held
#: within 20 times the Python path's own spread, measured here, instead of 1e-12 rad
BEHIND_AN_ENCODER = ("paper_model_based", "paper_backward_difference", "paper_kalman")


def _python_spread(case: str) -> dict[str, float]:
    """How far each series of the Python path moves (its units) when q(0) moves by 1e-15 rad on
    joint 1, by the name of the series."""
    tables = json.loads(json.dumps(generate.EXPERIMENTS[case]))
    assert "initial_state" not in tables  # q(0) = 0 by default
    tables["initial_state"] = {"q0": [1e-15, 0.0]}
    from armtrack.experiment import experiment_from_dict

    with generate.python_path(True):
        nudged = experiment_from_dict(tables).simulate()
    return {
        k: float(np.abs(generate.thin(np.asarray(getattr(nudged, k))) - STORED[f"py/{case}/{k}"]).max())
        for k in ("q", "q_hat", "v", "v_hat", "tau")
    }


def _round_off(key: str, got: np.ndarray, stored: np.ndarray, spread: float) -> None:
    """The newly compiled runs against the stored samples (every STRIDE-th; see NEWLY_COMPILED):
    positions to 1e-12 rad, the rest to 1e-10 of its size, or 20 times the Python path's own
    ``spread`` where that is larger (BEHIND_AN_ENCODER)."""
    got = generate.thin(got)
    assert got.shape == stored.shape, key
    err = float(np.abs(got - stored).max()) if got.size else 0.0
    base = TOL_Q if key.endswith(("/q", "/q_hat")) else 1e-10 * max(1.0, float(np.abs(stored).max()))
    tol = max(base, 20 * spread)
    assert err <= tol, f"{key}: {err:.3g} from the stored run (> {tol:.3g}; the Python path's own spread {spread:.3g})"


@pytest.mark.parametrize(("case", "python"), _cases())
def test_same_numbers_as_before_the_restructuring(case: str, python: bool) -> None:
    got = generate.compute(case, python)
    tag = "py" if python else "native"
    assert set(got) == {k for k in META["sha256"] if k.split("/")[:2] == [tag, case]}
    newly_compiled = COMPILED and not python and case in NEWLY_COMPILED
    spread = _python_spread(case) if newly_compiled and case in BEHIND_AN_ENCODER else {}
    for key, arr in got.items():
        series = key.rsplit("/", 1)[1]
        if newly_compiled and series not in ("t", "q_ref", "v_ref", "a_ref"):
            _round_off(key, arr, STORED[key], spread.get(series, 0.0))
        elif SAME_PLATFORM:
            assert generate.digest(arr) == META["sha256"][key], f"{key} differs from the stored run (to the bit)"
        else:
            np.testing.assert_allclose(generate.thin(arr), STORED[key], rtol=1e-9, atol=1e-11, err_msg=key)
