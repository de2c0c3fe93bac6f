"""The pure conversions between control-table units and the model's (rad, rad/s, N·m)."""

import math

import pytest

from drake_leap.hardware.units import (
    RAD_PER_COUNT, VELOCITY_UNIT_RAD_S, counts_to_model, current_to_torque, model_to_counts, model_to_velocity,
    torque_to_current, velocity_to_model,
)
from hardware_helpers import KT


def test_leap_convention_motor_pi_is_model_zero():
    assert counts_to_model(2048, 1.0, math.pi) == 0.0
    assert model_to_counts(0.0, 1.0, math.pi) == 2048
    assert counts_to_model(2048 + 1024, 1.0, math.pi) == pytest.approx(math.pi / 2)  # curling closes
    assert counts_to_model(2048 + 1024, -1.0, math.pi) == pytest.approx(-math.pi / 2)
    assert RAD_PER_COUNT == 2 * math.pi / 4096


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("offset", [math.pi, 1.234])
def test_conversions_round_trip(sign, offset):
    for counts in range(-5000, 9000, 7):
        assert model_to_counts(counts_to_model(counts, sign, offset), sign, offset) == counts
    for units in range(-2047, 2048):
        assert model_to_velocity(velocity_to_model(units, sign), sign) == units
    for ma in range(-350, 351):
        assert torque_to_current(current_to_torque(ma, sign, KT), sign, KT, 350.0) == ma


def test_conversion_units_and_clamp():
    assert velocity_to_model(1, 1.0) == pytest.approx(0.229 * 2 * math.pi / 60) == VELOCITY_UNIT_RAD_S
    assert current_to_torque(1000, 1.0, KT) == pytest.approx(KT)
    assert current_to_torque(1000, -1.0, KT) == pytest.approx(-KT)
    assert torque_to_current(0.1, 1.0, KT, 350.0) == 282  # 0.1 / 0.354 A
    assert torque_to_current(0.1, -1.0, KT, 350.0) == -282
    assert torque_to_current(10.0, 1.0, KT, 350.0) == 350
    assert torque_to_current(-10.0, 1.0, KT, 350.0) == -350
    assert torque_to_current(10.0, 1.0, KT, 350.7) == 350  # never beyond the limit
    with pytest.raises(ValueError, match="not finite"):
        torque_to_current(float("nan"), 1.0, KT, 350.0)

