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

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.robot import Robot

from .constant_search import Dynamics, irrelevant_joints, search_c, search_extremum, tensor_norm

#: Default number of random configurations per constant.
DEFAULT_SAMPLES = 2000
#: Local optimisations are started from this many of the best samples.
DEFAULT_STARTS = 5
#: Joint-coordinate range used where a joint has no finite limit (rad for revolute and
#: continuous joints, m for prismatic ones).
UNBOUNDED_RANGE = {"revolute": np.pi, "continuous": np.pi, "prismatic": 1.0}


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
        lower, upper = region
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
    dyn = Dynamics(robot)
    rng = np.random.default_rng(seed)
    names = robot.joint_names
    nv = robot.nv

    drop_M = irrelevant_joints(box, dyn.M, rng)
    drop_C = irrelevant_joints(box, dyn.tensor, rng)
    free_M = np.array([j for j in range(nv) if j not in drop_M], dtype=int)
    free_C = np.array([j for j in range(nv) if j not in drop_C], dtype=int)

    where = _extremes(dyn, box, free_M, free_C, rng, samples, n_starts)
    dropped = {"M": tuple(names[j] for j in drop_M), "C": tuple(names[j] for j in drop_C)}
    search = _search_description(
        names, samples, seed, n_starts, (free_M, free_C), dropped, {k: e.evaluations for k, e in where.items()}
    )
    return RobotConstants(
        robot=robot.name,
        nv=nv,
        joint_names=names,
        region=box,
        m_m=where["m_m"].value,
        m_M=where["m_M"].value,
        c_M=where["c_M"].value,
        where=where,
        dropped=dropped,
        search=search,
        samples=samples,
        seed=int(seed),
    )


def _extremes(
    dyn: Dynamics,
    box: Region,
    free_M: np.ndarray,
    free_C: np.ndarray,
    rng: np.random.Generator,
    samples: int,
    n_starts: int,
) -> dict[str, Extremum]:
    """m_m = min λ_min(M), m_M = max λ_max(M) over the ``free_M`` coordinates and c_M = max
    σ_max(C(q, x)) over the ``free_C`` ones, searched in this order with one generator."""

    def lam_min(theta):
        return float(np.linalg.eigvalsh(dyn.M(theta))[0])

    def neg_lam_max(theta):
        return -float(np.linalg.eigvalsh(dyn.M(theta))[-1])

    mm, th_mm, ev_mm = search_extremum(lam_min, box, free_M, rng, samples, n_starts)
    nmM, th_mM, ev_mM = search_extremum(neg_lam_max, box, free_M, rng, samples, n_starts)
    cM, th_cM, x_cM, ev_cM = search_c(dyn, box, free_C, rng, samples, n_starts)

    def extremum(value, theta, x, evaluations):
        return Extremum(float(value), theta, dyn.q(theta), x, int(evaluations))

    return {
        "m_m": extremum(mm, th_mm, None, ev_mm),
        "m_M": extremum(-nmM, th_mM, None, ev_mM),
        "c_M": extremum(cM, th_cM, x_cM, ev_cM),
    }


def _search_description(
    names: tuple[str, ...],
    samples: int,
    seed: int,
    n_starts: int,
    free: tuple[np.ndarray, np.ndarray],
    dropped: dict[str, tuple[str, ...]],
    evaluations: dict[str, int],
) -> tuple[str, str, str]:
    """How each of m_m, m_M, c_M was searched, in words (:attr:`RobotConstants.search`)."""
    if n_starts:
        joined = f" then L-BFGS-B (finite-difference gradients, box bounds) from the {n_starts} best samples"
    else:
        joined = " (no local optimisation)"

    def dims(free: np.ndarray, drop: tuple[str, ...]) -> str:
        skipped = f"; dropped {list(drop)} (no effect, tested numerically)" if drop else ""
        return f"{free.size}-D search over {[names[j] for j in free]}{skipped}"

    sampled = f"{samples} configurations (the box centre, then uniform random ones, seed {seed})"
    free_M, free_C = free
    ev = evaluations
    return (
        f"m_m = min λ_min(M(q)): {sampled}{joined}; {dims(free_M, dropped['M'])}; {ev['m_m']} evaluations of M",
        f"m_M = max λ_max(M(q)): {sampled}{joined}; {dims(free_M, dropped['M'])}; {ev['m_M']} evaluations of M",
        f"c_M = max σ_max(C(q, x)) over unit x: {sampled}, inner maximum "
        f"over x by alternating power iteration{joined} jointly over (q, x); {dims(free_C, dropped['C'])}; "
        f"{ev['c_M']} evaluations of C",
    )


__all__ = [
    "DEFAULT_SAMPLES",
    "Extremum",
    "Region",
    "RobotConstants",
    "resolve_region",
    "robot_constants",
    "tensor_norm",
]
