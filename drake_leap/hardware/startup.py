"""Bringing the motors up at ``DynamixelBus.open``: ping and model check, then operating modes and goals.

Each step is a sequence of ``Transport`` transfers; the checks between them are pure functions.
"""

import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from drake_leap.hardware.config import HardwareConfig
from drake_leap.hardware.transport import HardwareFault, Transport
from drake_leap.hardware.units import (
    ADDR_BUS_WATCHDOG, ADDR_CURRENT_LIMIT, ADDR_EMULATOR_RATE, ADDR_GOAL_CURRENT, ADDR_GOAL_POSITION, ADDR_OPERATING_MODE, ADDR_PRESENT_POSITION,
    ADDR_RETURN_DELAY_TIME, ADDR_TORQUE_ENABLE, MODE_CURRENT, MODE_CURRENT_BASED_POSITION,
    RAD_PER_COUNT, RETURN_DELAY_UNIT_US, WATCHDOG_MAX, decode_signed,
)


USB_SERIAL_SYSFS = "/sys/bus/usb-serial/devices"  # where Linux shows an FTDI adapter's latency timer
MAX_LATENCY_TIMER_MS = 2
EMULATOR_REBUILD_S = 30.0  # the longest the emulator may take to answer a new rate (a realistic hand, a loaded machine)


def latency_timer_path(port, sysfs=USB_SERIAL_SYSFS) -> Path:
    """Where Linux shows the latency timer of ``port``'s USB-serial adapter (the file may not exist)."""
    return Path(sysfs, os.path.basename(os.path.realpath(port)), "latency_timer")


def latency_timer_fix(port, sysfs=USB_SERIAL_SYSFS) -> str:
    """The command that sets ``port``'s latency timer to 1 ms, or where Linux shows it if it shows none for this port."""
    path = latency_timer_path(port, sysfs)
    return f"echo 1 | sudo tee {path}" if path.exists() else f"Linux shows it at {sysfs}/ttyUSBn/latency_timer"


def latency_timer_warning(port, sysfs=USB_SERIAL_SYSFS):
    """One line naming the fix when the port's USB-serial adapter holds each reply back for more than
    ``MAX_LATENCY_TIMER_MS`` (the FTDI default is 16 ms: a 50 Hz loop's reads would wait most of a
    period); None where Linux shows no latency timer (a pty, another adapter) or it is low."""
    path = latency_timer_path(port, sysfs)
    try:
        ms = int(path.read_text().strip())
    except (OSError, ValueError):
        return None
    if ms <= MAX_LATENCY_TIMER_MS:
        return None
    return (f"warning: port {port}: the USB adapter's latency timer is {ms} ms, so each reply may wait that long; "
            f"set it to 1 ms: echo 1 | sudo tee {path}")


def warn_if_slow_adapter(port):
    """Prints ``latency_timer_warning``'s line on stderr, if it has one."""
    warning = latency_timer_warning(port)
    if warning is not None:
        print(warning, file=sys.stderr, flush=True)


def ping_all(transport: Transport, config: HardwareConfig, answered: list) -> None:
    """Pings every ID and checks the model numbers.

    One pass without retries first, so that a bus where nothing answers fails after one timeout
    per ID; then the missing ones get the configured retries.

    Args:
        answered: filled in place with the IDs that answer, also when a later check fails, so that
            the bus can still switch those off.

    Raises:
        HardwareFault: nothing answers, or a motor is missing or of the wrong model.
    """
    models = {i: transport.ping(i, attempts=1) for i in config.all_ids}
    answered[:] = [i for i in config.all_ids if models[i] is not None]
    if all(m is None for m in models.values()):
        raise HardwareFault(f"port {config.port}: no Dynamixel motor answers at {config.baud_rate} baud "
                            f"(pinged IDs {config.all_ids})")
    for i in config.all_ids:
        model = models[i] if models[i] is not None else transport.ping(i, attempts=config.retries)
        if model is not None and i not in answered:
            answered.append(i)
        if model is None:
            raise HardwareFault(f"motor {i}: no reply to ping (not connected, wrong ID or wrong baud rate)")
        if model != config.model_number:
            raise HardwareFault(f"motor {i}: model number {model}, expected "
                                f"{config.model_number} ({config.motor_name})")


def tell_emulator_rate(transport: Transport, config: HardwareConfig, rate_hz) -> float | None:
    """On a pty (the project's emulator, ``drake-leap emulate``), reads the rate the emulator ticks at,
    which a lock-step emulator tells at ``ADDR_EMULATOR_RATE`` (mHz; in real time it tells 0), and
    if ``rate_hz`` is another, tells it ``rate_hz`` there: it takes one between runs only, every motor's
    torque off (``configure`` calls this once it has switched them off: a client killed mid-run may
    have left them on), and steps at the client's rate from then on. A real hand is not on a pty (and
    its motors read 0 there): nothing is read or written.

    Returns:
        the lock-step emulator's rate, Hz, or None (a real hand, or the emulator in real time).

    Raises:
        ValueError: the emulator did not take the rate (one line naming both).
    """
    if not str(config.port).startswith("/dev/pts/"):
        return None
    motor = config.pressing_ids[0]
    told = int.from_bytes(transport.sync_read_once(ADDR_EMULATOR_RATE, 4, [motor])[motor], "little")
    wanted = None if rate_hz is None else round(1000.0 * rate_hz)
    if told and wanted is not None and told != wanted:
        # It rebuilds its physics for the rate before it answers.
        try:
            transport.slow_write(motor, ADDR_EMULATOR_RATE, 4, wanted, limit_s=EMULATOR_REBUILD_S)
        except HardwareFault as e:
            raise ValueError(f"the emulator on {config.port} ticks at {told / 1000:g} Hz and did not take {rate_hz:g} Hz "
                             f"(it takes 1 to 1000 Hz): {e}") from None
        told = wanted
    return told / 1000.0 if told else None


def check_read_time(config: HardwareConfig, rate_hz, read, reads=5) -> float:
    """The median time ``read()`` (a tick's read) takes, s, over ``reads``; refuses a bus slower than
    ``config.max_read_delay_periods`` of the control period: the loop would act on readings that old.

    Raises:
        HardwareFault: one line naming the time, the bound and the fix.
    """
    times = []
    for _ in range(reads):
        start = time.perf_counter()
        read()
        times.append(time.perf_counter() - start)
    median, period = float(np.median(times)), 1.0 / rate_hz
    if median > config.max_read_delay_periods * period:
        raise HardwareFault(
            f"port {config.port}: a read takes {1e3 * median:.1f} ms, {100 * median / period:.0f} % of the "
            f"{1e3 * period:g} ms control period (max_read_delay_periods {config.max_read_delay_periods:g}): the "
            f"loop would act on readings that old; set the USB adapter's latency timer to 1 ms "
            f"({latency_timer_fix(config.port)}) or run at a lower --rate")
    return median


def check_current_limits(config: HardwareConfig, limits: dict) -> None:
    """Refuses a motor whose Current Limit register (``limits``: {id: 2 bytes}) is below its configured cap.

    Goal Current beyond the motor's Current Limit would be refused without a reply.
    """
    for ids, key in ((config.pressing_ids, "current_limit_ma"), (config.held_ids, "held_current_limit_ma")):
        wanted = getattr(config, key)
        for i in ids:
            limit = int.from_bytes(limits[i], "little")
            if limit < math.floor(wanted):
                raise HardwareFault(f"motor {i}: its Current Limit register is {limit} mA, below {key} {wanted:g}")


def prepare(transport: Transport, config: HardwareConfig, error_read, rate_hz=None) -> float | None:
    """Every motor's torque off, its watchdog cleared and its return delay set; with every torque
    off, the rate told to the emulator (``tell_emulator_rate``); then every motor's health and Current
    Limit checked. What any bus does before it sets the operating modes.

    Args:
        error_read: the bus's sync read group of Hardware Error Status of every motor.
        rate_hz: the control rate the bus will be driven at.

    Returns:
        the lock-step emulator's rate, Hz, or None (a real hand, or the emulator in real time).
    """
    for i in config.all_ids:
        transport.write(i, ADDR_TORQUE_ENABLE, 1, 0)  # EEPROM (Operating Mode) is locked while on
        # 0 also clears a watchdog error left by a run that died: goals are read-only until then.
        transport.write(i, ADDR_BUS_WATCHDOG, 1, 0)
        if config.return_delay_time_us is not None:
            transport.write(i, ADDR_RETURN_DELAY_TIME, 1, round(config.return_delay_time_us / RETURN_DELAY_UNIT_US))
    lock_step_rate_hz = tell_emulator_rate(transport, config, rate_hz)
    transport.check_health(error_read, config.all_ids, hint=" (reboot the motor to clear it)")
    check_current_limits(config, transport.sync_read_once(ADDR_CURRENT_LIMIT, 2, config.all_ids))
    return lock_step_rate_hz


def configure(transport: Transport, config: HardwareConfig, error_read, rate_hz=None) -> float | None:
    """``prepare``, then the operating modes, goals and torque of every motor (see ``DynamixelBus.open``).

    Returns:
        the lock-step emulator's rate, Hz, or None (a real hand, or the emulator in real time).
    """
    lock_step_rate_hz = prepare(transport, config, error_read, rate_hz)
    for i in config.pressing_ids:
        transport.write(i, ADDR_OPERATING_MODE, 1, MODE_CURRENT)
        transport.write(i, ADDR_GOAL_CURRENT, 2, 0)
    if config.hold_positions_rad is None:
        present = transport.sync_read_once(ADDR_PRESENT_POSITION, 4, config.held_ids)
        hold = [decode_signed(present[i], 0, 4) for i in config.held_ids]
    else:
        hold = [int(round(a / RAD_PER_COUNT)) for a in config.hold_positions_rad]
    for i, counts in zip(config.held_ids, hold):
        transport.write(i, ADDR_OPERATING_MODE, 1, MODE_CURRENT_BASED_POSITION)
        transport.write(i, ADDR_GOAL_CURRENT, 2, int(math.floor(config.held_current_limit_ma)))
        transport.write(i, ADDR_GOAL_POSITION, 4, counts)
    for i in config.all_ids:
        # Until the first tick (the diagram is being built) the watchdog is at its longest.
        transport.write(i, ADDR_BUS_WATCHDOG, 1, WATCHDOG_MAX if config.bus_watchdog_ms else 0)
    for i in config.held_ids:
        transport.write(i, ADDR_TORQUE_ENABLE, 1, 1)
    return lock_step_rate_hz
