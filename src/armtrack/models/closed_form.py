"""Closed-form dynamics of the paper's two-link arm (Section 5), in plain numpy.

This module is the independent reference against which Pinocchio's M, C and G are tested;
it imports nothing else from armtrack. The arm moves in a vertical plane and both angles
are measured from the horizontal, so gravity enters through ``cos q1`` and ``cos(q1+q2)``.

Symbols (SI units): ``m_i`` link mass (kg), ``l_i`` link length (m), ``lc_i`` distance from
joint *i* to the centre of mass of link *i* (m), ``I_i`` moment of inertia of link *i* about
its centre of mass, about the joint axis (kg·m²), ``g`` gravitational acceleration (m/s²).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TwoLinkParams:
    """Physical parameters of the two-link arm; defaults are the paper's Table 1.

    ``g`` is not stated in the paper; 9.81 m/s² is used (Pinocchio's default magnitude).
    """

    m1: float = 5.0
    m2: float = 5.0
    l1: float = 0.5
    l2: float = 0.5
    lc1: float = 0.25
    lc2: float = 0.25
    I1: float = 0.104
    I2: float = 0.104
    g: float = 9.81


PAPER_PARAMS = TwoLinkParams()


def mass_matrix(q: np.ndarray, p: TwoLinkParams = PAPER_PARAMS) -> np.ndarray:
    """Inertia matrix M(q), shape (2, 2), kg·m², symmetric positive definite (eq. 3).

    M11 = m1 lc1² + I1 + m2 (l1² + lc2² + 2 l1 lc2 cos q2) + I2
    M12 = M21 = m2 l1 lc2 cos q2 + m2 lc2² + I2
    M22 = m2 lc2² + I2
    """
    c2 = np.cos(q[1])
    m11 = p.m1 * p.lc1**2 + p.I1 + p.m2 * (p.l1**2 + p.lc2**2 + 2 * p.l1 * p.lc2 * c2) + p.I2
    m12 = p.m2 * p.l1 * p.lc2 * c2 + p.m2 * p.lc2**2 + p.I2
    m22 = p.m2 * p.lc2**2 + p.I2
    return np.array([[m11, m12], [m12, m22]])


def coriolis_matrix(q: np.ndarray, v: np.ndarray, p: TwoLinkParams = PAPER_PARAMS) -> np.ndarray:
    """Coriolis/centripetal matrix C(q, q̇), shape (2, 2), N·m·s.

    With h = m2 l1 lc2 sin q2:  C = [[−h q̇2, −h (q̇1 + q̇2)], [h q̇1, 0]].
    This is the Christoffel form, so Ṁ − 2C is skew-symmetric (eq. 4) and C(q, x) y = C(q, y) x
    (eq. 5).
    """
    h = p.m2 * p.l1 * p.lc2 * np.sin(q[1])
    return np.array([[-h * v[1], -h * (v[0] + v[1])], [h * v[0], 0.0]])


def gravity(q: np.ndarray, p: TwoLinkParams = PAPER_PARAMS) -> np.ndarray:
    """Gravity torque G(q), shape (2,), N·m.

    G1 = m1 g lc1 cos q1 + m2 g (l1 cos q1 + lc2 cos(q1 + q2)),  G2 = m2 g lc2 cos(q1 + q2).
    """
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    g1 = p.m1 * p.g * p.lc1 * c1 + p.m2 * p.g * (p.l1 * c1 + p.lc2 * c12)
    g2 = p.m2 * p.g * p.lc2 * c12
    return np.array([g1, g2])


def forward_dynamics(q: np.ndarray, v: np.ndarray, tau: np.ndarray, p: TwoLinkParams = PAPER_PARAMS) -> np.ndarray:
    """Joint acceleration q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − G(q)) (eq. 2), shape (2,), rad/s²."""
    rhs = tau - coriolis_matrix(q, v, p) @ v - gravity(q, p)
    return np.linalg.solve(mass_matrix(q, p), rhs)
