"""The press-and-release estimate: least squares on [x, sgn ẋ] separates stiffness from friction."""

import math

import numpy as np

import pytest

from drake_leap.systems.cycle_estimator import accumulate, bias_bound, cycle_fit, cycle_stiffness


def test_both_branches_separate_stiffness_from_sliding_friction():
    K, f = 34.0, 0.05  # N/m, N: friction of the size of the force itself
    normal = np.zeros(10)
    for x in np.linspace(1e-3, 5e-3, 40):  # press: friction adds
        normal = accumulate(normal, x, 1.0, K * x + f)
    press_only = cycle_stiffness(normal)
    assert abs(press_only / K - 1) > 0.2  # one branch cannot tell friction from stiffness
    for x in np.linspace(5e-3, 2.5e-3, 20):  # release: friction subtracts
        normal = accumulate(normal, x, -1.0, K * x - f)
    assert math.isclose(cycle_stiffness(normal), K, rel_tol=1e-9)


def test_nothing_learnt_is_nan():
    assert math.isnan(cycle_stiffness(np.zeros(10)))


def test_the_bias_bound_holds_for_any_force_errors_within_their_bounds():
    K, f, rng = 34.0, 0.05, np.random.default_rng(3)
    x = np.concatenate([np.linspace(1e-3, 5e-3, 40), np.linspace(5e-3, 2.5e-3, 20)])
    sigma = np.concatenate([np.ones(40), -np.ones(20)])
    b = rng.uniform(0.0, 0.02, x.size)  # N: what stuck friction may have added to each tick's force
    sums = np.array([np.sum(x * b), np.sum(b)])

    def error_of_fit(e):
        normal = np.zeros(10)
        for xi, si, ei in zip(x, sigma, e):
            normal = accumulate(normal, xi, si, K * xi + f * si + ei)
        return abs(cycle_stiffness(normal) - K), bias_bound(normal, sums)

    for _ in range(100):
        error, bound = error_of_fit(b * rng.uniform(-1.0, 1.0, x.size))
        assert error <= bound
    # the errors that move K most (each with the sign of its coefficient in K̂): the bound is not vacuous
    A = np.array([[x @ x, x @ sigma], [x @ sigma, sigma @ sigma]])
    coefficient = np.linalg.solve(A, np.vstack([x, sigma]))[0]
    error, bound = error_of_fit(b * np.sign(coefficient))
    assert 0.5 * bound < error <= bound


def _samples(rng, n, rho, k=40.0, f=0.05, sigma=0.01):
    """Press and release samples [φ, σ, F, learnt] with AR(1) residuals of coefficient ``rho``."""
    phi = np.concatenate([np.linspace(1e-4, 5e-3, n // 2), np.linspace(5e-3, 2.5e-3, n - n // 2)])
    sign = np.concatenate([np.ones(n // 2), -np.ones(n - n // 2)])
    e = np.zeros(n)
    for i in range(1, n):
        e[i] = rho * e[i - 1] + rng.normal(0, sigma)
    return np.column_stack([phi, sign, k * phi + f * sign + e, np.ones(n)])


def test_the_hac_standard_error_is_the_ordinary_one_on_white_residuals_and_covers_coloured_ones():
    from drake_leap.systems.cycle_estimator import hac_standard_error

    rng = np.random.default_rng(3)
    white = _samples(rng, 400, 0.0)
    normal = np.zeros(10)
    for phi, sign, force, _ in white:
        normal = accumulate(normal, phi, sign, force)
    assert hac_standard_error(white) == pytest.approx(cycle_fit(normal)[1], rel=0.15)
    # coloured residuals (stick-slip, the observer's lag): the estimate's spread over many draws is
    # what the HAC error says, where the ordinary one says several times less
    estimates, hac, ordinary = [], [], []
    for _ in range(300):
        rows = _samples(rng, 400, 0.9)
        normal = np.zeros(10)
        for phi, sign, force, _ in rows:
            normal = accumulate(normal, phi, sign, force)
        k, se = cycle_fit(normal)
        estimates.append(k), hac.append(hac_standard_error(rows)), ordinary.append(se)
    spread = np.std(estimates)
    assert 0.7 < np.median(hac) / spread < 1.4 and np.median(ordinary) / spread < 0.5
    # rows not learnt are left out; too few learnt is NaN
    padded = np.vstack([white, np.zeros((50, 4))])
    assert hac_standard_error(padded) == hac_standard_error(white)
    assert np.isnan(hac_standard_error(white[:3]))


def test_the_friction_level_beyond_the_model_comes_with_an_error_that_covers_it():
    from drake_leap.systems.cycle_estimator import hac_friction

    rng = np.random.default_rng(11)
    inside = []
    for f in rng.uniform(-0.08, 0.08, 200):
        estimate, se = hac_friction(_samples(rng, 400, 0.8, f=f))
        inside.append(abs(estimate - f) <= 1.96 * se)
    assert 0.88 <= np.mean(inside) <= 0.99
    one_branch = _samples(rng, 400, 0.0)
    assert all(np.isnan(hac_friction(one_branch[one_branch[:, 1] > 0])))  # a press alone: no level to tell from K


def test_an_origin_read_short_moves_k_unless_the_origin_is_fitted():
    from drake_leap.systems.cycle_estimator import hac_fit, hac_standard_error, origin_sensitivity

    rng = np.random.default_rng(5)
    for epsilon in rng.choice([-1.0, 1.0], 5) * rng.uniform(0.5e-4, 2e-4, 5):  # m: a start pose read off by about a count
        rows = _samples(rng, 400, 0.5, k=40.0, f=0.05)
        rows[:, 2] += 40.0 * epsilon  # each force as seen from a deformation read ε short
        normal = np.zeros(10)
        for phi, sign, force, _ in rows:
            normal = accumulate(normal, phi, sign, force)
        shift = origin_sensitivity(rows) * epsilon  # what the fit without the intercept is moved by, relative
        unshifted = np.zeros(10)
        for phi, sign, force, _ in rows:
            unshifted = accumulate(unshifted, phi, sign, force - 40.0 * epsilon)
        assert cycle_stiffness(normal) - cycle_stiffness(unshifted) == pytest.approx(40.0 * shift, rel=1e-6)
        assert abs(shift) > 5e-3
        fitted = cycle_stiffness(normal, origin=True)
        assert abs(fitted - 40.0) < 4 * hac_standard_error(rows, origin=True) and abs(origin_sensitivity(rows, origin=True)) < 1e-9
        # online (normal equations) and offline (the logged samples) fits agree
        fit = hac_fit(rows, origin=True)
        assert fit.coefficients[0] == pytest.approx(fitted, rel=1e-9)
        assert abs(fit.coefficients[2] - 40.0 * epsilon) < 4 * np.sqrt(fit.covariance[2, 2])  # the intercept takes K ε


def test_the_bias_bound_holds_with_the_origin_fitted_too():
    K, f, rng = 34.0, 0.05, np.random.default_rng(8)
    x = np.concatenate([np.linspace(1e-3, 5e-3, 40), np.linspace(5e-3, 2.5e-3, 20)])
    sigma = np.concatenate([np.ones(40), -np.ones(20)])
    b = rng.uniform(0.0, 0.02, x.size)
    sums = np.array([np.sum(x * b), np.sum(b)])

    def error_of_fit(e):
        normal = np.zeros(10)
        for xi, si, ei in zip(x, sigma, e):
            normal = accumulate(normal, xi, si, K * xi + f * si + 0.003 + ei)
        return abs(cycle_stiffness(normal, origin=True) - K), bias_bound(normal, sums, origin=True)

    for _ in range(100):
        error, bound = error_of_fit(b * rng.uniform(-1.0, 1.0, x.size))
        assert error <= bound
    X = np.column_stack([x, sigma, np.ones(x.size)])
    coefficient = np.linalg.solve(X.T @ X, X.T)[0]  # the errors that move K most
    error, bound = error_of_fit(b * np.sign(coefficient))
    # a coefficient that goes as x − x̄ changes sign within a branch, which the bound's sums cannot see:
    # it holds, several times wide
    assert 0.1 * bound < error <= bound


def test_one_branch_with_the_origin_fitted_is_k_and_an_intercept_and_no_friction():
    from drake_leap.systems.cycle_estimator import hac_fit, hac_friction

    rows = _samples(np.random.default_rng(2), 400, 0.0)
    press = rows[rows[:, 1] > 0]
    fit = hac_fit(press, origin=True)
    assert not fit.both and len(fit.coefficients) == 2
    assert fit.coefficients[0] == pytest.approx(40.0, rel=0.02)  # one level of friction is an intercept too
    assert all(np.isnan(hac_friction(press, origin=True)))
