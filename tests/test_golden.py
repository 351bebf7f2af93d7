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


@pytest.mark.parametrize(("case", "python"), _cases())
def test_same_numbers_as_before_the_restructuring(case: str, python: bool) -> None:
    got = generate.compute(case, python)
    tag = "py" if python else "native"
    assert set(got) == {k for k in META["sha256"] if k.split("/")[:2] == [tag, case]}
    for key, arr in got.items():
        if SAME_PLATFORM:
            assert generate.digest(arr) == META["sha256"][key], f"{key} differs from the stored run (to the bit)"
        else:
            np.testing.assert_allclose(generate.thin(arr), STORED[key], rtol=1e-9, atol=1e-11, err_msg=key)
