"""The sufficient conditions (after eq. 28), V (eq. 16) and the certificate, checked by hand.

Every expected number is computed in this file from the formulas (β, η, ξ, S, V0_max), the
paper's Table 1 (through the independent closed form) or written out literally.
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from armtrack.analysis import (
    GainSet,
    certify,
    check_conditions,
    error_coordinates,
    lyapunov_V,
    paper_certificate_summary,
    required_k_m,
    required_l_m,
    robot_constants,
)
from armtrack.errors import ConfigError
from armtrack.models import closed_form as cf
from armtrack.robot import Robot
from armtrack.trajectories import Sinusoid, paper_case

# a small made-up case: m_m = 0.5, m_M = 2, c_M = 0.3 (n = 2)
SMALL = SimpleNamespace(m_m=0.5, m_M=2.0, c_M=0.3, nv=2)


@pytest.fixture(scope="module")
def paper_constants(paper: Robot):
    return robot_constants(paper, samples=500)


def test_conditions_by_hand_small_case() -> None:
    c = check_conditions(SMALL, np.diag([1.5, 2.0]), np.diag([200.0, 250.0]), np.diag([700.0, 900.0]), 1.0, 0.4)
    # by hand: λ_m = 1.5, λ_M = 2, k_m = 200, k_M = 250, l_m = 700
    eta = 2.0 * 2.0**2  # m_M λ_M² = 8
    beta1 = 1.5 - 1.0
    beta2 = 200.0 - 2.0 * 2.0 - eta**2 / 2 - 0.3 * 1.0  # 163.7
    beta3 = 0.5 * 700.0 - 250.0 - 0.5 - 0.3 * 1.0  # 99.2
    S = math.sqrt(0.4 / 100.0) + 2 * math.sqrt(0.4 / 0.25)  # ξ = (100, 0.25, 0.25)
    assert c.eta == pytest.approx(8.0)
    assert c.xi == pytest.approx((100.0, 0.25, 0.25))
    assert c.beta == pytest.approx((beta1, beta2, beta3), rel=1e-14)
    np.testing.assert_allclose(c.S, S, rtol=1e-14)
    assert c.margins == pytest.approx((beta1, beta2 - S, beta3 - S), rel=1e-14)
    assert c.holds == (True, True, True) and c.certified
    v0_max = (min(beta2, beta3) / (1 / math.sqrt(100.0) + 2 / math.sqrt(0.25))) ** 2
    assert c.max_certified_V0 == pytest.approx(v0_max, rel=1e-14)
    # the certified region is the level set V < V0_max: just inside holds, just outside fails (3)
    assert check_conditions(SMALL, np.diag([1.5, 2.0]), np.diag([200.0, 250.0]), np.diag([700.0, 900.0]), 1.0,
                            0.999 * v0_max).certified  # fmt: skip
    out = check_conditions(SMALL, np.diag([1.5, 2.0]), np.diag([200.0, 250.0]), np.diag([700.0, 900.0]), 1.0,
                           1.001 * v0_max)  # fmt: skip
    assert out.holds == (True, True, False) and not out.certified


def test_conditions_by_hand_failing_case() -> None:
    # paper-like gains on the small case: Λ1 = 0.9 fails condition 1, K1 = 30 fails condition 2
    c = check_conditions(SMALL, 0.9, 30.0, 30.0, 2.0, 1.0)
    eta = 2.0 * 0.81
    beta2 = 30.0 - 2.0 * 0.9 - eta**2 / 2 - 0.6
    beta3 = 0.5 * 30.0 - 30.0 - 0.5 - 0.6
    S = math.sqrt(1.0 / 15.0) + 2 * math.sqrt(1.0 / 0.25)
    assert c.beta == pytest.approx((-0.1, beta2, beta3), rel=1e-14)
    assert c.margins[1] == pytest.approx(beta2 - S, rel=1e-14)
    assert c.holds == (False, True, False)
    assert c.max_certified_V0 == 0.0 and not c.certified


def test_lemma_form_by_hand() -> None:
    c = check_conditions(SMALL, 1.5, 200.0, 700.0, 1.0, 0.4, form="lemma")
    # γ = (c_M λ_M, c_M/2, c_M/2) = (0.45, 0.15, 0.15), ξ = (½, m_m/2, m_m/2) = (0.5, 0.25, 0.25)
    S = 0.45 * math.sqrt(0.4 / 0.5) + 2 * 0.15 * math.sqrt(0.4 / 0.25)
    np.testing.assert_allclose(c.S, S, rtol=1e-14)
    assert c.gamma == pytest.approx((0.45, 0.15, 0.15))


def test_required_gains_make_the_conditions_equalities() -> None:
    k = required_k_m(SMALL, 1.5, 1.0, 0.4)
    at = check_conditions(SMALL, 1.5, k, 1e6, 1.0, 0.4)
    assert at.margins[1] == pytest.approx(0.0, abs=1e-9 * k)
    assert check_conditions(SMALL, 1.5, 1.001 * k, 1e6, 1.0, 0.4).holds[1]
    assert not check_conditions(SMALL, 1.5, 0.999 * k, 1e6, 1.0, 0.4).holds[1]
    ell = required_l_m(SMALL, k, k, 1.5, 1.0, 0.4)
    # by hand: (k + ½ + c_M v_M + S)/m_m with S = √(2·0.4/k) + 2√(2·0.4/0.5)
    assert ell == pytest.approx((k + 0.5 + 0.3 + math.sqrt(0.8 / k) + 2 * math.sqrt(1.6)) / 0.5, rel=1e-14)
    assert check_conditions(SMALL, 1.5, k * 1.001, ell * 1.001, 1.0, 0.4).certified


def test_lyapunov_v_of_the_documented_state(paper: Robot) -> None:
    # q0 = q̇0 = q̂0 = 0; Case 1: q_d(0) = 0, q̇_d(0) = 1.25 → z1 = 0, z2 = q̃̇ = −1.25·(1, 1)
    z1, z2, qt = error_coordinates(paper, paper_case(1), 2.0, 30.0)
    np.testing.assert_allclose(z1, [0.0, 0.0], atol=0)
    np.testing.assert_allclose(z2, [-1.25, -1.25], rtol=1e-15)
    np.testing.assert_allclose(qt, [-1.25, -1.25], rtol=1e-15)
    M0 = cf.mass_matrix(np.zeros(2))
    expected = 1.25**2 * (M0[0, 0] + 2 * M0[0, 1] + M0[1, 1])  # ½·2·(1.25)² 1ᵀM1
    assert lyapunov_V(paper, paper_case(1), 2.0, 30.0) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(9.11328125, rel=1e-12)  # 1.5625 × 5.8325


def test_lyapunov_v_of_a_random_state(paper: Robot) -> None:
    rng = np.random.default_rng(3)
    traj = Sinusoid(offset=[0.2, -0.1], amplitude=[0.5, 0.3], frequency=[0.3, 0.2], phase=[0.1, 0.4])
    q, v, qh = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
    t = 0.7
    Lam, L = np.diag([1.5, 2.5]), np.array([[40.0, 3.0], [3.0, 25.0]])
    qd, vd, _ = traj.evaluate(t)
    z1 = q - qd
    z2 = v - vd + Lam @ z1
    qt = v - (vd + L @ (q - qh))
    M = cf.mass_matrix(q)
    expected = 0.5 * z1 @ z1 + 0.5 * z2 @ M @ z2 + 0.5 * qt @ M @ qt
    assert lyapunov_V(paper, traj, Lam, L, q, v, qh, t) == pytest.approx(expected, rel=1e-12)


def test_certificate_of_the_paper_example(paper: Robot, paper_constants) -> None:
    cert = certify(paper, paper_case(1), constants=paper_constants, trajectory_label="paper Case 1")
    k = paper_constants
    v_M = 1.25 * math.sqrt(2.0)  # ‖q̇_d(0)‖, the maximum of a decaying exponential
    V0 = 9.11328125
    eta = k.m_M * 4.0
    beta = (1.0, 30.0 - 2 * k.m_M - eta**2 / 2 - k.c_M * v_M, 30.0 * k.m_m - 30.0 - 0.5 - k.c_M * v_M)
    S = math.sqrt(V0 / 15.0) + 2 * math.sqrt(V0 / (k.m_m / 2))
    d = cert.to_dict()
    for key in ("m_m", "m_M", "c_M", "v_M", "V0", "beta", "conditions_hold", "certified", "max_certified_V0"):
        assert key in d
    assert d["v_M"] == pytest.approx(v_M, rel=1e-8)
    assert d["V0"] == pytest.approx(V0, rel=1e-12)
    assert d["beta"] == pytest.approx(list(beta), rel=1e-8)
    assert d["margins"] == pytest.approx([beta[0], beta[1] - S, beta[2] - S], rel=1e-8)
    assert d["conditions_hold"] == [True, False, False]
    assert d["certified"] is False and d["max_certified_V0"] == 0.0
    json.dumps(d)  # JSON-ready
    report = cert.report()
    for text in ("Condition 1: λ_m > 1", "Condition 2: k_m >", "Condition 3: m_m l_m >", "FAILS", "Not certified",
                 "What would help", "How they were searched", "joint1"):  # fmt: skip
        assert text in report
    assert f"{beta[1] - S:.5g}" in report  # the margin of condition 2, with the numbers plugged in


def test_paper_certificate_summary() -> None:
    s = paper_certificate_summary(samples=500)
    assert s["case1"]["V0"] == pytest.approx(9.11328125, rel=1e-12)
    assert s["case2"]["V0"] == pytest.approx(5.8325, rel=1e-12)  # q̇_d(0) = 1: 1ᵀ M(0) 1
    assert s["case2"]["v_M"] == pytest.approx(math.sqrt(2.0), rel=1e-8)
    for case in ("case1", "case2"):
        assert s[case]["certified"] is False
        assert s[case]["conditions_hold"] == [True, False, False]
    assert s["verdict"].startswith("Case 1: Not certified: condition 2 requires k_m = 30 >")
    assert "Case 2: Not certified" in s["verdict"]
    json.dumps(s)


def test_gain_set_inputs_and_errors() -> None:
    g = GainSet.coerce({"Lambda1": 2.0, "K1": [30.0, 40.0], "L_d": 30.0}, 2)
    assert g.K1.eigmin == 30.0 and g.K1.eigmax == 40.0
    assert GainSet.coerce((2.0, 30.0, 30.0), 2).Lambda1.eigmin == 2.0
    with pytest.raises(ConfigError, match="unknown gain names \\['K2'\\]"):
        GainSet.coerce({"K2": 3.0}, 2)
    with pytest.raises(ConfigError, match="gains must be a GainSet"):
        GainSet.coerce("2,30,30", 2)


def test_bad_inputs_are_refused(paper: Robot, paper_constants) -> None:
    with pytest.raises(ConfigError, match="V0 must be a finite number ≥ 0"):
        check_conditions(SMALL, 2.0, 30.0, 30.0, 1.0, -1.0)
    with pytest.raises(ConfigError, match="V0 must be a finite number ≥ 0, got str 'big'"):
        check_conditions(SMALL, 2.0, 30.0, 30.0, 1.0, "big")
    with pytest.raises(ConfigError, match="v_M must be a finite number ≥ 0, got nan"):
        required_k_m(SMALL, 2.0, float("nan"), 1.0)
    with pytest.raises(ConfigError, match="form must be one of"):
        check_conditions(SMALL, 2.0, 30.0, 30.0, 1.0, 1.0, form="strict")
    with pytest.raises(ConfigError, match="either an initial state"):
        certify(paper, paper_case(1), q0=[0.1, 0.0], V0=1.0, constants=paper_constants)
    with pytest.raises(ConfigError, match="t_final must be a positive number"):
        certify(paper, paper_case(1), t_final=0.0, constants=paper_constants)


def test_reference_and_start_must_stay_in_the_searched_region(paper: Robot) -> None:
    # joint2 searched over [0, 1] only; joint1 has no effect on M and C, so its box does not matter
    box = robot_constants(paper, ([-1.0, 0.0], [1.0, 1.0]), samples=100)
    inside = Sinusoid(offset=[5.0, 0.5], amplitude=[3.0, 0.4], frequency=0.1)  # q2 ∈ [0.1, 0.9]
    cert = certify(paper, inside, q0=[5.0, 0.5], constants=box, t_final=10.0)
    assert cert.V0 > 0.0
    # the same reference 2π further on: M and C are 2π-periodic in q2, so it is inside too
    shifted = Sinusoid(offset=[5.0, 0.5 + 2 * np.pi], amplitude=[3.0, 0.4], frequency=0.1)
    certify(paper, shifted, q0=[5.0, 0.5], constants=box, t_final=10.0)
    # q2 = 0.5 + 0.6 sin(2π t / 10) first exceeds 1 at t = 10 asin(5/6)/(2π) = 1.5678 s: on the 1 ms
    # grid the first sample outside is t = 1.568 s
    leaving = Sinusoid(offset=[0.0, 0.5], amplitude=[0.0, 0.6], frequency=0.1)
    with pytest.raises(ConfigError, match=r"reference leaves the region .*\(user box\): joint 'joint2' has "
                       r"q_d = 1\.0000\d at t = 1\.568 s, outside \[0, 1\]"):  # fmt: skip
        certify(paper, leaving, q0=[0.0, 0.5], constants=box)
    with pytest.raises(ConfigError, match=r"initial state leaves the region .*joint 'joint2' starts at q0 = 1\.5"):
        certify(paper, inside, q0=[0.0, 1.5], constants=box)
    # a design bound V0 instead of a state: only the reference is checked
    certify(paper, inside, constants=box, V0=1.0)
    # the URDF box of the paper arm is the full circle: any reference is inside
    far = Sinusoid(offset=[0.0, 0.0], amplitude=[9.0, 9.0], frequency=0.1)
    certify(paper, far, constants=robot_constants(paper, samples=50), V0=1.0)
    with pytest.raises(ConfigError, match="either constants or a region"):
        certify(paper, inside, constants=box, region=([-1.0, 0.0], [1.0, 1.0]))


def test_one_gain_set_for_the_batch_and_the_analysis() -> None:
    import armtrack
    import armtrack.analysis
    import armtrack.simulation
    from armtrack.gains import GainSet

    assert armtrack.GainSet is armtrack.simulation.batch.GainSet is armtrack.analysis.GainSet is GainSet
    raw = GainSet(K1=[30.0, 40.0])  # as given: the size is not known yet
    with pytest.raises(ConfigError, match=r"holds gains as given; call \.validated\(n\) first"):
        raw.to_dict()
    assert raw.validated(2).K1.eigmax == 40.0
    assert raw.validated(2).describe() == "Λ1 = 2 I, K1: eigenvalues in [30, 40], L_d = 30 I"
