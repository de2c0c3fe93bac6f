"""The hardware config: the typed YAML schema, its defaults, and errors naming the file and key."""

import math

import pytest

from drake_leap.hardware.config import HardwareConfig, load_hardware_config


def test_config_loads_from_yaml_with_defaults(tmp_path):
    path = tmp_path / "hand.yaml"
    path.write_text("port: /dev/ttyUSB3\nsigns: [1, -1, 1]\nhold_positions_rad: [3.1, 3.2, 3.3, 3.4, 3.5]\n"
                    "current_limit_ma: 300\n")
    config = load_hardware_config(path)
    assert config.port == "/dev/ttyUSB3" and config.signs == [1.0, -1.0, 1.0]
    assert config.hold_positions_rad == [3.1, 3.2, 3.3, 3.4, 3.5] and config.current_limit_ma == 300.0
    assert config.pressing_ids == [1, 2, 3] and config.held_ids == [0, 12, 13, 14, 15]
    assert config.zero_offsets_rad == [math.pi] * 3 and config.baud_rate == 4_000_000
    empty = tmp_path / "empty.yaml"
    empty.write_text("# all defaults\n")
    assert load_hardware_config(empty) == HardwareConfig()


@pytest.mark.parametrize("text, key", [
    ("bogus: 1", "bogus"),
    ("signs: [1, 2, 1]", "signs"),
    ("signs: [1, 1]", "signs"),
    ("zero_offsets_rad: [1.0]", "zero_offsets_rad"),
    ("pressing_ids: [1, 2, 300]", "pressing_ids"),
    ("pressing_ids: [1, 2]", "pressing_ids"),
    ("held_ids: [0, 3]", "motor ID 3 appears more than once"),
    ("hold_positions_rad: [1.0]", "hold_positions_rad"),
    ("baud_rate: 1234", "baud_rate"),
    ("current_limit_ma: 2000", "current_limit_ma"),
    ("held_current_limit_ma: 0", "held_current_limit_ma"),
    ("torque_constant_nm_per_a: -0.1", "torque_constant_nm_per_a"),
    ("retries: -1", "retries"),
    ("retries: 1.5", "retries"),
    ("max_read_delay_periods: 0", "max_read_delay_periods"),
    ("max_read_delay_periods: 1.5", "max_read_delay_periods"),
    ("max_read_delay_periods: .nan", "max_read_delay_periods"),
])
def test_config_errors_name_the_file_and_key(tmp_path, text, key):
    path = tmp_path / "hand.yaml"
    path.write_text(text + "\n")
    with pytest.raises(ValueError, match=f"^hardware config {path}: ") as info:
        load_hardware_config(path)
    assert key in str(info.value) and "\n" not in str(info.value)


def test_config_file_must_exist(tmp_path):
    with pytest.raises(ValueError, match="hardware config .*missing.yaml: No such file"):
        load_hardware_config(tmp_path / "missing.yaml")

