"""The whole diagram at the paper's settings (λ = 0.5, 50 Hz, 5 mm cubic): all six objects."""

import pytest

from drake_leap.scenario import Scenario
from drake_leap.summary import settle
from drake_leap.trials import simulate
from drake_leap.systems.spring_object import OBJECTS, lookup_object

import numpy as np


@pytest.fixture(scope="module")
def table():
    return {name: simulate(Scenario(object=name))[0] for name in OBJECTS}


@pytest.mark.parametrize("name", list(OBJECTS))
def test_estimate_within_a_tenth_of_a_percent(table, name):
    r = table[name]
    assert r["true_stiffness_n_per_mm"] == OBJECTS[name].stiffness_n_per_mm
    assert abs(r["error_percent"]) < 0.1


@pytest.mark.parametrize("name", list(OBJECTS))
def test_settles_within_1_mm_and_1_s_of_contact(table, name):
    r = table[name]
    assert r["settle_time_s"] is not None
    assert r["settle_time_s"] <= 1.0 and r["settle_deformation_mm"] <= 1.0


@pytest.mark.parametrize("name", list(OBJECTS))
def test_finger_reaches_the_commanded_depth(table, name):
    assert table[name]["deepest_deformation_mm"] == pytest.approx(5.0, abs=0.1)


def test_without_compensation_the_finger_presses_less_but_estimates_alike():
    r, _, _ = simulate(Scenario(object="potato", compensation=False))
    assert r["deepest_deformation_mm"] < 2.5  # joint stiffness M·kp (armature included) is soft against 119 N/m: 2.15 mm of 5
    assert abs(r["error_percent"]) < 0.1


def test_custom_stiffness_and_other_rate():
    r, _, _ = simulate(Scenario(stiffness_n_per_mm=0.05, rate_hz=100.0, forgetting=0.9))
    assert r["object"] == "custom" and abs(r["error_percent"]) < 0.1


def test_hand_orientation_is_configurable():
    """Pressing sideways (gravity across the squeeze axis) changes the torques, not the estimate."""
    r, logs, _ = simulate(Scenario(object="tomato", hand_rpy_deg=[0.0, 0.0, 0.0]))
    assert abs(r["error_percent"]) < 0.1


def test_settle_definition():
    t = np.arange(6) * 0.1
    x = np.array([0, 0, 1, 2, 3, 4]) * 1e-3
    k = np.array([0, 0, 0.5, 1.01, 0.99, 1.0])
    assert settle(t, k, x, 1.0) == (pytest.approx(0.1), pytest.approx(2e-3))
    assert settle(t, np.array([0, 0, 1, 1, 1, 0.5]), x, 1.0) == (None, None)
    assert settle(t, k, np.zeros(6), 1.0) == (None, None)


def test_scenario_errors_are_value_errors():
    for kwargs, message in (
        ({"object": "banana"}, "unknown object 'banana'"),
        ({"stiffness_n_per_mm": 0.0}, "stiffness must be a positive number"),
        ({"stiffness_n_per_mm": float("nan")}, "stiffness must be a positive number"),
        ({"forgetting": 0.0}, "forgetting factor must be in"),
        ({"depth_mm": -1.0}, "depth must be positive"),
        ({"depth_mm": 35.0}, "beyond the finger's reach"),
        ({"object": "lemon", "depth_mm": 36.0}, "not less than the object's diameter"),
        ({"rate_hz": 0.0}, "rate must be positive"),
        ({"duration_s": 0.0}, "duration must be positive"),
        ({"rate_hz": 25.0}, "unstable at 25 Hz"),
        ({"kd": -1.0}, "gains must be positive"),
    ):
        with pytest.raises(ValueError, match=message):
            simulate(Scenario(**kwargs))
    assert lookup_object("Sponge Ball").name == "sponge_ball"


@pytest.mark.parametrize("kwargs", [
    {},
    # Real motors, their encoders and the press-and-release estimator; an object model and the bank.
    {"hand": "realistic", "seed": 1, "depth_mm": 2.0},
    {"object_model": "hunt_crossley", "estimate_model": "hunt_crossley"},
], ids=["ideal", "realistic", "hunt_crossley"])
def test_repeated_trials_free_their_diagrams(kwargs):
    """A station's diagram and every Python system in it go when the station goes (pydrake 1.51 would
    keep every one of them: see systems/lifetime.py)."""
    import gc
    import weakref

    from pydrake.systems.framework import Diagram

    def python_systems(diagram):
        for system in diagram.GetSystems():
            if isinstance(system, Diagram):
                yield from python_systems(system)
            elif not type(system).__module__.startswith("pydrake"):
                yield system

    _, _, station = simulate(Scenario(object="lemon", duration_s=0.2, hold_s=0.0, **kwargs))
    names = {s.get_name() for s in python_systems(station.diagram)}
    alive = [weakref.ref(station.diagram)] + [weakref.ref(s) for s in python_systems(station.diagram)]
    assert len(alive) >= 5  # observer, estimator, governor, object, ...
    expected = {"realistic": {"motors", "encoders", "cycle_estimator"}, "hunt_crossley": {"hunt_crossley_estimator"}}
    assert expected.get(kwargs.get("hand") or kwargs.get("estimate_model"), set()) <= names
    del station
    gc.collect()
    assert [ref() for ref in alive if ref() is not None] == []


@pytest.mark.parametrize("name, seed", [("mango", 1), ("potato", 2)])
def test_on_real_gearboxes_no_estimate_is_sure_and_wrong(name, seed):
    """The realistic hand's stuck friction is no model's: without calibration the interval allows for
    the published friction and the torque constant's spread, so it holds the truth, and a number that
    is off is never called converged (issue 9, item 4; the full 120-trial figure is in the README)."""
    summary = simulate(Scenario(object=name, hand="realistic", seed=seed))[0]
    low, high = summary["stiffness_interval_n_per_mm"]
    assert low <= summary["true_stiffness_n_per_mm"] <= high
    assert summary["status"] != "converged" or abs(summary["error_percent"]) < 150 * (high - low) / (high + low)
