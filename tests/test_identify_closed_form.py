"""The paper arm's base parameters, derived in closed form here, equal the identified ones on
noise-free data (issue 20, §4).

Derivation (the arm of urdf/two_link_arm.urdf: both joints about x, links along y, gravity
along −z, l1 = 0.5 m). With a_i = m_i c_y,i and b_i = m_i c_z,i the first moments of link i in
its frame, J_i its inertia about the joint axis at the joint origin and I_a,i the rotor inertias:

    M11 = J1 + m2 l1² + J2 + 2 l1 (a2 cos q2 − b2 sin q2) + I_a1
    M12 = J2 + l1 (a2 cos q2 − b2 sin q2),        M22 = J2 + I_a2
    C q̇ = [−k (2 q̇1 q̇2 + q̇2²), k q̇1²],          k = l1 (a2 sin q2 + b2 cos q2)
    G1 = g (a1 + m2 l1) cos q1 − g b1 sin q1 + g (a2 cos q12 − b2 sin q12),  G2 = g (a2 cos q12 − b2 sin q12)

so τ = Φ(q, q̇, q̈) θ with the 11 base parameters
θ = (J1 + m2 l1² + I_a1, J2, I_a2, a2, b2, a1 + m2 l1, b1, b_1, b_2, f_c1, f_c2) (friction
b_j q̇_j + f_c,j tanh(q̇_j / v_s)). Φ is checked against armtrack.models.closed_form's M, C, G
(with b = 0: the paper's arm has its centres of mass on the links), then θ computed from the
identified standard parameters by the map above is compared with θ of the true arm.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from armtrack.identify import IdentifySettings, ModelTerms, MotionLog, identify
from armtrack.models import closed_form
from armtrack.trajectories import FourierSeries
from motions import random_fourier_at_rest

L1, G = 0.5, 9.81
V_S = 0.01
DAMPING, COULOMB, ARMATURE = np.array([0.3, 0.2]), np.array([1.0, 0.5]), np.array([0.05, 0.02])


def phi(q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Φ ``(2, 11)`` of the module's derivation at one sample."""
    c1, s1, c2, s2 = np.cos(q[0]), np.sin(q[0]), np.cos(q[1]), np.sin(q[1])
    c12, s12 = np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
    cor1, cor2 = 2 * v[0] * v[1] + v[1] ** 2, v[0] ** 2
    acc = 2 * a[0] + a[1]
    row1 = [a[0], a[0] + a[1], 0.0,
            L1 * (c2 * acc - s2 * cor1) + G * c12, -L1 * (s2 * acc + c2 * cor1) - G * s12,
            G * c1, -G * s1, v[0], 0.0, np.tanh(v[0] / V_S), 0.0]  # fmt: skip
    row2 = [0.0, a[0] + a[1], a[1],
            L1 * (c2 * a[0] + s2 * cor2) + G * c12, L1 * (-s2 * a[0] + c2 * cor2) - G * s12,
            0.0, 0.0, 0.0, v[1], 0.0, np.tanh(v[1] / V_S)]  # fmt: skip
    return np.array([row1, row2])


def theta_of(pi: dict[str, float]) -> np.ndarray:
    """θ from standard parameters by name (the module's map; l1² = 0.25, m2 l1 = 0.5 m2)."""
    return np.array([
        pi["link1.Ixx"] + L1**2 * pi["link2.m"] + pi["joint1.armature"], pi["link2.Ixx"], pi["joint2.armature"],
        pi["link2.my"], pi["link2.mz"], pi["link1.my"] + L1 * pi["link2.m"], pi["link1.mz"],
        pi["joint1.damping"], pi["joint2.damping"], pi["joint1.friction"], pi["joint2.friction"],
    ])  # fmt: skip


def true_theta() -> np.ndarray:
    p = closed_form.PAPER_PARAMS
    J1, J2 = p.I1 + p.m1 * p.lc1**2, p.I2 + p.m2 * p.lc2**2
    return np.array([J1 + p.m2 * L1**2 + ARMATURE[0], J2, ARMATURE[1], p.m2 * p.lc2, 0.0, p.m1 * p.lc1 + p.m2 * L1, 0.0,
                     *DAMPING, *COULOMB])  # fmt: skip


def closed_form_torque(q, v, a) -> np.ndarray:
    tau = closed_form.mass_matrix(q) @ a + closed_form.coriolis_matrix(q, v) @ v + closed_form.gravity(q)
    return tau + ARMATURE * a + DAMPING * v + COULOMB * np.tanh(v / V_S)


def excitation() -> FourierSeries:
    return random_fourier_at_rest(7, [0.2, -0.3], 0.2, 2)


def test_closed_form_regressor_is_the_arm() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        q, v, a = rng.uniform(-np.pi, np.pi, 2), rng.standard_normal(2), rng.standard_normal(2)
        assert np.allclose(phi(q, v, a) @ true_theta(), closed_form_torque(q, v, a), rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def noise_free(paper):
    """A 10 s motion with exact q̇, q̈ and the closed form's torque (no filter, no noise)."""
    traj = excitation()
    t = np.arange(0.0, traj.duration, 0.002)
    q, v, a = traj.evaluate_many(t)
    tau = np.stack([closed_form_torque(*s) for s in zip(q, v, a, strict=True)])
    return MotionLog(t, q, tau, paper.joint_names, source="noise-free", v=v, a=a)


@pytest.mark.parametrize("method", ["ols", "wls", "consistent"])
def test_identified_base_parameters_equal_the_closed_form(paper, noise_free, method) -> None:
    terms = ModelTerms(friction=True, armature=True, friction_velocity=V_S)
    result = identify([noise_free], paper, IdentifySettings(method=method, terms=terms, derivatives="given",
                                                            min_velocity=0.0))  # fmt: skip
    assert result.base.rank == 11
    pi = dict(zip(result.regressor.names, result.pi, strict=True))
    theta, expected = theta_of(pi), true_theta()
    assert np.max(np.abs(theta - expected) / np.maximum(np.abs(expected), 1.0)) < 1e-8
    assert result.consistency.ok


def test_base_combinations_span_the_closed_form_parameters(paper, noise_free) -> None:
    """Every closed-form θ_i is a combination of the reported base parameters β = K π (and back)."""
    terms = ModelTerms(friction_velocity=V_S)
    result = identify([noise_free], paper, IdentifySettings(method="ols", terms=terms, derivatives="given"))
    names = result.regressor.names
    A = np.array([theta_of(dict(zip(names, e, strict=True))) for e in np.eye(len(names))]).T  # (11, p)
    K = result.base.K
    T, *_ = np.linalg.lstsq(K.T, A.T, rcond=None)  # A = Tᵀ K
    assert np.allclose(T.T @ K, A, atol=1e-10)
    assert np.linalg.matrix_rank(A) == result.base.rank


def test_pinocchio_parameter_order_and_frame(paper) -> None:
    """toDynamicParameters is (m, m c, I about the body frame's origin) in the order the
    identification names, from the URDF's own numbers (link1: m = 5, c = (0, 0.25, 0), I_c = diag)."""
    p10 = np.array(paper.model.inertias[1].toDynamicParameters())
    m, c = 5.0, np.array([0.0, 0.25, 0.0])
    I_o = np.diag([0.104, 0.00104, 0.104]) + m * (c @ c * np.eye(3) - np.outer(c, c))
    expected = [m, *(m * c), I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]]
    assert np.allclose(p10, expected, atol=1e-15)
    d = paper.model.createData()
    q, v, a = np.array([0.3, -0.2]), np.array([0.5, 1.0]), np.array([-1.0, 0.4])
    Y = pin.computeJointTorqueRegressor(paper.model, d, q, v, a)
    pi = np.concatenate([paper.model.inertias[i].toDynamicParameters() for i in (1, 2)])
    assert np.allclose(Y @ pi, closed_form.mass_matrix(q) @ a + closed_form.coriolis_matrix(q, v) @ v
                       + closed_form.gravity(q), atol=1e-12)  # fmt: skip
