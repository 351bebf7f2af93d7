"""The paper's backstepping tracking controller (eqs. 7–14), in matrix or RNEA form.

The RNEA form is derived in docs/derivations.md, section 1.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from armtrack.errors import ConditionError, ConfigError
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, Gain, GainLike
from armtrack.parts.chart import JointChart
from armtrack.parts.compiled import BacksteppingForm, changes_rule
from armtrack.parts.controllers.base import Controller, ControllerBatch, ControllerRun
from armtrack.parts.gain_ops import GainBatch, gain_product
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot

#: the ways of evaluating the model part of eq. (14), see :class:`BacksteppingController`
FORMS = ("auto", "matrix", "rnea")

#: 1/(2√2): u/√2 = (q̂̇ + q̇_r) · 1/(2√2) is the velocity argument of the RNEA form's first call
_C_U = 0.5 / np.sqrt(2.0)

CoriolisFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


class BacksteppingController(Controller):
    r"""Backstepping tracking law of eq. (14), fed with the observer's velocity estimate.

        z1  = q − q_d                                                   (7)
        q̇_r = q̇_d − Λ1 z1                                               (11)
        τ   = M(q) q̈_d + C(q, q̂̇) q̇_r − z1 − K1 (q̂̇ − q̇_r) + G(q)          (14)

    exactly as written in the paper: the feed-forward term is M(q) q̈_d (not M(q) q̈_r).
    Shapes: q ``(nq,)``, z1, q̇_r, q̂̇, τ ``(nv,)``; Λ1 (1/s) and K1 (N·m·s/rad) are symmetric
    positive-definite ``(nv, nv)``. ``z1`` is taken on the configuration manifold
    (``Robot.difference(q_d, q)``).

    Two forms compute the model part  τ_m = M(q) q̈_d + C(q, q̂̇) q̇_r + G(q) (the same numbers
    to round-off):

    * ``form="auto"`` (default): whichever is faster where the law runs — the matrix form in the
      Python single-run path, the RNEA form in the compiled sample period and in batches (with
      Pinocchio's C, which satisfies Property 3; a user-supplied ``coriolis`` always gets the
      matrix form). ``result.info["sample_period"]["torque_form"]`` says which ran.
    * ``form="matrix"``: M by CRBA, C by ``computeCoriolisMatrix``, G by generalised
      gravity, then two matrix–vector products. O(n²) memory and work per sample.
    * ``form="rnea"``: two RNEA calls and no n×n matrix, O(n) — the form for long chains and
      the one the batch engine uses. With rnea(q, w, α) = M α + C(q, w) w + G and
      c(x, y) = C(q, x) y, Property 3 (eq. 5: c symmetric) and bilinearity give the polarisation
      identity c(a, b) = c(u, u) − c(d, d) with u = (a + b)/2, d = (a − b)/2, hence, for
      a = q̂̇, b = q̇_r,

          τ_m = 2 · rnea(q, u/√2, q̈_d/2) − rnea(q, d, 0)

      (the first call gives M q̈_d + c(u, u) + 2G, the second c(d, d) + G). One call cannot
      do it in general: it gives M α + c(w, w) + G, and c(w, w) need not reach c(a, b) (on the
      paper's arm the second entry of c(w, w) is h w₁² ≥ 0, that of c(a, b) is h a₁ b₁, of
      either sign), so two is the least. The identity needs Property 3; the constructor checks it
      (:func:`check_property3`) and refuses the form with :class:`ConditionError` where it
      fails.

    Args:
        robot: the controller's model of the arm.
        Lambda1, K1: gains (scalar, per-joint vector or ``(nv, nv)`` matrix).
        form: ``"auto"``, ``"matrix"`` or ``"rnea"``.
        coriolis: optional C(q, q̇) ``(nv, nv)`` to use instead of Pinocchio's (e.g. a
            closed-form factorisation). The matrix form uses it as given; the RNEA form can
            only reproduce a C that satisfies Property 3 and C(q, q̇) q̇ = RNEA's velocity
            term, and is refused otherwise.
    """

    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(Lambda1=Kind.GAIN, K1=Kind.MASS_GAIN, form=Kind.STR, coriolis=Kind.PYTHON)

    def __init__(
        self,
        robot: Robot,
        Lambda1: GainLike | Gain = PAPER_LAMBDA1,
        K1: GainLike | Gain = PAPER_K1,
        *,
        form: str = "auto",
        coriolis: CoriolisFn | None = None,
    ) -> None:
        if form not in FORMS:
            raise ConfigError(f"BacksteppingController: form must be one of {FORMS}, got {form!r}")
        if coriolis is not None and not callable(coriolis):
            raise ConfigError(f"BacksteppingController: coriolis must be a callable (q, v) -> C, got {coriolis!r}")
        self.robot = robot
        self.Lambda1 = Gain.of(Lambda1, robot.nv, "Lambda1")
        self.K1 = Gain.of(K1, robot.nv, "K1")
        self.form = form
        #: the form the Python per-sample paths evaluate ("auto" runs the matrix form there)
        self._rnea = form == "rnea"
        self.coriolis = coriolis
        self._model = robot.model
        self._data = robot.model.createData()
        self._L1 = self.Lambda1.matrix
        self._K = self.K1.matrix
        # x ↦ K x; elementwise for a diagonal K and ndarray.dot otherwise: the same numbers as
        # K @ x, at a third of the cost for small n
        self._L1x, self._Kx = gain_product(self.Lambda1), gain_product(self.K1)
        self._zero = np.zeros(robot.nv)
        self._flat = robot.nq == robot.nv  # q1 ⊖ q0 = q1 − q0, the same numbers as pin.difference
        if form == "rnea":
            check_property3(robot, coriolis, what="the RNEA form of BacksteppingController")
        # Pinocchio's Python crba returns the symmetric M (it fills the lower triangle from the
        # upper one); older bindings returned the upper triangle only. Symmetrise only if needed.
        self._crba_is_full = _crba_returns_full(self._model, self._data)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) ``(nv, nv)`` by CRBA, symmetric, in the controller's own Pinocchio data."""
        M = pin.crba(self._model, self._data, q)
        return M if self._crba_is_full else np.triu(M) + np.triu(M, 1).T

    def model_torque(self, q: np.ndarray, v_hat: np.ndarray, v_r: np.ndarray, a_d: np.ndarray) -> np.ndarray:
        """τ_m = M(q) q̈_d + C(q, q̂̇) q̇_r + G(q) ``(nv,)`` (N·m), in the chosen form."""
        return self._model_torque(q, v_hat, v_r, v_hat - v_r, a_d)

    def _model_torque(self, q, v_hat, v_r, s, a_d) -> np.ndarray:
        """:meth:`model_torque` given also s = q̂̇ − q̇_r, which :meth:`torque` needs anyway."""
        model, data = self._model, self._data
        if self._rnea:
            u = (v_hat + v_r) * _C_U
            return 2.0 * pin.rnea(model, data, q, u, 0.5 * a_d) - pin.rnea(model, data, q, 0.5 * s, self._zero)
        M = self.mass_matrix(q)
        C = pin.computeCoriolisMatrix(model, data, q, v_hat) if self.coriolis is None else self.coriolis(q, v_hat)
        G = pin.computeGeneralizedGravity(model, data, q)
        return M.dot(a_d) + C.dot(v_r) + G

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        z1 = q - ref.q if self._flat else pin.difference(self._model, ref.q, q)
        v_r = ref.v - self._L1x(z1)
        s = v_hat - v_r
        return self._model_torque(q, v_hat, v_r, s, ref.a) - z1 - self._Kx(s)

    def describe(self) -> dict:
        d = {
            "controller": "BacksteppingController",
            "Lambda1": self.Lambda1.to_list(),
            "K1": self.K1.to_list(),
            "form": self.form,
        }
        if self.coriolis is not None:
            d["coriolis"] = getattr(self.coriolis, "__name__", type(self.coriolis).__name__)
        return d

    def native_form(self) -> BacksteppingForm | None:
        """Eq. (14) for the compiled sample period: form (``"auto"`` gives the RNEA form, the
        cheaper one in C++), Λ1 and K1 ``(nv, nv)`` and the model; None with a user-supplied
        ``coriolis`` (or in a subclass that changes the law)."""
        if self.coriolis is not None or changes_rule(self, BacksteppingController, "torque", "start"):
            return None
        form = "matrix" if self.form == "matrix" else "rnea"
        return BacksteppingForm(model=self._model, form=form, Lambda1=self._L1, K1=self._K)

    def start(self, h: float) -> ControllerRun:
        """Per-run form: for nq == nv, eq. (14) with plain differences (z1 = q − q_d) and the
        array constants of a hand-written loop; the same numbers as :meth:`torque`."""
        if self.robot.nq == self.robot.nv:
            return _FlatBacksteppingRun(self)
        return self

    def start_batch(self, members, robot, h) -> ControllerBatch:
        """Vectorised over runs (two ``rneaInParallel`` calls per sample, the RNEA form) when
        every member is a BacksteppingController on the same model with Pinocchio's C; the
        matrix form gives the same torque to round-off (Property 3, checked here)."""
        same = all(
            isinstance(m, BacksteppingController) and m.robot.model is self.robot.model and m.coriolis is None
            for m in members
        )
        if not same:
            return super().start_batch(members, robot, h)
        check_property3(self.robot, what="the batch form of BacksteppingController (the RNEA form of eq. 14)")
        return _BacksteppingBatch(members, robot)


class _FlatBacksteppingRun:
    """Eq. (14) per sample for nq == nv (see :meth:`BacksteppingController.start`).

    ``torque`` is a closure over the gains, model, data and array constants (no attribute
    lookups per sample), specialised once for the form, the Coriolis source and whether
    ``pin.crba`` fills the lower triangle."""

    def __init__(self, ctrl: BacksteppingController) -> None:
        model, data = ctrl.robot.model, ctrl.robot.model.createData()
        L1, K1 = gain_product(ctrl.Lambda1), gain_product(ctrl.K1)
        nv = ctrl.robot.nv
        crba, coriolis, gravity, rnea = pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity, pin.rnea
        if ctrl._rnea:
            c_u, half, two, zero = np.full(nv, _C_U), np.full(nv, 0.5), np.full(nv, 2.0), np.zeros(nv)

            def torque(t, q, v_hat, ref):
                z1 = q - ref.q
                v_r = ref.v - L1(z1)
                s = v_hat - v_r
                u = (v_hat + v_r) * c_u
                tau = two * rnea(model, data, q, u, half * ref.a) - rnea(model, data, q, half * s, zero)
                return tau - z1 - K1(s)

        elif ctrl.coriolis is None and _crba_returns_full(model, data):

            def torque(t, q, v_hat, ref):
                z1 = q - ref.q
                v_r = ref.v - L1(z1)
                s = v_hat - v_r
                M, C = crba(model, data, q), coriolis(model, data, q, v_hat)
                tau = M.dot(ref.a) + C.dot(v_r) + gravity(model, data, q)
                return tau - z1 - K1(s)

        else:
            mass = ctrl.mass_matrix
            C_of = (lambda q, v: coriolis(model, data, q, v)) if ctrl.coriolis is None else ctrl.coriolis

            def torque(t, q, v_hat, ref):
                z1 = q - ref.q
                v_r = ref.v - L1(z1)
                s = v_hat - v_r
                tau = mass(q).dot(ref.a) + C_of(q, v_hat).dot(v_r) + gravity(model, data, q)
                return tau - z1 - K1(s)

        self.torque = torque


class _BacksteppingBatch(ControllerBatch):
    """Eq. (14) for N runs in the RNEA form, by ``pinocchio.rneaInParallel`` (see
    :meth:`BacksteppingController.start_batch`); measurements and θ_d in joint coordinates."""

    def __init__(self, members, robot: Robot) -> None:
        self.model = members[0].robot.model
        self.chart = JointChart(robot)
        self.L1 = GainBatch([m.Lambda1 for m in members])
        self.K1 = GainBatch([m.K1 for m in members])
        self.num_threads, self.max_threads = 1, 1
        self.pool = pin.ModelPool(self.model, 1)
        self._alloc(len(members))

    def _alloc(self, n: int) -> None:
        nv = self.model.nv
        self.r1, self.r2, self.ff = (np.empty((n, nv)) for _ in range(3))
        self.zeros = np.zeros((n, nv))

    def use_threads(self, num_threads: int, max_threads: int) -> None:
        if max_threads > self.max_threads:
            self.pool = pin.ModelPool(self.model, max_threads)
            self.max_threads = max_threads
        self.num_threads = num_threads

    def torque(self, t, Y, v_hat, ref):
        chart = self.chart
        z1 = chart.wrap(Y - ref.q)
        v_r = ref.v - self.L1(z1)
        s = v_hat - v_r
        q = chart.configuration(Y)
        n, pool, rnea_par = self.num_threads, self.pool, pin.rneaInParallel
        np.multiply(ref.a, 0.5, out=self.ff)
        rnea_par(n, pool, q.T, ((v_hat + v_r) * _C_U).T, self.ff.T, self.r1.T)
        rnea_par(n, pool, q.T, (0.5 * s).T, self.zeros.T, self.r2.T)
        return 2.0 * self.r1 - self.r2 - z1 - self.K1(s)

    def keep(self, mask):
        self.L1.keep(mask)
        self.K1.keep(mask)
        self._alloc(int(np.count_nonzero(mask)))


def _crba_returns_full(model: pin.Model, data: pin.Data) -> bool:
    """Whether ``pin.crba`` returns the full symmetric M (checked at a random configuration)."""
    if model.nv < 2:
        return True
    q = pin.integrate(model, pin.neutral(model), np.linspace(0.3, 0.9, model.nv))
    M = pin.crba(model, data, q)
    return bool(np.array_equal(M, M.T))


def property3_defect(
    robot: Robot, coriolis: CoriolisFn | None = None, *, samples: int = 8, seed: int = 0
) -> tuple[float, float]:
    """How far C is from the Christoffel form the RNEA form relies on, as two relative errors.

    At ``samples`` random (q, x, y) (fixed ``seed``) it measures

    * the asymmetry  ‖C(q, x) y − C(q, y) x‖ / (‖C(q, x)‖ ‖y‖ + ‖C(q, y)‖ ‖x‖)   (Property 3, eq. 5);
    * the mismatch  ‖C(q, x) x − (rnea(q, x, 0) − G(q))‖ / ‖rnea(q, x, 0) − G(q)‖

    and returns the largest of each. ``coriolis`` is C(q, q̇) → ``(nv, nv)``; default
    Pinocchio's ``computeCoriolisMatrix``. Both are ~1e-15 for Pinocchio's C on every model
    tried (its C is built from the Christoffel symbols, which are symmetric in the two
    velocity indices), so the check only rejects user-supplied factorisations.
    """
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(seed)
    if coriolis is None:

        def coriolis(q: np.ndarray, v: np.ndarray) -> np.ndarray:
            return np.array(pin.computeCoriolisMatrix(model, data, q, v))

    asym = mismatch = 0.0
    zero = np.zeros(robot.nv)
    for _ in range(samples):
        q = robot.random_configuration(rng)
        x, y = rng.normal(size=(2, robot.nv))
        Cx, Cy = np.asarray(coriolis(q, x), dtype=float), np.asarray(coriolis(q, y), dtype=float)
        if Cx.shape != (robot.nv, robot.nv):
            raise ConfigError(f"coriolis(q, v) must return an ({robot.nv}, {robot.nv}) matrix, got shape {Cx.shape}")
        scale = np.linalg.norm(Cx, 2) * np.linalg.norm(y) + np.linalg.norm(Cy, 2) * np.linalg.norm(x)
        if scale > 0:
            asym = max(asym, float(np.linalg.norm(Cx @ y - Cy @ x) / scale))
        h = pin.rnea(model, data, q, x, zero) - pin.computeGeneralizedGravity(model, data, q)
        norm_h = np.linalg.norm(h)
        if norm_h > 0:
            mismatch = max(mismatch, float(np.linalg.norm(Cx @ x - h) / norm_h))
    return asym, mismatch


def check_property3(
    robot: Robot,
    coriolis: CoriolisFn | None = None,
    *,
    rtol: float = 1e-9,
    samples: int = 8,
    seed: int = 0,
    what: str = "the RNEA form",
) -> None:
    """Raise :class:`ConditionError` unless C(q, x) y = C(q, y) x (Property 3, eq. 5) and
    C(q, x) x = rnea(q, x, 0) − G(q), to relative ``rtol``, at random states
    (see :func:`property3_defect`)."""
    asym, mismatch = property3_defect(robot, coriolis, samples=samples, seed=seed)
    if asym > rtol:
        raise ConditionError(
            f"robot '{robot.name}': {what} needs Property 3, C(q, x) y = C(q, y) x, but the Coriolis "
            f"matrix used violates it (relative asymmetry {asym:.3g} > {rtol:g}): it is not the Christoffel "
            "factorisation, so C(q, q̂̇) q̇_r cannot be recovered from RNEA calls. Use form='matrix', or "
            "leave coriolis=None to use Pinocchio's Christoffel-consistent C"
        )
    if mismatch > rtol:
        raise ConditionError(
            f"robot '{robot.name}': {what} reproduces the model's Coriolis/centripetal torque, but the "
            f"Coriolis matrix used gives C(q, q̇) q̇ ≠ rnea(q, q̇, 0) − G(q) (relative error {mismatch:.3g} "
            f"> {rtol:g}): it describes another model. Use form='matrix' or coriolis=None"
        )
