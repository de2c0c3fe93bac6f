"""Object models: force laws against closed forms, the catalogue's quasi-static stiffness, bad
parameters, the contact system's state, and each estimator recovering its model from noise-free
synthetic ticks (through the observer's lag) and with honest intervals."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import Simulator

from conftest import ports
from drake_leap.systems.model_fits import Series, burgers_from_maxwell_pair, fit, tick_mean_force, observed
from drake_leap.systems.model_selection import choose, fit_models, quasi_static_interval
from drake_leap.systems.object_contact import ObjectContact
from drake_leap.systems.object_models import (
    MODELS, ObjectModel, catalogue, check_model, expm, hold_discretization, hunt_crossley_force, linear_force,
    make_model, quasi_static_stiffness, state_space,
)
from drake_leap.systems.trajectory import cubic


def test_catalogue_keeps_the_papers_stiffness_as_the_quasi_static_one_at_the_papers_depth():
    for name in MODELS:
        model = catalogue(name, 34.0)
        check_model(model)
        assert quasi_static_stiffness(model, 5e-3) == pytest.approx(34.0, rel=1e-12), name
    hc = catalogue("hunt_crossley", 34.0)
    assert quasi_static_stiffness(hc, 1.25e-3) == pytest.approx(17.0)  # √(1.25/5) of it: x^0.5


@pytest.mark.parametrize("overrides, message", [
    ({"damping_n_s_per_m": -1.0}, "damping_n_s_per_m must be zero or positive"),
    ({"exponent": 0.0}, "exponent must be positive"),
    ({"relaxed_stiffness_n_per_m": 100.0}, "relaxed stiffness 100 N/m is above the instantaneous one"),
    ({"nonsense": 1.0}, "unknown parameter nonsense"),
    ({"maxwell_viscosity_n_s_per_m": float("nan")}, "must be positive"),
])
def test_bad_parameters_are_refused_by_name(overrides, message):
    name = {"damping_n_s_per_m": "kelvin_voigt", "exponent": "hunt_crossley", "relaxed_stiffness_n_per_m": "standard_linear_solid",
            "nonsense": "spring", "maxwell_viscosity_n_s_per_m": "burgers"}[next(iter(overrides))]
    with pytest.raises(ValueError, match=message):
        make_model(name, 34.0, overrides)
    with pytest.raises(ValueError, match="unknown object model"):
        make_model("maxwell", 34.0)


def test_force_laws_are_unilateral_and_as_written():
    kv = ObjectModel("kelvin_voigt", {"stiffness_n_per_m": 50.0, "damping_n_s_per_m": 2.0})
    space = state_space(kv)
    assert linear_force(space, np.zeros(0), 0.004, 0.01) == pytest.approx(50 * 0.004 + 2 * 0.01)
    assert linear_force(space, np.zeros(0), 0.001, -0.1) == 0.0  # never pulls
    assert linear_force(space, np.zeros(0), -0.001, 0.1) == 0.0
    hc = ObjectModel("hunt_crossley", {"stiffness_n_per_m_pow_n": 2000.0, "exponent": 1.5, "damping_s_per_m": 10.0})
    assert hunt_crossley_force(hc, 0.004, 0.002) == pytest.approx(2000 * 0.004**1.5 * (1 + 1.5 * 10 * 0.002))
    assert hunt_crossley_force(hc, -0.004, 0.002) == 0.0


def test_expm_and_the_hold_discretization_are_exact():
    A = np.array([[-2.0, 1.0], [0.5, -3.0]])
    w, V = np.linalg.eig(A)
    np.testing.assert_allclose(expm(A * 0.7), (V * np.exp(w * 0.7)) @ np.linalg.inv(V), rtol=1e-12)
    # A first-order lag of a ramp x = t: s(t) = t − τ(1 − e^(−t/τ)).
    tau, h = 0.3, 0.05
    Phi, G0, G1 = hold_discretization(np.array([[-1 / tau]]), np.array([1 / tau]), h)
    s = Phi @ np.zeros(1) + G0 * 0.0 + G1 * h
    assert s[0] == pytest.approx(h - tau * (1 - np.exp(-h / tau)), rel=1e-12)


def test_standard_linear_solid_relaxes_and_burgers_creeps_as_their_closed_forms():
    sls = catalogue("standard_linear_solid", 40.0)  # K_r 40, K_i 80, τ 0.5 s
    x = np.concatenate([np.linspace(0, 4e-3, 3), np.full(200, 4e-3)])  # a fast ramp then a hold, 10 ms ticks
    force = tick_mean_force(sls, x, 0.01)
    t_hold = 0.01 * (np.arange(len(x)) - 2)
    k_i, k_r, tau = 80.0, 40.0, 0.5
    # After a ramp of 20 ms the arm holds k1·τ(1 − e^(−T/τ))/T · x at the hold's start, then decays.
    arm0 = (k_i - k_r) * 4e-3 * tau * (1 - np.exp(-0.02 / tau)) / 0.02
    expected = k_r * 4e-3 + arm0 * np.exp(-t_hold[100:] / tau)
    mean = 0.5 * (expected[1:] + expected[:-1])  # the tick means, as the law gives them, to the trapezoid
    np.testing.assert_allclose(force[101:], mean, rtol=2e-4)
    # Burgers' relaxation modulus, computed from its state space, is that of the two Maxwell arms it maps to.
    burgers = catalogue("burgers", 50.0)
    A, b, c, d, _ = state_space(burgers)
    w, _ = np.linalg.eig(A)
    taus, t = -1 / w, np.linspace(0, 60, 121)
    G = np.array([d + c @ np.linalg.solve(A, (expm(A * ti) - np.eye(2)) @ b) for ti in t])
    amplitudes = np.linalg.lstsq(np.column_stack([np.exp(-t / tau_i) for tau_i in taus]), G, rcond=None)[0]
    np.testing.assert_allclose(burgers_from_maxwell_pair(amplitudes[0], taus[0], amplitudes[1], taus[1]),
                               list(burgers.parameters.values()), rtol=1e-9)
    assert G[-1] < 0.2 * G[0]  # it flows: no equilibrium


def synthetic_series(model, h=0.02, gain=25.0, depth=5e-3, duration=4.0, hold=1.0):
    """The observer's view of ``model`` pressed along the paper's cubic (exact, noise-free)."""
    t = np.arange(0.0, duration + hold + h / 2, h)
    x = np.array([cubic(ti, depth, duration)[0] for ti in t])
    force = observed(tick_mean_force(model, x, h), h, gain)
    rows = x >= 5e-5
    rows[0] = False
    return Series(x, force, h, gain, rows)


CUSTOM = {
    "spring": {"stiffness_n_per_m": 60.0},
    "kelvin_voigt": {"stiffness_n_per_m": 60.0, "damping_n_s_per_m": 4.0},
    "hunt_crossley": {"stiffness_n_per_m_pow_n": 900.0, "exponent": 1.35, "damping_s_per_m": 8.0},
    "standard_linear_solid": {"relaxed_stiffness_n_per_m": 60.0, "instantaneous_stiffness_n_per_m": 150.0, "relaxation_time_s": 0.4},
    "burgers": {"maxwell_stiffness_n_per_m": 200.0, "maxwell_viscosity_n_s_per_m": 2500.0, "kelvin_stiffness_n_per_m": 90.0,
                "kelvin_viscosity_n_s_per_m": 30.0},
}


@pytest.mark.parametrize("name", MODELS)
def test_each_estimator_recovers_its_model_and_auto_chooses_it(name):
    truth = ObjectModel(name, CUSTOM[name])
    series = synthetic_series(truth)
    fits = fit_models(series, MODELS)
    assert choose(fits) == name
    found = fits[name]
    for key, value in truth.parameters.items():
        assert found.model[key] == pytest.approx(value, rel=1e-3), key
        low, high = found.intervals[key]
        assert low <= value <= high, key
    k, _, low, high = quasi_static_interval(found, 5e-3)
    assert k == pytest.approx(quasi_static_stiffness(truth, 5e-3), rel=1e-4) and low <= k <= high


def test_the_paper_linear_fit_is_wrong_on_a_relaxing_object_and_the_intervals_say_so():
    truth = ObjectModel("standard_linear_solid", CUSTOM["standard_linear_solid"])
    spring = fit("spring", synthetic_series(truth))
    low, high = spring.intervals["stiffness_n_per_m"]
    assert spring.model["stiffness_n_per_m"] > 1.05 * 60.0  # the unrelaxed force read as stiffness
    assert high - low > 0.01 * 60.0  # and its residual widens the interval


def test_object_contact_keeps_the_standard_linear_solid_state_and_relaxes():
    model = catalogue("standard_linear_solid", 40.0)
    n_W = np.array([0.0, 0.0, -1.0])
    contact = ObjectContact(model=model, body_index=BodyIndex(1), p_BTip=np.zeros(3), p_WContact=np.zeros(3),
                            squeeze_axis_W=n_W, time_step=1e-3)
    assert ports(contact) == ({"body_poses": 0, "body_spatial_velocities": 0}, {"spatial_force": 0, "contact_force": 1, "deformation": 1})
    simulator = Simulator(contact)
    context = simulator.get_mutable_context()
    contact.GetInputPort("body_spatial_velocities").FixValue(context, [SpatialVelocity.Zero(), SpatialVelocity.Zero()])
    contact.GetInputPort("body_poses").FixValue(context, [RigidTransform(), RigidTransform([0, 0, -0.004])])
    simulator.AdvanceTo(1e-3)  # the step from 0 to 4 mm: the dashpot has barely moved
    f0 = contact.GetOutputPort("contact_force").Eval(context)[0]
    assert f0 == pytest.approx(80.0 * 0.004, rel=0.01)
    simulator.AdvanceTo(0.5)
    expected = 40.0 * 0.004 + 40.0 * 0.004 * np.exp(-0.5 / 0.5)
    assert contact.GetOutputPort("contact_force").Eval(context)[0] == pytest.approx(expected, rel=0.01)
    assert contact.GetOutputPort("deformation").Eval(context)[0] == pytest.approx(0.004)


@pytest.mark.parametrize("name", ["kelvin_voigt", "hunt_crossley"])
def test_on_a_hand_the_contact_origin_offset_is_fitted_too(name):
    from dataclasses import replace

    truth = ObjectModel(name, CUSTOM[name])
    exact = synthetic_series(truth)
    measured = replace(exact, x=exact.x - 1e-4, fit_offset=True)  # the origin read 0.1 mm late
    found = fit(name, measured)
    assert found.contact_offset == pytest.approx(1e-4, rel=1e-3)
    for key, value in truth.parameters.items():
        assert found.model[key] == pytest.approx(value, rel=1e-3), key
    ignored = fit(name, replace(measured, fit_offset=False))
    assert max(abs(ignored.model[k] / v - 1) for k, v in truth.parameters.items()) > 0.05


@pytest.mark.parametrize("params", [CUSTOM["hunt_crossley"], {"stiffness_n_per_m_pow_n": 5000.0, "exponent": 1.8, "damping_s_per_m": 15.0}])
def test_the_online_hunt_crossley_bank_follows_the_model_tick_by_tick(params):
    from drake_leap.systems.estimator import EstimatorSettings
    from drake_leap.systems.hunt_crossley_estimator import bank_estimate, bank_initial, bank_step

    series = synthetic_series(ObjectModel("hunt_crossley", params))
    settings = EstimatorSettings(0.5, series.observer_gain, series.period)
    bank, phi, a = bank_initial(), 0.0, series.observer_gain * series.period
    for k in range(1, len(series.x)):
        bank = bank_step(bank, series.x[k - 1], series.x[k], series.force[k], phi, settings)
        phi = (1 - a) * phi + a * 0.5 * (series.x[k] + series.x[k - 1])
    k, n, alpha = bank_estimate(bank)
    assert n == pytest.approx(params["exponent"], abs=0.002)
    assert k == pytest.approx(params["stiffness_n_per_m_pow_n"], rel=0.01)
    assert alpha == pytest.approx(params["damping_s_per_m"], rel=0.02)
