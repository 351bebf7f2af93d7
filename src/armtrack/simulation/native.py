"""The compiled sample period: one more implementation of the loop core's parts, in C++.

The optional extension module ``_armtrack_native`` (built from ``src/native`` by
``pip install`` where a C++ compiler exists) runs whole sampled runs of the period of
:mod:`armtrack.simulation.loop` on Pinocchio's C++ — the same arithmetic as the Python parts,
term by term, so both paths agree to round-off. It is used when every part of a run offers a
compiled form through its public ``native_form()`` method, one of the frozen dataclasses of
:mod:`armtrack.parts.compiled`, each the mirror of a struct the extension binds (the same name
and fields; :func:`to_native` turns one into the other):

* controller: backstepping (eq. 14, matrix and RNEA forms), Slotine–Li, computed torque,
  PD + gravity, any of them behind :class:`TorqueLimited` or plus a friction feed-forward
  (:class:`FrictionCompensated`); the compensating controllers with a state of their own
  (disturbance observer, integral and adaptive backstepping; sampled loop only);
* observer: linear (eq. 15, Euler or exact rule), dirty derivative, backward difference,
  Kalman, high-gain, true velocity, model-based;
* plant: :meth:`PinocchioPlant.native_form` (damping, smooth Coulomb friction, armature, a
  constant disturbance; RK4 hold);
* sensor: :meth:`Encoder.native_form` (quantisation, delay; the noise is drawn here with the
  run's numpy generator, exactly as the Python path draws it, and passed in);
* actuator: :meth:`Actuator.native_form` (saturation, rate limit, delay).

The same forms give the continuous right-hand side (:func:`continuous_rhs`, observers with a
continuous-time form) and the online step (:func:`online_step`). Any part without one
(``native_form()`` returning None: a callable disturbance, a custom observer, a MuJoCo plant,
...) makes the whole run take the Python path. The choice and its reason are recorded in
``result.info["sample_period"]`` (``info["rhs"]`` in continuous mode).

``ARMTRACK_NO_NATIVE=1`` in the environment disables the compiled path at run time (and skips
building it at ``pip install``). Where the module is missing, or was built against another
Pinocchio version than the one imported, armtrack logs a one-line notice once and runs the
Python path.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass, replace
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from armtrack.parts.compiled import (
    STATEFUL_FORMS,
    ActuatorForm,
    BacksteppingForm,
    EncoderForm,
    FrictionFeedforwardForm,
    PinocchioPlantForm,
    TorqueLimitedForm,
    TrueVelocityForm,
)
from armtrack.simulation.native_module import (
    BUILD_NOTE,
    ENV_DISABLE,
    MODULE,
    build_note,
    disabled,
    disabled_by_env,
    module,
    status,
    unavailable_reason,
)


#: environment variable that disables the compiled sample period (any value but "" and "0")
# ---------------------------------------------------------------------- the contract
def to_native(mod: ModuleType, form: Any) -> Any:
    """The extension's struct of the same name as the dataclass ``form``
    (:mod:`armtrack.parts.compiled`), field by field: a model becomes the extension's
    ``Model`` (loaded once), an enum name the C++ enumerator of that name, a nested form its
    struct. The struct's constructor takes exactly its fields, so a field missing on either side
    fails here, never silently defaulted."""
    enums = {name: enum for name, enum, _ in form.ENUMS}
    values = {}
    for f in fields(form):
        value = getattr(form, f.name)
        if isinstance(value, pin.Model):
            value = _native_model(mod, value)
        elif f.name in enums:
            value = getattr(getattr(mod, enums[f.name]), value)
        elif is_dataclass(value):
            value = to_native(mod, value)
        values[f.name] = value
    return getattr(mod, type(form).__name__)(**values)


#: (a copy of a model, its C++ form), newest last
_model_cache: list[tuple[pin.Model, Any]] = []


def _native_model(mod: ModuleType, model: pin.Model) -> Any:
    """``model`` in C++, through Pinocchio's own serialisation. Cached: a model equal
    (``pin.Model.__eq__``, every field) to one already loaded reuses it — a plant's model is a
    fresh copy at every run, and saving a model costs more than a short run."""
    for known, native in reversed(_model_cache):
        if known == model:
            return native
    native = mod.Model(model.saveToString())
    if len(_model_cache) >= 16:
        _model_cache.pop(0)
    _model_cache.append((pin.Model(model), native))
    return native


#: the forms that wrap a control law (its ``controller`` field)
_WRAPPERS = (TorqueLimitedForm, FrictionFeedforwardForm)


def _model_of(form: Any) -> pin.Model:
    return form.controller.model if isinstance(form, _WRAPPERS) else form.model


def _torque_form(form: Any) -> str | None:
    law = form.controller if isinstance(form, _WRAPPERS) else form
    return law.form if isinstance(law, BacksteppingForm) else None


# ---------------------------------------------------------------------- choosing the compiled path
@dataclass
class Plan:
    """Everything the compiled loop needs besides the per-run data: the parts' compiled forms
    (:mod:`armtrack.parts.compiled`; controllers and observers one per run, or one for all) and
    the loop's settings (``spec``, the extension's ``LoopSettings``)."""

    mod: ModuleType
    spec: Any
    plant: PinocchioPlantForm
    controllers: list
    observers: list
    sensor: Any
    actuator: Any
    sensor_form: EncoderForm | None
    actuator_form: ActuatorForm | None
    _native: dict = field(default_factory=dict, repr=False)

    def use_torque_form(self, form: str) -> None:
        """Evaluate eq. (14) in ``form`` ("matrix" or "rnea") in every backstepping controller."""
        self.controllers = [replace(c, form=form) if isinstance(c, BacksteppingForm) else c for c in self.controllers]
        self._native.clear()

    def native(self) -> dict:
        """The forms as the extension's structs (converted once)."""
        if not self._native:
            mod = self.mod
            self._native.update(
                plant=to_native(mod, self.plant),
                controllers=[to_native(mod, c) for c in self.controllers],
                observers=[to_native(mod, o) for o in self.observers],
                sensor=None if self.sensor_form is None else to_native(mod, self.sensor_form),
                actuator=None if self.actuator_form is None else to_native(mod, self.actuator_form),
            )
        return self._native


def choose(robot, controllers, observers, plant, sensor, actuator, h, substeps, every, bound):
    """``(plan, reason)``: a :class:`Plan` when every part has a compiled form, else ``(None, why)``.

    ``controllers``/``observers`` are lists (one per run, or one for a single run); they must
    share one model each (per-run laws, rules and gains may differ)."""
    mod = module()
    if mod is None:
        return None, unavailable_reason()
    ctrl = [c.native_form() for c in controllers]
    obs = [o.native_form(h) for o in observers]
    pl = plant.native_form()
    for what, parts, forms in (("controller", controllers, ctrl), ("observer", observers, obs)):
        missing = [p for p, f in zip(parts, forms, strict=True) if f is None]
        if missing:
            return None, f"the {what} {type(missing[0]).__name__} has no compiled form"
    if pl is None:
        return None, f"the plant {type(plant).__name__} has no compiled form with these settings"
    for what, forms in (("controllers", ctrl), ("observers", obs)):
        if len({id(_model_of(f)) for f in forms}) > 1:
            return None, f"the runs' {what} run on different models"
    sens = None if sensor is None else sensor.native_form(robot)
    act = None if actuator is None or actuator.is_identity else actuator.native_form(robot)
    spec = mod.LoopSettings(h=float(h), substeps=int(substeps), every=int(every), velocity_bound=float(bound))
    return Plan(mod, spec, pl, ctrl, obs, sensor, actuator, sens, act), None


def continuous_rhs(controller, observer, plant, tau_max, q0, state0):
    """``(rhs, info)``: the continuous closed loop's right-hand side in C++ when the controller,
    the observer (in continuous time: ``native_form(None)``) and the plant have compiled forms,
    else ``(None, info)``.

    ``rhs(y, θ_d, q̇_d, q̈_d) -> ẏ`` at y = (x, q̇, s) (q = q0 ⊕ x, the observer state =
    ``state0`` ⊕ s) and the reference at t, the numbers of the Python right-hand side of
    :func:`armtrack.simulation.modes.continuous` to round-off; ``tau_max`` ``(nv,)`` or None
    clips the torque. ``info`` is ``result.info["rhs"]``: which implementation and why."""
    mod = module()
    if mod is None:
        return None, describe(None, unavailable_reason())
    ctrl, obs, pl = controller.native_form(), observer.native_form(None), plant.native_form()
    if ctrl is None:
        return None, describe(None, f"the controller {type(controller).__name__} has no compiled form")
    if obs is None:
        return None, describe(None, f"the observer {type(observer).__name__} has no compiled continuous form")
    if pl is None:
        return None, describe(None, f"the plant {type(plant).__name__} has no compiled form with these settings")
    limits = None if tau_max is None else np.asarray(tau_max, dtype=float)
    q_hat0 = np.asarray(observer.position(state0), dtype=float)
    c, o, p = (to_native(mod, f) for f in (ctrl, obs, pl))
    rhs = mod.ContinuousRhs(p, c, o, limits, np.asarray(q0, dtype=float), q_hat0)
    return rhs, _compiled(mod, ctrl)


def online_step(controller, observer, h: float, q_ref: np.ndarray, v_ref: np.ndarray, a_ref: np.ndarray):
    """``(step, info)``: the measurement half of the period in C++ for
    :class:`armtrack.online.Tracker` (``_armtrack_native.OnlineStep``) when the controller and
    the observer have compiled forms, else ``(None, info)``. ``q_ref`` ``(n, nq)``
    (configurations), ``v_ref``, ``a_ref`` ``(n, nv)``: the reference on the grid k h, read in
    place (keep them unchanged). ``info`` says which implementation and why."""
    mod = module()
    if mod is None:
        return None, describe(None, unavailable_reason())
    ctrl, obs = controller.native_form(), observer.native_form(h)
    if ctrl is None or obs is None:
        part = controller if ctrl is None else observer
        return None, describe(None, f"{type(part).__name__} has no compiled form")
    if isinstance(obs, TrueVelocityForm):
        return None, describe(None, "a true-velocity observer needs the plant's velocity, which an online loop lacks")
    if isinstance(ctrl, STATEFUL_FORMS):
        return None, describe(None, f"{type(controller).__name__} has a state of its own, advanced in Python online")
    refs = [np.ascontiguousarray(r, dtype=float) for r in (q_ref, v_ref, a_ref)]
    step = mod.OnlineStep(to_native(mod, ctrl), to_native(mod, obs), float(h), *refs)
    return step, _compiled(mod, ctrl, plant=False)


def describe(plan: Plan | None, reason: str | None) -> dict:
    """``result.info["sample_period"]``: which implementation ran the periods, and why."""
    if plan is None:
        return {"implementation": "python", "reason": reason}
    return _compiled(plan.mod, plan.controllers[0])


def _compiled(mod: ModuleType, ctrl: Any, *, plant: bool = True) -> dict:
    """The description of a compiled implementation with the controller form ``ctrl`` (its
    torque form for eq. 14) and, with a plant, its ABA convention."""
    info = {"implementation": "compiled", "module": MODULE, "pinocchio": mod.PINOCCHIO_VERSION}
    form = _torque_form(ctrl)
    if form is not None:
        info["torque_form"] = form
    if plant:
        info["aba_convention"] = "world"
    return info


# ---------------------------------------------------------------------- running
@dataclass
class Runs:
    """What the compiled loop returns for N runs: recorded rows and per-run counters."""

    q: np.ndarray
    v: np.ndarray
    q_hat: np.ndarray
    v_hat: np.ndarray
    tau: np.ndarray
    x_end: np.ndarray
    v_end: np.ndarray
    state_end: np.ndarray
    counters: dict
    #: a disturbance observer's residual at every sample ``(N, n_steps + 1, nv)`` (N·m), or None
    residual: np.ndarray | None = None
    #: a compensating controller's state after the run ``(N, its size)`` (the integral ξ, the
    #: adapted θ̂), or None
    controller_state: np.ndarray | None = None


def run(
    plan: Plan,
    robot,
    refs,
    q0,
    v0,
    q_hat0,
    theta0,
    n_steps: int,
    threads: int = 1,
    out=None,
    runs: slice | None = None,
    residual: bool = False,
    controller_state: int = 0,
) -> Runs:
    """Run N sampled loops in C++.

    Args:
        refs: ``(q_d, q̇_d, q̈_d)``: ``(n_steps + 1, nq | nv)`` shared by all runs, or
            ``(N, n_steps + 1, ·)`` one per run.
        q0, q_hat0: ``(N, nq)`` configurations; v0, theta0 ``(N, nv)`` (θ0: unwrapped joint
            coordinates of q0, the origin of the recorded q).
        threads: runs in parallel (each run on one thread; the numbers do not depend on it).
        out: optional dict of preallocated ``(N, rows, nv)`` arrays q, v, q_hat, v_hat, tau.
        runs: which of the plan's per-run controllers/observers these N runs are (default all).
        residual: record a disturbance observer's residual at every sample (``Runs.residual``).
        controller_state: the size of a compensating controller's state to return after the run
            (``Runs.controller_state``; 0: none).
    """
    nq, nv = robot.nq, robot.nv
    # C-ordered float64 inputs, read only in C++ (no copy where they already are)
    q0, v0, q_hat0, theta0 = (np.ascontiguousarray(x, dtype=float) for x in (q0, v0, q_hat0, theta0))
    n = q0.shape[0]
    rows = n_steps // plan.spec.every + 1
    q_d, v_d, a_d = (np.ascontiguousarray(r, dtype=float) for r in refs)
    noise = _noise(plan.sensor, robot, n_steps + 1)
    forms = plan.native()

    def per_run(items: list) -> list:
        return items if len(items) == 1 or runs is None else items[runs]

    if out is None:
        out = {k: np.empty((n, rows, nv)) for k in ("q", "v", "q_hat", "v_hat", "tau")}
    x_end, v_end, state_end = np.empty((n, nv)), np.empty((n, nv)), np.empty((n, nq + nv))
    res = np.zeros((n, n_steps + 1, nv)) if residual else np.empty(0)
    cs = np.zeros((n, controller_state)) if controller_state else np.empty(0)
    counters = plan.mod.run(
        forms["plant"], per_run(forms["controllers"]), per_run(forms["observers"]), forms["sensor"],
        forms["actuator"], plan.spec, n, q_d.ndim == 2, n_steps, q_d, v_d, a_d, noise, q0, v0, q_hat0, theta0,
        out["q"], out["v"], out["q_hat"], out["v_hat"], out["tau"], x_end, v_end, state_end, res, cs, int(threads),
    )  # fmt: skip
    return Runs(**out, x_end=x_end, v_end=v_end, state_end=state_end, counters=counters,
                residual=res if residual else None, controller_state=cs if controller_state else None)  # fmt: skip


def _noise(sensor, robot, n_samples: int) -> np.ndarray:
    """σ ⊙ the standard normals the Python encoder would draw, ``(n_samples, nv)`` (empty without noise)."""
    if sensor is None:
        return np.empty(0)
    z = sensor.noise(robot, n_samples)
    return np.empty(0) if z is None else np.array(z, dtype=float, order="C")


def sensor_report(plan: Plan, counters: dict, i: int) -> dict | None:
    """``info["sensor"]`` of run i, as :meth:`armtrack.parts.sensors.encoder.EncoderRun.report` gives it."""
    if plan.sensor is None or plan.sensor_form is None:
        return None
    return {
        **plan.sensor.describe(),
        "resolution_per_joint": np.asarray(plan.sensor_form.resolution, dtype=float).tolist(),
        "samples": counters["samples"][i],
        "max_quantisation_noise_error": counters["sensor_max_error"][i],
    }


def actuator_report(plan: Plan, robot, counters: dict, i: int) -> dict | None:
    """``info["actuator"]`` of run i, as :meth:`armtrack.parts.actuators.actuator.ActuatorRun.report` gives it."""
    if plan.actuator is None or plan.actuator.is_identity:
        return None
    n = max(counters["samples"][i], 1)
    return {
        **plan.actuator.describe(robot),
        "samples": counters["samples"][i],
        "saturated_fraction": counters["saturated_samples"][i] / n,
        "saturated_joint_fraction": counters["saturated_entries"][i] / max(counters["samples"][i] * robot.nv, 1),
        "rate_limited_fraction": counters["rate_limited_samples"][i] / n,
    }


def floor_seconds(robot, n: int = 2000) -> float | None:
    """Seconds per sampled step of the floor, 4 ABA + 2 RNEA on ``robot`` in C++ (None without the module)."""
    mod = module()
    if mod is None:
        return None
    rng = np.random.default_rng(0)
    q = robot.random_configuration(rng)
    v, tau = rng.normal(size=(2, robot.nv))
    return float(mod.floor_seconds(_native_model(mod, robot.model), q, v, tau, int(n)))


#: the extension's availability, re-exported from :mod:`armtrack.simulation.native_module`
__all__ = [
    "BUILD_NOTE",
    "ENV_DISABLE",
    "MODULE",
    "Plan",
    "Runs",
    "actuator_report",
    "build_note",
    "choose",
    "continuous_rhs",
    "describe",
    "disabled",
    "disabled_by_env",
    "floor_seconds",
    "module",
    "online_step",
    "run",
    "sensor_report",
    "status",
    "to_native",
    "unavailable_reason",
]
