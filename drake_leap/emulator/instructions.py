"""Protocol 2.0 instructions as a chain of XL330s executes them.

``execute(bus, packet)`` runs one instruction packet against the motors on a ``Bus`` and returns the
status packets to send, in order. The handlers keep no state of their own: the emulator calls
``execute`` under its lock with its motors and silenced IDs, and reads back whether the packet wrote
Goal Current (its lock-step physics advances on that).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from drake_leap.emulator.control_table import (
    ADDR_EMULATOR_RATE, ADDR_GOAL_CURRENT, ADDR_REGISTERED_INSTRUCTION, TABLE_SIZE, MotorState,
)
from drake_leap.emulator.protocol import (
    BROADCAST_ID, ERR_DATA_LENGTH, ERR_INSTRUCTION, INST_ACTION, INST_BULK_READ, INST_BULK_WRITE,
    INST_FAST_SYNC_READ, INST_PING, INST_READ, INST_REBOOT, INST_REG_WRITE, INST_SYNC_READ,
    INST_SYNC_WRITE, INST_WRITE, Packet, build_fast_sync_status, build_status, u16,
)

_READ_INSTRUCTIONS = (INST_READ, INST_SYNC_READ, INST_FAST_SYNC_READ, INST_BULK_READ)


@dataclass
class Bus:
    """The chain as one instruction packet finds it.

    Attributes:
        motors: motors on the bus by ID (the emulator's own dict, re-keyed in place on an ID change).
        silent: IDs of motors that neither hear nor answer.
        goal_current_written: whether the packet wrote Goal Current (address 102) to a motor.
        take_rate: lock-step, ``take_rate(mHz)`` takes a client's control rate written at
            ``ADDR_EMULATOR_RATE`` (read-only on a motor: None refuses it) and returns the error number.
    """

    motors: dict[int, MotorState]
    silent: set[int]
    goal_current_written: bool = False
    take_rate: Callable[[int], int] | None = None

    def listening(self, motor_id: int) -> MotorState | None:
        """The motor with that ID if it is on the bus and not silenced."""
        if motor_id in self.silent:
            return None
        return self.motors.get(motor_id)

    def targets(self, packet_id: int) -> list[MotorState]:
        """Motors an instruction addressed to ``packet_id`` reaches (all for broadcast)."""
        if packet_id == BROADCAST_ID:
            return [self.motors[i] for i in sorted(self.motors) if i not in self.silent]
        motor = self.listening(packet_id)
        return [] if motor is None else [motor]

    def write(self, motor: MotorState, address: int, data: bytes) -> int:
        """Checked write, noting Goal Current writes (for lock-step) and ID changes."""
        if _covers(address, len(data), ADDR_GOAL_CURRENT):
            self.goal_current_written = True
        if address == ADDR_EMULATOR_RATE and len(data) == 4 and self.take_rate is not None:
            return self.take_rate(int.from_bytes(data, "little"))
        old_id = motor.id
        error = motor.write(address, data)
        if not error and motor.id != old_id:
            # Re-key in place: physics holds a reference to this dict.
            by_id = {m.id: m for m in self.motors.values()}
            self.motors.clear()
            self.motors.update(by_id)
        return error


def execute(bus: Bus, packet: Packet) -> list[bytes]:
    """Execute one instruction packet; returns the status packets to send, in order."""
    return _HANDLERS.get(packet.instruction, _on_unknown)(bus, packet)


def _covers(address: int, length: int, item_address: int) -> bool:
    """Whether the byte range [address, address + length) includes ``item_address``."""
    return address <= item_address < address + length


def _answers(motor: MotorState, instruction: int) -> bool:
    """Status Return Level: 0 answers PING only, 1 also reads, 2 everything."""
    level = motor.status_return_level
    if instruction == INST_PING:
        return True
    return level >= 2 or (level == 1 and instruction in _READ_INSTRUCTIONS)


def _status(motor: MotorState, error: int, data: bytes = b"") -> bytes:
    """Status packet from ``motor``, with the alert bit if it has a hardware error."""
    return build_status(motor.id, motor.status_error(error), data)


# Instructions addressed to one ID, or broadcast (then only PING is answered).


def _on_ping(bus: Bus, packet: Packet) -> list[bytes]:
    # Broadcast ping: every motor answers, in ID order (real motors wait ID x 3 ms each).
    return [_status(m, 0, bytes(m.table[0:2]) + bytes(m.table[6:7]))
            for m in bus.targets(packet.id)]


def _on_read(bus: Bus, packet: Packet) -> list[bytes]:
    motor = bus.listening(packet.id)
    if motor is None or not _answers(motor, INST_READ):
        return []
    if len(packet.params) != 4:
        return [_status(motor, ERR_DATA_LENGTH)]
    error, data = motor.read(u16(packet.params, 0), u16(packet.params, 2))
    return [_status(motor, error, data)]


def _on_write(bus: Bus, packet: Packet) -> list[bytes]:
    replies = []
    for motor in bus.targets(packet.id):
        # Reply as addressed: with the Status Return Level and ID the packet found (so writes
        # to either are answered; whether real firmware does so is not documented here).
        answers = packet.id != BROADCAST_ID and _answers(motor, INST_WRITE)
        motor_id = motor.id
        if len(packet.params) < 3:
            error = ERR_DATA_LENGTH
        else:
            error = bus.write(motor, u16(packet.params, 0), packet.params[2:])
        if answers:
            replies.append(build_status(motor_id, motor.status_error(error)))
    return replies


def _on_reg_write(bus: Bus, packet: Packet) -> list[bytes]:
    replies = []
    for motor in bus.targets(packet.id):
        if len(packet.params) < 3:
            error = ERR_DATA_LENGTH
        else:
            address, data = u16(packet.params, 0), packet.params[2:]
            error = motor.check_write(address, data)
            if not error:
                motor.pending_write = (address, data)
                motor.table[ADDR_REGISTERED_INSTRUCTION] = 1
        if packet.id != BROADCAST_ID and _answers(motor, INST_REG_WRITE):
            replies.append(_status(motor, error))
    return replies


def _on_action(bus: Bus, packet: Packet) -> list[bytes]:
    replies = []
    for motor in bus.targets(packet.id):
        answers = packet.id != BROADCAST_ID and _answers(motor, INST_ACTION)
        error = 0
        if motor.pending_write is not None:
            address, data = motor.pending_write
            motor.pending_write = None
            motor.table[ADDR_REGISTERED_INSTRUCTION] = 0
            error = bus.write(motor, address, data)
        if answers:
            replies.append(_status(motor, error))
    return replies


def _on_reboot(bus: Bus, packet: Packet) -> list[bytes]:
    replies = []
    for motor in bus.targets(packet.id):
        # The reply goes out before the motor restarts.
        if packet.id != BROADCAST_ID and _answers(motor, INST_REBOOT):
            replies.append(_status(motor, 0))
        motor.reboot()
    return replies


def _on_unknown(bus: Bus, packet: Packet) -> list[bytes]:
    motor = bus.listening(packet.id)
    if motor is None or not _answers(motor, packet.instruction):
        return []
    return [_status(motor, ERR_INSTRUCTION)]


# Group instructions: broadcast only; the motors named in the parameters act (and reply) in turn.


def _on_sync_read(bus: Bus, packet: Packet) -> list[bytes]:
    if packet.id != BROADCAST_ID or len(packet.params) < 5:
        return []
    address, length = u16(packet.params, 0), u16(packet.params, 2)
    replies = []
    for motor_id in packet.params[4:]:  # replies in request order
        motor = bus.listening(motor_id)
        if motor is not None and _answers(motor, INST_SYNC_READ):
            error, data = motor.read(address, length)
            replies.append(_status(motor, error, data))
    return replies


def _on_fast_sync_read(bus: Bus, packet: Packet) -> list[bytes]:
    if packet.id != BROADCAST_ID or len(packet.params) < 5:
        return []
    address, length = u16(packet.params, 0), u16(packet.params, 2)
    ids = packet.params[4:]
    if length == 0 or address + length > TABLE_SIZE:
        # Outside the table: each motor answers its error alone, as to a SYNC_READ (one packet of
        # every motor's data could not even be framed: 0xFFFF bytes each).
        return _on_sync_read(bus, packet)
    parts = []
    for motor_id in ids:
        motor = bus.listening(motor_id)
        if motor is None or not _answers(motor, INST_FAST_SYNC_READ):
            break  # the motors after a silent one wait for it: the packet stays truncated
        error, data = motor.read(address, length)
        parts.append((motor.status_error(error), motor.id, data.ljust(length, b"\0")))
    if not parts:
        return []
    return [build_fast_sync_status(parts, length, len(ids))]


def _on_bulk_read(bus: Bus, packet: Packet) -> list[bytes]:
    params = packet.params
    if packet.id != BROADCAST_ID or not params or len(params) % 5:
        return []
    replies = []
    for i in range(0, len(params), 5):
        motor = bus.listening(params[i])
        if motor is not None and _answers(motor, INST_BULK_READ):
            error, data = motor.read(u16(params, i + 1), u16(params, i + 3))
            replies.append(_status(motor, error, data))
    return replies


def _on_sync_write(bus: Bus, packet: Packet) -> list[bytes]:
    params = packet.params
    if packet.id != BROADCAST_ID or len(params) < 4:
        return []
    address, length = u16(params, 0), u16(params, 2)
    stride = 1 + length
    if length == 0 or (len(params) - 4) % stride:
        return []  # malformed: no motor can tell where its data is
    for i in range(4, len(params), stride):
        motor = bus.listening(params[i])
        if motor is not None:
            bus.write(motor, address, params[i + 1 : i + stride])
    return []


def _on_bulk_write(bus: Bus, packet: Packet) -> list[bytes]:
    params = packet.params
    if packet.id != BROADCAST_ID:
        return []
    i = 0
    while i + 5 <= len(params):
        address, length = u16(params, i + 1), u16(params, i + 3)
        data = params[i + 5 : i + 5 + length]
        if len(data) < length:
            break  # truncated entry
        motor = bus.listening(params[i])
        if motor is not None:
            bus.write(motor, address, data)
        i += 5 + length
    return []


_HANDLERS: dict[int, Callable[[Bus, Packet], list[bytes]]] = {
    INST_PING: _on_ping,
    INST_READ: _on_read,
    INST_WRITE: _on_write,
    INST_REG_WRITE: _on_reg_write,
    INST_ACTION: _on_action,
    INST_REBOOT: _on_reboot,
    INST_SYNC_READ: _on_sync_read,
    INST_FAST_SYNC_READ: _on_fast_sync_read,
    INST_SYNC_WRITE: _on_sync_write,
    INST_BULK_READ: _on_bulk_read,
    INST_BULK_WRITE: _on_bulk_write,
}
