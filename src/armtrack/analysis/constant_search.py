"""The searches behind the robot constants (:func:`armtrack.analysis.robot_constants`): M(θ) and
the Coriolis tensor T(θ) from Pinocchio in joint coordinates, the spectral norm of T by
alternating power iteration, the joints without effect on M or C (tested numerically), and the
search of an extreme over a box (random samples, then L-BFGS-B from the best).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from armtrack.robot import Robot


class Region(Protocol):
    """The box searched over (:class:`armtrack.analysis.Region`): joint coordinates ``(nv,)``."""

    @property
    def lower(self) -> np.ndarray: ...

    @property
    def upper(self) -> np.ndarray: ...


_INVARIANCE_PROBES = 4  # configurations at which the dependence on each joint is tested
_INVARIANCE_RTOL = 1e-10
_POWER_ITERATIONS = 60
_POWER_TOL = 1e-12
_LBFGSB_OPTIONS = {"ftol": 1e-14, "gtol": 1e-10, "maxiter": 500}


# ---------------------------------------------------------------------------- evaluators
class Dynamics:
    """M(θ) and the Coriolis tensor T(θ) in joint coordinates, straight from Pinocchio."""

    def __init__(self, robot: Robot) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.neutral = pin.neutral(self.model)
        self.nv = robot.nv
        self.eye = np.eye(self.nv)

    def q(self, theta: np.ndarray) -> np.ndarray:
        return pin.integrate(self.model, self.neutral, theta)

    def M(self, theta: np.ndarray) -> np.ndarray:
        M = pin.crba(self.model, self.data, self.q(theta))
        return np.triu(M) + np.triu(M, 1).T

    def C(self, theta: np.ndarray, x: np.ndarray) -> np.ndarray:
        return np.array(pin.computeCoriolisMatrix(self.model, self.data, self.q(theta), x))

    def tensor(self, theta: np.ndarray) -> np.ndarray:
        """``T[i] = C(q, e_i)``, shape ``(nv, nv, nv)``."""
        q = self.q(theta)
        return np.stack([pin.computeCoriolisMatrix(self.model, self.data, q, e) for e in self.eye])


def tensor_norm(T: np.ndarray, x0: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """max over unit x of σ_max(Σ_i x_i T[i]) and the maximising x, for ``T`` ``(n, n, n)``.

    ``T[i] = C(q, e_i)``. Alternating power iteration started from ``x0`` (default: the top
    left singular vector of the x-mode unfolding ``T.reshape(n, n·n)``, a standard start);
    every step increases σ, which converges to a local maximum (the global one in practice).
    """
    n = T.shape[0]
    if x0 is None:
        unfold = T.reshape(n, n * n)  # rows indexed by i (the x mode)
        u, _, _ = np.linalg.svd(unfold, full_matrices=False)
        x = u[:, 0]
    else:
        x = np.asarray(x0, dtype=float) / np.linalg.norm(x0)
    sigma = 0.0
    for _ in range(_POWER_ITERATIONS):
        Cx = np.tensordot(x, T, axes=1)
        U, s, Vt = np.linalg.svd(Cx)
        w, y = U[:, 0], Vt[0]
        x_new = np.einsum("a,iab,b->i", w, T, y)
        norm = np.linalg.norm(x_new)
        if norm == 0.0:
            return float(s[0]), x
        x_new /= norm
        converged = abs(norm - sigma) <= _POWER_TOL * max(float(norm), 1e-300)
        x, sigma = x_new, float(norm)
        if converged:
            break
    s_final = float(np.linalg.norm(np.tensordot(x, T, axes=1), 2))
    return s_final, x


# ---------------------------------------------------------------------------- invariance
def irrelevant_joints(region: Region, f, rng: np.random.Generator) -> list[int]:
    """Indices j for which ``f(θ)`` does not change when θ_j alone changes (numerical test)."""
    lo, hi = region.lower, region.upper
    nv = lo.shape[0]
    probes = [rng.uniform(lo, hi) for _ in range(_INVARIANCE_PROBES)]
    base = [f(p) for p in probes]
    scale = max(float(np.abs(b).max()) for b in base) or 1.0
    dropped = []
    for j in range(nv):
        if hi[j] == lo[j]:
            dropped.append(j)  # nothing to search
            continue
        invariant = True
        for p, b in zip(probes, base, strict=True):
            for shift in (0.37, -1.13, 2.71):
                moved = p.copy()
                moved[j] += shift * max(1.0, hi[j] - lo[j])
                if np.abs(f(moved) - b).max() > _INVARIANCE_RTOL * scale:
                    invariant = False
                    break
            if not invariant:
                break
        if invariant:
            dropped.append(j)
    return dropped


# ---------------------------------------------------------------------------- search
class _Counted:
    def __init__(self, f) -> None:
        self.f, self.n = f, 0

    def __call__(self, *args):
        self.n += 1
        return self.f(*args)


def search_extremum(
    objective,
    region: Region,
    free: np.ndarray,
    rng: np.random.Generator,
    samples: int,
    starts: int,
) -> tuple[float, np.ndarray, int]:
    """Minimise ``objective(θ)`` over the box, moving only the ``free`` coordinates.

    Returns (minimum, θ where found, evaluations).
    """
    lo, hi = region.lower, region.upper
    theta_fixed = 0.5 * (lo + hi)
    f = _Counted(objective)
    if free.size == 0:
        return float(f(theta_fixed)), theta_fixed, f.n

    def full(z: np.ndarray) -> np.ndarray:
        theta = theta_fixed.copy()
        theta[free] = z
        return theta

    zs = rng.uniform(lo[free], hi[free], size=(samples, free.size))
    zs[0] = 0.5 * (lo[free] + hi[free])
    values = np.array([f(full(z)) for z in zs])
    best_val, best_z = float(values.min()), zs[int(values.argmin())].copy()
    bounds = list(zip(lo[free], hi[free], strict=True))
    for idx in np.argsort(values)[:starts]:
        res = minimize(lambda z: f(full(z)), zs[idx], method="L-BFGS-B", bounds=bounds, options=_LBFGSB_OPTIONS)
        if res.fun < best_val:
            best_val, best_z = float(res.fun), np.array(res.x)
    return best_val, full(best_z), f.n


def search_c(
    dyn: Dynamics, region: Region, free: np.ndarray, rng: np.random.Generator, samples: int, starts: int
) -> tuple[float, np.ndarray, np.ndarray, int]:
    """Maximise σ_max(C(q, x)) over q in the box and unit x. Returns (c_M, θ, x, evaluations)."""
    lo, hi = region.lower, region.upper
    nv = dyn.nv
    theta_fixed = 0.5 * (lo + hi)
    evaluations = 0

    def full(z: np.ndarray) -> np.ndarray:
        theta = theta_fixed.copy()
        theta[free] = z
        return theta

    def inner(theta: np.ndarray, x0: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        nonlocal evaluations
        evaluations += nv
        return tensor_norm(dyn.tensor(theta), x0)

    n_free = free.size
    zs = rng.uniform(lo[free], hi[free], size=(samples, n_free)) if n_free else np.zeros((1, 0))
    if n_free:
        zs[0] = 0.5 * (lo[free] + hi[free])
    results = [inner(full(z)) for z in zs]
    values = np.array([r[0] for r in results])
    i_best = int(values.argmax())
    best = (float(values[i_best]), full(zs[i_best]), results[i_best][1])

    if starts:
        bounds = [*zip(lo[free], hi[free], strict=True), *[(-2.0, 2.0)] * nv]

        def neg_sigma(p: np.ndarray) -> float:
            nonlocal evaluations
            evaluations += 1
            x = p[n_free:]
            norm = np.linalg.norm(x)
            if norm == 0.0:
                return 0.0
            return -float(np.linalg.norm(dyn.C(full(p[:n_free]), x / norm), 2))

        for idx in np.argsort(-values)[:starts]:
            p0 = np.concatenate([zs[idx], results[idx][1]])
            res = minimize(neg_sigma, p0, method="L-BFGS-B", bounds=bounds, options=_LBFGSB_OPTIONS)
            theta = full(res.x[:n_free])
            # polish: the exact inner maximum at the final configuration, warm-started at x
            x_opt = res.x[n_free:]
            candidates = [inner(theta, x_opt if np.linalg.norm(x_opt) > 0 else None), inner(theta)]
            value, x = max(candidates, key=lambda c: c[0])
            if value > best[0]:
                best = (value, theta, x)
    value, theta, x = best
    # a sign convention for the report: the largest entry of x positive
    x = x if x[np.argmax(np.abs(x))] >= 0 else -x
    return float(value), theta, x, evaluations
