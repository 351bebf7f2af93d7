"""The mass matrix of a model checked once, when a :class:`~armtrack.robot.Robot` is built:
finite, of full rank and resolvable in double precision (condition number ≤ 1e12).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from armtrack.errors import DynamicsLintError


def check_mass_matrix(name: str, model: pin.Model, M: np.ndarray) -> None:
    """Refuse robot ``name`` unless M ``(nv, nv)`` (kg·m², at the neutral configuration) is finite,
    non-singular and not ill-conditioned; the message names the bodies and the units to check."""
    if not np.all(np.isfinite(M)):
        raise DynamicsLintError(
            f"robot '{name}': the mass matrix at the neutral configuration overflows double precision "
            f"(largest body mass {max(b.mass for b in model.inertias):.3g} kg); check the units of the "
            "masses (kg) and inertias (kg·m²)"
        )
    eig = np.linalg.eigvalsh(M)
    # singular: M loses rank at the scale of its smallest diagonal entry (a joint moving no inertia,
    # two joints moving the same inertia); ill-conditioned: M has full rank, but the bodies' inertias
    # span more orders of magnitude than a double resolves
    if eig.min() <= 1e-12 * max(1.0, float(np.diag(M).min())):
        raise DynamicsLintError(
            f"robot '{name}': the mass matrix at the neutral configuration is singular "
            f"(eigenvalues {eig.tolist()}); some joint moves no inertia. Give its links mass "
            "and inertia, or lock it"
        )
    if eig.min() <= 1e-12 * eig.max():
        masses = {model.names[i]: model.inertias[i].mass for i in range(1, model.njoints)}
        heavy, light = max(masses, key=lambda n: masses[n]), min(masses, key=lambda n: masses[n])
        raise DynamicsLintError(
            f"robot '{name}': the mass matrix at the neutral configuration is ill-conditioned: its "
            f"eigenvalues span {eig.min():.3g} to {eig.max():.3g} (condition number "
            f"{eig.max() / eig.min():.2g} > 1e12), "
            f"so double-precision dynamics lose every significant digit. The body of joint '{heavy}' weighs "
            f"{masses[heavy]:.3g} kg and that of '{light}' {masses[light]:.3g} kg; check the units of the masses "
            "(kg) and inertias (kg·m²)"
        )
