"""The settings objects of ``simulate`` and ``simulate_batch``: validated once when built, frozen,
and the same runs whether given whole (``settings=``) or field by field as keywords."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from armtrack import Robot, simulate, simulate_batch
from armtrack.errors import ArgumentError, ArmtrackError, ConfigError
from armtrack.simulation import BatchSettings, SimulationSettings
from armtrack.trajectories import Sinusoid, paper_case

SERIES = ("t", "q", "v", "q_hat", "v_hat", "tau")


def assert_identical(a, b) -> None:
    for key in SERIES:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_keywords_and_a_settings_object_give_the_same_run(paper: Robot) -> None:
    """The keyword call of earlier releases, the settings object and keywords over it: one run."""
    kw = {"mode": "sampled", "t_final": 0.3, "rate": 500.0, "substeps": 2, "check_stability": False}
    by_keywords = simulate(paper, paper_case(2), q0=[0.1, -0.1], **kw)
    settings = SimulationSettings(**kw)
    by_object = simulate(paper, paper_case(2), q0=[0.1, -0.1], settings=settings)
    assert_identical(by_keywords, by_object)
    longer = dataclasses.replace(settings, t_final=2.0)
    overridden = simulate(paper, paper_case(2), q0=[0.1, -0.1], settings=longer, t_final=0.3)
    assert_identical(by_keywords, overridden)
    assert len(by_keywords.t) == round(0.3 * 500.0) + 1
    cont = simulate(paper, paper_case(2), t_final=0.2, output_dt=0.01)
    assert cont.info["mode"] == "continuous" and len(cont.t) == 21


def test_batch_keywords_and_settings_object_give_the_same_runs(paper: Robot) -> None:
    q0s = np.array([[0.1, -0.1], [0.0, 0.05]])
    kw = {"t_final": 0.2, "rate": 1000.0, "output_dt": 0.002, "discretization": "exact", "num_threads": 1}
    a = simulate_batch(paper, paper_case(2), q0s=q0s, **kw)
    b = simulate_batch(paper, paper_case(2), q0s=q0s, settings=BatchSettings(**kw))
    assert_identical(a, b)
    assert a.info["discretization"] == "exact" and a.t.shape == (101,)


def test_an_unknown_keyword_names_the_closest_field(paper: Robot) -> None:
    with pytest.raises(
        ArgumentError, match=r"simulate\(\) got an unexpected keyword argument 'rtoll' \(did you mean 'rtol'\?\)"
    ):
        simulate(paper, paper_case(2), rtoll=1e-8)
    with pytest.raises(TypeError, match=r"simulate_batch\(\) got an unexpected keyword argument 'rtol'; its settings"):
        simulate_batch(paper, paper_case(2), rtol=1e-8)  # a batch is sampled: it has no solver
    assert issubclass(ArgumentError, ArmtrackError) and issubclass(ArgumentError, TypeError)


def test_settings_are_validated_when_built() -> None:
    cases = [
        (lambda: SimulationSettings(t_final=-1.0), r"t_final must be a positive number of seconds, got -1"),
        (
            lambda: SimulationSettings(mode="discrete"),
            r"mode must be one of \('continuous', 'sampled'\), got 'discrete'",
        ),
        (lambda: SimulationSettings(mode="sampled", t_final=0.0105), r"not a whole number of sample periods"),
        (lambda: SimulationSettings(mode="sampled", t_final=0.1, output_dt=0.0015), r"multiple of the sample period"),
        (lambda: SimulationSettings(t_final=1.0, output_dt=2.0), r"output_dt must be .* ≤ t_final, got 2.0"),
        (lambda: SimulationSettings(rate="1kHz"), r"rate must be a positive frequency in Hz \(a number\), got str"),
        (lambda: SimulationSettings(rtol=0.0), r"rtol must be a positive relative tolerance"),
        (lambda: SimulationSettings(atol=-1e-9), r"atol must be ≥ 0, got -1e-09"),
        (lambda: SimulationSettings(substeps=1.5), r"substeps must be an integer ≥ 1, got 1\.5"),
        (lambda: SimulationSettings(velocity_bound=float("nan")), r"velocity_bound must be a positive speed"),
        (lambda: SimulationSettings(check_limits="yes"), r"check_limits must be True or False, got str 'yes'"),
        (lambda: SimulationSettings(progress=3), r"progress must be True, False, None or a callable"),
        (lambda: BatchSettings(num_threads=0), r"num_threads must be a positive integer, got 0"),
        (lambda: BatchSettings(discretization="tustin"), r"discretization must be one of \('euler', 'exact'\)"),
        (lambda: BatchSettings(t_final=0.0105), r"not a whole number of sample periods"),
    ]
    for build, message in cases:
        with pytest.raises(ConfigError, match=message):
            build()


def test_settings_are_frozen_normalised_and_give_their_grid() -> None:
    s = SimulationSettings(mode="sampled", t_final=np.float32(2.0), rate=np.int64(500), substeps=2.0)
    assert (type(s.t_final), type(s.rate), type(s.substeps)) == (float, float, int)
    assert s.grid == (1.0 / 500.0, 1000, 1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.t_final = 3.0  # type: ignore[misc]
    assert s.replace(output_dt=0.01).grid == (1.0 / 500.0, 1000, 5)
    with pytest.raises(ConfigError, match="multiple of the sample period"):
        s.replace(output_dt=0.003)
    assert BatchSettings(num_threads=2.0).num_threads == 2


def test_a_settings_object_of_the_other_function_is_refused(paper: Robot) -> None:
    with pytest.raises(
        ConfigError, match=r"simulate: settings must be a SimulationSettings \(or None\), got BatchSettings"
    ):
        simulate(paper, paper_case(2), settings=BatchSettings())  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"simulate_batch: settings must be a BatchSettings"):
        simulate_batch(paper, paper_case(2), settings=SimulationSettings(mode="sampled"))  # type: ignore[arg-type]


class CountingSinusoid(Sinusoid):
    """A real sinusoid that counts how often it is evaluated."""

    calls = 0

    def evaluate(self, t):
        CountingSinusoid.calls += 1
        return super().evaluate(t)

    def evaluate_many(self, ts):
        CountingSinusoid.calls += 1
        return super().evaluate_many(ts)


def test_bad_settings_are_refused_before_any_work(paper: Robot) -> None:
    traj = CountingSinusoid(offset=[0.1, 0.2], amplitude=0.1, frequency=0.5)
    with pytest.raises(ConfigError, match="substeps"):
        simulate(paper, traj, mode="sampled", t_final=0.1, substeps=0)
    with pytest.raises(ConfigError, match="num_threads"):
        simulate_batch(paper, traj, t_final=0.1, num_threads=-2)
    assert CountingSinusoid.calls == 0
