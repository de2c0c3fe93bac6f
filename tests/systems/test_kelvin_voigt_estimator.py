"""The online Kelvin–Voigt RLS: tick by tick it reaches what the batch RLS reaches on the same force,
and on a simulated Kelvin–Voigt object it recovers K and c."""

import numpy as np
import pytest

from drake_leap.scenario import Scenario
from drake_leap.systems.kelvin_voigt_estimator import filter_initial, filter_step
from drake_leap.systems.model_fits import rls_fit
from drake_leap.systems.model_selection import make_series
from drake_leap.trials import simulate


def test_online_equals_the_batch_rls_on_the_same_force():
    settings = Scenario().estimator_settings()
    t = np.arange(0.0, 5.0, settings.period)
    x = 5e-3 * np.clip(t / 4.0, 0.0, 1.0) ** 2 - 1e-4
    K, c = 100.0, 3.0
    force = np.concatenate([[0.0], K * 0.5 * (x[1:] + x[:-1]).clip(0) + c * np.diff(x.clip(0)) / settings.period])
    rng = np.random.default_rng(3)
    force = force + 1e-3 * rng.standard_normal(len(force))  # a noisy force, so that the two must agree, not just both be exact
    state = filter_initial()
    for k in range(1, len(x)):
        state = filter_step(state, x[k - 1], x[k], force[k], settings)
    batch = rls_fit("kelvin_voigt", make_series(x, force, settings.period, settings.observer_gain, settings.min_deformation))
    np.testing.assert_allclose(state[2:4], list(batch.model.parameters.values()), rtol=1e-9)


def test_online_kelvin_voigt_in_the_diagram():
    summary, logs, _ = simulate(Scenario(object="mango", object_model="kelvin_voigt", estimate_model="kelvin_voigt"))
    online, truth = summary["online_kelvin_voigt_parameters"], summary["true_parameters"]
    assert online["stiffness_n_per_m"] == pytest.approx(truth["stiffness_n_per_m"], rel=1e-3)
    assert online["damping_n_s_per_m"] == pytest.approx(truth["damping_n_s_per_m"], rel=0.02)
    assert np.all(logs["kelvin_voigt_parameters"][0] == 0.0)  # nothing before contact
