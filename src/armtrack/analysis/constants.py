"""The robot constants of Properties 1 and 4 (eqs. 3 and 6), found over a region of joint space.

    m_m ‖x‖² ≤ xᵀ M(q) x ≤ m_M ‖x‖²        for all q in the region, x ∈ Rⁿ        (3)
    ‖C(q, x)‖₂ ≤ c_M ‖x‖                   for all q in the region, x ∈ Rⁿ        (6)

so ``m_m = min_q λ_min(M(q))``, ``m_M = max_q λ_max(M(q))`` and
``c_M = max_q max_{‖x‖=1} σ_max(C(q, x))``. ``C(q, x)`` is linear in ``x``
(``C(q, x) = Σ_i x_i C(q, e_i)``), so for a fixed ``q`` the inner maximum is the spectral norm
of the 3-tensor ``T_abi = C(q, e_i)_ab``: ``max over unit w, y, x of Σ w_a T_abi y_b x_i``. It is
computed by alternating power iteration (fix x: the top singular pair (w, y) of C(q, x); fix
(w, y): x ∝ (wᵀ C(q, e_i) y)_i), which increases the value at every step.

Each extreme is searched for, not proven: uniform random configurations (fixed seed), then
L-BFGS-B (scipy, finite-difference gradients, the region's box as bounds) from the best
samples. A search can only miss an extreme on the unsafe side (m_m found ≥ the true one,
m_M and c_M found ≤ the true ones); :attr:`RobotConstants.search` says how it was done.

Joints that do not affect M (for a fixed-base arm, always the first joint: rotating or sliding
the whole arm about or along the first axis does not change its kinetic energy) or C are
detected numerically and dropped from the search space.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.robot import Robot

#: Default number of random configurations per constant.
DEFAULT_SAMPLES = 2000
#: Local optimisations are started from this many of the best samples.
DEFAULT_STARTS = 5
#: Joint-coordinate range used where a joint has no finite limit (rad for revolute and
#: continuous joints, m for prismatic ones).
UNBOUNDED_RANGE = {"revolute": np.pi, "continuous": np.pi, "prismatic": 1.0}

_INVARIANCE_PROBES = 4  # configurations at which the dependence on each joint is tested
_INVARIANCE_RTOL = 1e-10
_POWER_ITERATIONS = 60
_POWER_TOL = 1e-12
_LBFGSB_OPTIONS = {"ftol": 1e-14, "gtol": 1e-10, "maxiter": 500}


@dataclass(frozen=True)
class Region:
    """A box of joint coordinates θ, ``lower ≤ θ ≤ upper``, each ``(nv,)`` (rad, m).

    ``source`` says where it came from: ``"URDF position limits"`` or ``"user box"``;
    ``notes`` lists the joints whose range was filled in (continuous joints: the full circle).
    """

    lower: np.ndarray
    upper: np.ndarray
    source: str
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "source": self.source,
            "notes": list(self.notes),
        }


@dataclass(frozen=True)
class Extremum:
    """Where one constant was found.

    Attributes:
        value: the constant (kg·m² for m_m, m_M; kg·m² per rad for c_M, i.e. N·m·s/rad per rad/s).
        theta: joint coordinates of the configuration, ``(nv,)``; the entries of dropped joints
            are arbitrary (the constant does not depend on them).
        q: the same configuration as a Pinocchio configuration, ``(nq,)``.
        x: for c_M, the unit vector x of ``C(q, x)`` that attains it, ``(nv,)``; else ``None``.
        evaluations: evaluations of the objective (one M, or one C per joint, per evaluation).
    """

    value: float
    theta: np.ndarray
    q: np.ndarray
    x: np.ndarray | None
    evaluations: int

    def to_dict(self) -> dict:
        out = {"value": self.value, "theta": self.theta.tolist(), "q": self.q.tolist(), "evaluations": self.evaluations}
        if self.x is not None:
            out["x"] = self.x.tolist()
        return out


@dataclass(frozen=True)
class RobotConstants:
    """m_m, m_M (Property 1, eq. 3) and c_M (Property 4, eq. 6) of one robot over a region.

    Attributes:
        robot: the robot's name; ``nv`` its number of joints; ``joint_names`` their names.
        region: the box searched.
        m_m, m_M: extreme eigenvalues of M(q) over the region (kg·m², kg for prismatic joints).
        c_M: bound of ‖C(q, x)‖₂ / ‖x‖ over the region.
        where: ``{"m_m": Extremum, "m_M": Extremum, "c_M": Extremum}``.
        dropped: ``{"M": (...), "C": (...)}`` names of the joints found not to affect M / C.
        search: a sentence per constant stating how it was searched.
        samples, seed: the random-search settings.
    """

    robot: str
    nv: int
    joint_names: tuple[str, ...]
    region: Region
    m_m: float
    m_M: float
    c_M: float
    where: dict[str, Extremum] = field(repr=False)
    dropped: dict[str, tuple[str, ...]]
    search: tuple[str, ...] = field(repr=False)
    samples: int = DEFAULT_SAMPLES
    seed: int = 0

    def to_dict(self) -> dict:
        return {
            "robot": self.robot,
            "joint_names": list(self.joint_names),
            "region": self.region.to_dict(),
            "m_m": self.m_m,
            "m_M": self.m_M,
            "c_M": self.c_M,
            "where": {k: v.to_dict() for k, v in self.where.items()},
            "dropped_joints": {k: list(v) for k, v in self.dropped.items()},
            "search": list(self.search),
            "samples": self.samples,
            "seed": self.seed,
        }


# ---------------------------------------------------------------------------- region
def resolve_region(robot: Robot, region: tuple[object, object] | Region | None = None) -> Region:
    """The search box in joint coordinates.

    ``None`` → the URDF position limits; continuous joints (and any joint without finite
    limits) get ``[−π, π]`` (rad) or ``[−1, 1]`` (m, prismatic). Otherwise ``(lower, upper)``,
    each ``(nv,)``, with ``lower ≤ upper``.
    """
    if isinstance(region, Region):
        if region.lower.shape != (robot.nv,) or region.upper.shape != (robot.nv,):
            raise ConfigError(
                f"region is a box of {region.lower.shape[0]} joint coordinates, robot '{robot.name}' has {robot.nv}"
            )
        return region
    if region is None:
        lo, hi = robot.position_limits
        source = "URDF position limits"
        notes = []
        for j in robot.joints:
            i = j.idx_v
            if not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
                r = UNBOUNDED_RANGE[j.kind]
                lo[i], hi[i] = -r, r
                what = "continuous joint" if j.kind == "continuous" else "no finite limits"
                notes.append(f"{j.name}: {what}, searched over [−{r:g}, {r:g}]")
        return Region(lo, hi, source, tuple(notes))
    try:
        lower, upper = region  # type: ignore[misc]
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"region must be (lower, upper), two arrays of {robot.nv} joint coordinates, got {region!r}"
        ) from exc
    lo = _validation.vector(lower, robot.nv, "region lower", labels=robot.joint_names)
    hi = _validation.vector(upper, robot.nv, "region upper", labels=robot.joint_names)
    bad = [robot.joint_names[i] for i in np.flatnonzero(lo > hi)]
    if bad:
        raise ConfigError(
            f"region: lower > upper for joints {bad} (lower {lo.tolist()}, upper {hi.tolist()}), so the box is "
            "empty; give every joint lower ≤ upper (rad, m for prismatic joints)"
        )
    return Region(lo, hi, "user box")


# ---------------------------------------------------------------------------- evaluators
class _Dynamics:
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
        converged = abs(norm - sigma) <= _POWER_TOL * max(norm, 1e-300)
        x, sigma = x_new, norm
        if converged:
            break
    s_final = float(np.linalg.norm(np.tensordot(x, T, axes=1), 2))
    return s_final, x


# ---------------------------------------------------------------------------- invariance
def _irrelevant_joints(region: Region, f, rng: np.random.Generator) -> list[int]:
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


def _search(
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


def robot_constants(
    robot: Robot,
    region: tuple[object, object] | Region | None = None,
    *,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    optimize: bool = True,
    starts: int = DEFAULT_STARTS,
) -> RobotConstants:
    """m_m, m_M (eq. 3) and c_M (eq. 6) of ``robot`` over ``region``.

    Args:
        robot: the arm.
        region: ``None`` (URDF position limits; full circle for continuous joints) or a box
            ``(lower, upper)`` of joint coordinates, each ``(nv,)`` (rad, m).
        samples: configurations per constant: the box centre, then uniform random ones (seeded by
            ``seed``).
        seed: seed of the random search (results are reproducible).
        optimize: refine the best ``starts`` samples with L-BFGS-B (bounds = the box).
        starts: number of local optimisations per constant.

    Returns:
        :class:`RobotConstants`, with where each extreme was found and how it was searched.
    """
    samples = _validation.integer(samples, "samples", minimum=1)
    seed = _validation.seed(seed)
    n_starts = _validation.integer(starts, "starts", minimum=0) if optimize else 0
    box = resolve_region(robot, region)
    dyn = _Dynamics(robot)
    rng = np.random.default_rng(seed)
    names = robot.joint_names
    nv = robot.nv

    drop_M = _irrelevant_joints(box, dyn.M, rng)
    drop_C = _irrelevant_joints(box, dyn.tensor, rng)
    free_M = np.array([j for j in range(nv) if j not in drop_M], dtype=int)
    free_C = np.array([j for j in range(nv) if j not in drop_C], dtype=int)

    def lam_min(theta):
        return float(np.linalg.eigvalsh(dyn.M(theta))[0])

    def neg_lam_max(theta):
        return -float(np.linalg.eigvalsh(dyn.M(theta))[-1])

    mm, th_mm, ev_mm = _search(lam_min, box, free_M, rng, samples, n_starts)
    nmM, th_mM, ev_mM = _search(neg_lam_max, box, free_M, rng, samples, n_starts)
    cM, th_cM, x_cM, ev_cM = _search_c(dyn, box, free_C, rng, samples, n_starts)

    def extremum(value, theta, x, evaluations):
        return Extremum(float(value), theta, dyn.q(theta), x, int(evaluations))

    where = {
        "m_m": extremum(mm, th_mm, None, ev_mm),
        "m_M": extremum(-nmM, th_mM, None, ev_mM),
        "c_M": extremum(cM, th_cM, x_cM, ev_cM),
    }
    dropped = {"M": tuple(names[j] for j in drop_M), "C": tuple(names[j] for j in drop_C)}
    if n_starts:
        joined = f" then L-BFGS-B (finite-difference gradients, box bounds) from the {n_starts} best samples"
    else:
        joined = " (no local optimisation)"

    def dims(free, drop):
        skipped = f"; dropped {list(drop)} (no effect, tested numerically)" if drop else ""
        return f"{free.size}-D search over {[names[j] for j in free]}{skipped}"

    sampled = f"{samples} configurations (the box centre, then uniform random ones, seed {seed})"
    search = (
        f"m_m = min λ_min(M(q)): {sampled}{joined}; {dims(free_M, dropped['M'])}; {ev_mm} evaluations of M",
        f"m_M = max λ_max(M(q)): {sampled}{joined}; {dims(free_M, dropped['M'])}; {ev_mM} evaluations of M",
        f"c_M = max σ_max(C(q, x)) over unit x: {sampled}, inner maximum "
        f"over x by alternating power iteration{joined} jointly over (q, x); {dims(free_C, dropped['C'])}; "
        f"{ev_cM} evaluations of C",
    )
    return RobotConstants(
        robot=robot.name,
        nv=nv,
        joint_names=names,
        region=box,
        m_m=float(mm),
        m_M=float(-nmM),
        c_M=float(cM),
        where=where,
        dropped=dropped,
        search=search,
        samples=samples,
        seed=int(seed),
    )


def _search_c(
    dyn: _Dynamics, region: Region, free: np.ndarray, rng: np.random.Generator, samples: int, starts: int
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
