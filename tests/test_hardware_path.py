"""The whole hardware path on a laptop: the real dynamixel-sdk, over a pty, to the emulated XL330 chain
whose motors are the project's Drake finger pressing an object (lock-step, real motor resolution)."""

import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import dynamixel_sdk.port_handler as port_handler
import numpy as np
import pytest

from drake_leap.emulated_hand import FingerPhysics
from drake_leap.emulator import MotorChainEmulator
from drake_leap.hardware import HardwareConfig
from drake_leap.runlog import read_log
from drake_leap.scenario import Scenario, run_on_hand
from drake_leap.spring_object import OBJECTS

SCRIPT = Path(sys.executable).parent / "drake-leap"


@pytest.fixture(autouse=True)
def patient_sdk(monkeypatch):
    # The SDK busy-polls; on a 2-core machine the emulator's thread can be starved past the default
    # 16 ms latency timer. A longer one costs time only when a reply is really missing.
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 250)


def emulated_hand(scenario, config):
    physics = FingerPhysics(scenario, config, scenario.period)
    emulator = MotorChainEmulator(list(config.pressing_ids) + list(config.held_ids), physics=physics,
                                  lockstep=True, period=scenario.period)
    physics.initialize(emulator.motors)
    return emulator, physics


def run_object(name, scenario=None):
    scenario = replace(scenario or Scenario(), object=name)
    config = HardwareConfig()
    emulator, physics = emulated_hand(scenario, config)
    with emulator:
        config.port = emulator.port_path
        result, logs, station = run_on_hand(scenario, config, realtime=False)
        torque_on = [m.torque_enabled for m in emulator.motors.values()]
    return result, logs, physics, torque_on


@pytest.fixture(scope="module")
def hardware_table():
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(port_handler, "LATENCY_TIMER", 250)
        return {name: run_object(name) for name in OBJECTS}


@pytest.mark.parametrize("name", list(OBJECTS))
def test_each_object_within_2_percent_on_the_hardware_path(hardware_table, name):
    result, logs, physics, torque_on = hardware_table[name]
    k_true = physics.target.stiffness_n_per_mm
    assert result["true_stiffness_n_per_mm"] == k_true
    assert abs(result["error_percent"]) < 2.0, result
    assert result["max_deformation_mm"] > 3.0
    assert not any(torque_on), "torque must end off"
