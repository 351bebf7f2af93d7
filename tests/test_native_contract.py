"""The typed contract between the Python parts and the compiled sample period.

Each part with a compiled form returns a frozen dataclass of :mod:`armtrack.parts.compiled`; the
extension binds a struct of the same name whose constructor takes exactly the same fields (all
required keywords), and enums whose members are the names the Python parts use. These tests read
both sides and hold them to each other, and hold the field names to the Python parts' own
names (constructor parameters or attributes), so that no name changes across the boundary.
"""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

from armtrack import Robot
from armtrack.errors import ConfigError
from armtrack.models.friction import FrictionModel
from armtrack.parts import compiled
from armtrack.parts.actuators import Actuator
from armtrack.parts.controllers import (
    BacksteppingController,
    ComputedTorqueController,
    PDGravityController,
    SlotineLiController,
    TorqueLimited,
)
from armtrack.parts.controllers.adaptive import AdaptiveBacksteppingController
from armtrack.parts.controllers.backstepping import FORMS
from armtrack.parts.controllers.disturbance_observer import DisturbanceObserverController
from armtrack.parts.controllers.feedforward import BacksteppingFrictionFeedforward, FrictionCompensated
from armtrack.parts.controllers.integral import IntegralBacksteppingController
from armtrack.parts.observers import (
    BackwardDifferenceObserver,
    DirtyDerivativeObserver,
    HighGainObserver,
    KalmanVelocityObserver,
    LinearVelocityObserver,
    ModelBasedObserver,
    TrueVelocity,
)
from armtrack.parts.observers.linear import DISCRETIZATIONS
from armtrack.parts.plants import PinocchioPlant
from armtrack.parts.sensors import Encoder
from armtrack.simulation import native

mod = native.module()
needs_module = pytest.mark.skipif(
    mod is None, reason=f"compiled sample period not available: {native.unavailable_reason()}"
)

#: fields a form derives from its part, named after what the part calls them (a method or a
#: cached matrix), and the part's model
DERIVED = {
    "model": "the Pinocchio model the part runs on (its robot's, or the plant's own with the armature)",
    "exact_gain": "I − e^{−L_d h}, the exact rule's gain at the period (LinearVelocityObserver._expm_cache)",
    "transition": "HighGainObserver.transition(h)",
    "controller": "TorqueLimited.controller's own form",
}


@pytest.fixture(scope="module")
def paper() -> Robot:
    return Robot.paper_arm()


def _parts(robot: Robot) -> list[tuple[object, object]]:
    """Every part with a compiled form, and its form (at h = 1 ms where it needs a period)."""
    ctrl = BacksteppingController(robot)
    parts: list[object] = [
        ctrl,
        SlotineLiController(robot),
        ComputedTorqueController(robot),
        PDGravityController(robot),
        TorqueLimited(ctrl, [60.0, 20.0]),
        DisturbanceObserverController(robot, bandwidth=[40.0, 60.0], compensate=False),
        BacksteppingFrictionFeedforward(robot, damping=0.1, friction=[0.2, 0.3], friction_velocity=0.05),
        IntegralBacksteppingController(robot, Lambda_I=2.0, limits=[60.0, 20.0]),
        AdaptiveBacksteppingController(robot, gamma=2.0),
        LinearVelocityObserver(robot, discretization="exact"),
        DirtyDerivativeObserver(robot),
        BackwardDifferenceObserver(robot, 1000.0),
        KalmanVelocityObserver(robot, 1000.0, 1e3, 1e-8),
        HighGainObserver(robot),
        TrueVelocity(robot),
        ModelBasedObserver(robot),
        PinocchioPlant(robot, damping=0.1, friction=0.2, disturbance=[0.1, 0.0]),
    ]
    out = []
    for p in parts:
        form = p.native_form(1e-3) if "h" in inspect.signature(p.native_form).parameters else p.native_form()
        out.append((p, form))
    out.append((Encoder(resolution=1e-3, delay=1), Encoder(resolution=1e-3, delay=1).native_form(robot)))
    act = Actuator(limits=[60.0, 20.0], rate_limit=1e4, delay=1)
    out.append((act, act.native_form(robot)))
    return out


def test_every_part_with_a_compiled_form_names_its_fields_as_the_part_does(paper: Robot) -> None:
    forms_seen = set()
    for part, form in _parts(paper):
        assert dataclasses.is_dataclass(form) and type(form) in compiled.FORMS, type(part).__name__
        forms_seen.add(type(form))
        names = set(inspect.signature(type(part).__init__).parameters) | set(vars(part))
        for f in dataclasses.fields(form):
            assert f.name in names or f.name in DERIVED, (
                f"{type(form).__name__}.{f.name} is not a name of {type(part).__name__} (parameters or attributes)"
            )
    assert forms_seen == set(compiled.FORMS)  # every form has a part that returns it


@needs_module
def test_the_bound_structs_have_the_dataclasses_names_and_fields() -> None:
    bound = {name for name in dir(mod) if hasattr(getattr(mod, name), "FIELDS")}
    # LoopSettings: the loop's own settings (period, substeps, stride, bound), not a part's form
    assert bound == {cls.__name__ for cls in compiled.FORMS} | {"LoopSettings"}
    for cls in compiled.FORMS:
        assert cls.field_names() == getattr(mod, cls.__name__).FIELDS, cls.__name__


@needs_module
def test_the_bound_enums_are_the_python_parts_choices() -> None:
    assert tuple(mod.TorqueForm.__members__) == compiled.TORQUE_FORMS == tuple(f for f in FORMS if f != "auto")
    assert tuple(mod.Discretization.__members__) == compiled.DISCRETIZATIONS == DISCRETIZATIONS
    for cls in compiled.FORMS:
        for field, enum, names in cls.ENUMS:
            assert tuple(getattr(mod, enum).__members__) == names, f"{cls.__name__}.{field}"


@needs_module
def test_unknown_or_missing_fields_are_refused_not_defaulted(paper: Robot) -> None:
    form = BacksteppingController(paper).native_form()
    struct = native.to_native(mod, form)
    assert struct.form == mod.TorqueForm.rnea
    np.testing.assert_array_equal(struct.K1, form.K1)
    kw = {"model": struct.model, "form": mod.TorqueForm.matrix, "Lambda1": form.Lambda1, "K1": form.K1}
    mod.BacksteppingForm(**kw)
    with pytest.raises(TypeError):
        mod.BacksteppingForm(**{k: v for k, v in kw.items() if k != "K1"})  # missing
    with pytest.raises(TypeError):
        mod.BacksteppingForm(**kw, friction=1.0)  # unknown
    with pytest.raises(AttributeError):
        struct.coulomb = 1.0  # no attribute other than the fields
    with pytest.raises(TypeError):
        mod.BacksteppingForm(*kw.values())  # keywords only, by name
    with pytest.raises(TypeError):
        compiled.BacksteppingForm(model=form.model, form="rnea", Lambda1=form.Lambda1)  # the dataclass too
    with pytest.raises(dataclasses.FrozenInstanceError):
        form.K1 = form.K1  # type: ignore[misc]


def test_an_enum_name_outside_the_cpp_enum_is_refused(paper: Robot) -> None:
    form = BacksteppingController(paper).native_form()
    with pytest.raises(ConfigError, match=r"form must be one of \('matrix', 'rnea'\) \(the C\+\+ enum TorqueForm\)"):
        dataclasses.replace(form, form="auto")
    obs = LinearVelocityObserver(paper).native_form(1e-3)
    with pytest.raises(ConfigError, match="discretization must be one of"):
        dataclasses.replace(obs, discretization="tustin")


@needs_module
def test_a_form_of_the_wrong_size_is_refused_with_what_was_expected(paper: Robot) -> None:
    from armtrack import simulate
    from armtrack.trajectories import paper_case

    plan, why = native.choose(
        paper, [BacksteppingController(paper)], [LinearVelocityObserver(paper)], PinocchioPlant.ideal(paper),
        None, None, 1e-3, 1, 1, 1e3,
    )  # fmt: skip
    assert why is None
    plan.controllers = [dataclasses.replace(plan.controllers[0], K1=np.eye(3))]
    n = 10
    ts = np.arange(n + 1) * 1e-3
    refs = paper_case(2).evaluate_many(ts)
    z = np.zeros((1, 2))
    with pytest.raises(ValueError, match=r"BacksteppingForm.K1: expected a \(2, 2\) matrix, got \(3, 3\)"):
        native.run(plan, paper, refs, z, z, z, z, n)
    assert simulate(paper, paper_case(2), t_final=0.01, mode="sampled").info["sample_period"]["implementation"] == (
        "compiled"
    )


def test_subclasses_that_change_the_rule_have_no_compiled_form(paper: Robot) -> None:
    class Halved(SlotineLiController):
        def torque(self, t, q, v_hat, ref):
            return 0.5 * super().torque(t, q, v_hat, ref)

    class Lagging(KalmanVelocityObserver):
        def step(self, t, q, ref, state, tau, dt, ref_next, *, v_hat=None):
            return state

    class Leaky(IntegralBacksteppingController):
        def integrand(self, z1, u):
            return 0.5 * super().integrand(z1, u)

    class Unprojected(AdaptiveBacksteppingController):
        def project(self, theta):
            return theta

    class Doubled(BacksteppingFrictionFeedforward):
        def torque(self, t, q, v_hat, ref):
            return 2.0 * super().torque(t, q, v_hat, ref)

    assert Halved(paper).native_form() is None
    assert Lagging(paper, 1000.0, 1e3, 1e-8).native_form(1e-3) is None
    assert TorqueLimited(Halved(paper), [60.0, 20.0]).native_form() is None
    assert Leaky(paper).native_form() is None
    assert Unprojected(paper).native_form() is None
    assert Doubled(paper).native_form() is None
    assert FrictionCompensated(Halved(paper), FrictionModel((0.1, 0.1), (0.2, 0.2))).native_form() is None


def test_wrappers_hold_only_a_plain_law(paper: Robot) -> None:
    """Limits and the friction feed-forward wrap eq. (14), Slotine–Li, computed torque or PD +
    gravity; around each other or around a law with a state the run stays in Python."""
    friction = FrictionModel((0.1, 0.1), (0.2, 0.2))
    limited = TorqueLimited(BacksteppingController(paper), [60.0, 20.0])
    integral = IntegralBacksteppingController(paper)
    assert isinstance(
        FrictionCompensated(SlotineLiController(paper), friction).native_form(), compiled.FrictionFeedforwardForm
    )
    assert FrictionCompensated(limited, friction).native_form() is None
    assert FrictionCompensated(integral, friction).native_form() is None
    assert TorqueLimited(integral, [60.0, 20.0]).native_form() is None
    assert TorqueLimited(AdaptiveBacksteppingController(paper), [60.0, 20.0]).native_form() is None
    assert TorqueLimited(BacksteppingFrictionFeedforward(paper), [60.0, 20.0]).native_form() is None
    law = BacksteppingController(paper).native_form()
    with pytest.raises(
        ConfigError, match="FrictionFeedforwardForm wraps one of the control laws, got TorqueLimitedForm"
    ):
        compiled.FrictionFeedforwardForm(
            controller=limited.native_form(),
            damping=np.zeros(2),
            friction=np.zeros(2),
            friction_velocity=np.full(2, 0.01),
        )
    assert (
        compiled.FrictionFeedforwardForm(
            controller=law, damping=np.zeros(2), friction=np.zeros(2), friction_velocity=np.full(2, 0.01)
        ).controller
        is law
    )


@needs_module
def test_a_compensating_form_of_the_wrong_size_is_refused(paper: Robot) -> None:
    """The adaptive form's parameters must be 10 per body (+ 2 per joint with friction); the
    integral's limits one per joint; a stateful law has no continuous or online compiled form."""
    from armtrack.trajectories import paper_case

    n = 10
    refs = paper_case(2).evaluate_many(np.arange(n + 1) * 1e-3)
    z = np.zeros((1, 2))
    adaptive = AdaptiveBacksteppingController(paper)
    for ctrl, bad, message in (
        (adaptive, {"nominal": np.zeros(23)}, r"AdaptiveBacksteppingForm.nominal: expected 24 numbers, got 23"),
        (adaptive, {"floor": np.zeros(3)}, r"AdaptiveBacksteppingForm.floor: expected 2 numbers, got 3"),
        (IntegralBacksteppingController(paper), {"limits": np.ones(3)},
         r"IntegralBacksteppingForm.limits: expected 2 numbers, got 3"),
    ):  # fmt: skip
        plan, why = native.choose(
            paper, [ctrl], [LinearVelocityObserver(paper)], PinocchioPlant.ideal(paper), None, None, 1e-3, 1, 1, 1e3
        )
        assert why is None
        plan.controllers = [dataclasses.replace(plan.controllers[0], **bad)]
        with pytest.raises(ValueError, match=message):
            native.run(plan, paper, refs, z, z, z, z, n)
    obs = LinearVelocityObserver(paper).native_form(None)
    for ctrl in (adaptive, IntegralBacksteppingController(paper)):
        c = native.to_native(mod, ctrl.native_form())
        p = native.to_native(mod, PinocchioPlant.ideal(paper).native_form())
        with pytest.raises(ValueError, match="a controller with a state of its own: a sampled-loop form"):
            mod.ContinuousRhs(p, c, native.to_native(mod, obs), None, np.zeros(2), np.zeros(2))
        step, info = native.online_step(ctrl, LinearVelocityObserver(paper), 1e-3, *refs)
        assert step is None and "has a state of its own" in info["reason"]


def test_sampled_data_filters_have_no_continuous_form_and_refuse_another_period(paper: Robot) -> None:
    kalman, diff = KalmanVelocityObserver(paper, 1000.0, 1e3, 1e-8), BackwardDifferenceObserver(paper, 1000.0)
    assert kalman.native_form(None) is None and diff.native_form(None) is None
    for obs in (kalman, diff):
        with pytest.raises(ConfigError, match=r"was built for the period h = 0\.001 s"):
            obs.native_form(2e-3)
    assert HighGainObserver(paper).native_form(None).transition is None
    assert LinearVelocityObserver(paper, discretization="exact").native_form(None).exact_gain is None
