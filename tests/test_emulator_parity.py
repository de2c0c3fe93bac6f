"""Issue 8's parity target on a reduced grid: the calibrated pipeline on a seeded realistic hand,
simulated and through the lock-step emulator with the real SDK, gives the same calibration and the
same estimate (the figures for more seeds and objects: ``drake-leap bench --emulator-parity``)."""

import numpy as np
import pytest

from drake_leap.benchmarks.parity import parity_grid
from drake_leap.scenario import Scenario
from drake_leap.station import encoder_resolution_mm, make_diagram
from drake_leap.systems.motor import RAD_PER_COUNT


def test_the_emulated_pipeline_matches_the_simulated_one():
    # At the paper's 50 Hz loop (half the ticks of the real-motor one: the test stays short).
    result = parity_grid(seeds=[1], objects=["potato"], base=Scenario())
    (row,) = result["rows"]
    assert row["stop_reasons"] == [None, None]
    # The target is 0.5 %; the two paths now do the same arithmetic on the same readings.
    assert abs(row["difference_percent"]) < 1e-3, row
    assert row["simulated_n_per_mm"] > 0
    assert row["summary_fields_differing"] == []  # the status, interval, RLS estimate, where it was known
    for name, difference in result["calibration_difference"][1].items():
        assert difference["relative"] < 1e-6, (name, difference)


@pytest.mark.parametrize("hand", ["ideal", "realistic"])
def test_the_simulated_chain_knows_the_start_pose_as_read(hand):
    scenario = Scenario(hand=hand, seed=2, contact_configuration_rad=[0.4, 0.5, 0.4])
    known = make_diagram(scenario).scenario
    q0 = np.array(known.contact_configuration_rad)
    if hand == "ideal":  # exact sensing: the pose itself, so the ideal table is untouched
        assert list(q0) == scenario.contact_configuration_rad
        assert known.deformation_resolution_mm == 0.0
    else:  # through the encoders: whole counts, within half a count of the truth
        counts = q0 / RAD_PER_COUNT
        assert np.allclose(counts, np.round(counts), atol=1e-9)
        assert np.all(np.abs(q0 - scenario.contact_configuration_rad) <= 0.5 * RAD_PER_COUNT + 1e-12)
        assert not np.allclose(q0, scenario.contact_configuration_rad, atol=1e-6)
        # and the interval allows for that, as on a hand (run_on_hand)
        assert known.deformation_resolution_mm == pytest.approx(encoder_resolution_mm(known)) and known.deformation_resolution_mm > 0.01


def test_the_summaries_parameters_are_compared_as_numbers_not_as_their_text():
    from drake_leap.benchmarks.parity import summary_difference

    simulated = {"parameters": '{"stiffness_n_per_m": 34.0}', "status": "not_converged"}
    close = {"parameters": '{"stiffness_n_per_m": 34.00000000001}', "status": "not_converged"}
    far = {"parameters": '{"stiffness_n_per_m": 34.1}', "status": "converged"}
    assert summary_difference(simulated, close) == []
    assert summary_difference(simulated, far) == ["parameters", "status"]
