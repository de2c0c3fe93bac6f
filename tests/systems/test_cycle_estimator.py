"""The press-and-release estimate: least squares on [x, sgn ẋ] separates stiffness from friction."""

import math

import numpy as np

from drake_leap.systems.cycle_estimator import accumulate, cycle_stiffness


def test_both_branches_separate_stiffness_from_sliding_friction():
    K, f = 34.0, 0.05  # N/m, N: friction of the size of the force itself
    normal = np.zeros(8)
    for x in np.linspace(1e-3, 5e-3, 40):  # press: friction adds
        normal = accumulate(normal, x, 1.0, K * x + f)
    press_only = cycle_stiffness(normal)
    assert abs(press_only / K - 1) > 0.2  # one branch cannot tell friction from stiffness
    for x in np.linspace(5e-3, 2.5e-3, 20):  # release: friction subtracts
        normal = accumulate(normal, x, -1.0, K * x - f)
    assert math.isclose(cycle_stiffness(normal), K, rel_tol=1e-9)


def test_nothing_learnt_is_nan():
    assert math.isnan(cycle_stiffness(np.zeros(8)))
