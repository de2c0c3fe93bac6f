"""One Protocol 2.0 port's transfers: each SDK call, its retries, and its one-line ``HardwareFault``.

``Transport`` owns the SDK's PortHandler and PacketHandler; the bus and its start-up decide what to
send and run every transfer through it. The SDK is used only here and in ``bus``. One thread uses it.
"""

import os
import termios
import time

import dynamixel_sdk as dxl

from drake_leap.hardware.config import HardwareConfig
from drake_leap.hardware.units import ADDRESS_NAMES, hardware_error_text

_PACKET_ERRORS = {
    1: "result fail",
    2: "instruction error",
    3: "CRC error",
    4: "data range error",
    5: "data length error",
    6: "data limit error",
    7: "access error",
}
_RESULTS = {
    dxl.COMM_PORT_BUSY: "port busy",
    dxl.COMM_TX_FAIL: "transmit failed",
    dxl.COMM_TX_ERROR: "bad instruction packet",
    dxl.COMM_RX_FAIL: "no reply",
    dxl.COMM_RX_TIMEOUT: "no reply",
    dxl.COMM_RX_CORRUPT: "corrupt reply",
}
_TX_RESULTS = (dxl.COMM_PORT_BUSY, dxl.COMM_TX_FAIL, dxl.COMM_TX_ERROR)
# A failed transfer's late replies are waited out for this long of silence before a retry: Protocol 2.0
# replies carry no sequence number, so a retry would take a late reply of the failed transfer (of the
# same motor, perhaps to another instruction) for its own.
QUIET_S = 0.005


class HardwareFault(RuntimeError):
    """A fault of the motors or the port. ``str(e)`` is one line naming the motor or port and the fault,
    e.g. "motor 2: no reply (persistent)", "motor 3: hardware error: overload", "port /dev/pts/5: gone"."""


def os_error_reason(e: BaseException) -> str:
    """One-line cause of an OS / serial / termios error."""
    if isinstance(e, termios.error) and len(e.args) >= 2:
        return str(e.args[1])
    if isinstance(e, OSError) and e.errno:
        return os.strerror(e.errno)
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def open_error_reason(e: OSError) -> str:
    """Why ``openPort`` failed: the OS's reason, or (no errno) the path is not a serial port."""
    if e.errno:
        return os.strerror(e.errno)
    return f"not a serial port: {os_error_reason(e)}"


def _check_write_reply(motor_id, value, name, error) -> None:
    """Refuses a write whose reply carries an error (the alert bit, 0x80, is a hardware error, checked separately)."""
    error &= 0x7F
    if error:
        raise HardwareFault(f"motor {motor_id}: writing {value} to {name} refused: {_PACKET_ERRORS.get(error, f'error {error}')}")


def bulk_read_group(transport: "Transport", reads) -> dxl.GroupBulkRead:
    """A bulk read of ``reads`` = {id: (address, length)}: each motor its own item, one transfer."""
    group = dxl.GroupBulkRead(transport.port, transport.packet)
    for i, (address, length) in reads.items():
        group.addParam(i, address, length)
    return group


def sync_read_group(transport: "Transport", address, length, ids) -> dxl.GroupSyncRead:
    """A sync read of ``length`` bytes at ``address`` of ``ids`` (no I/O until it is sent)."""
    group = dxl.GroupSyncRead(transport.port, transport.packet, address, length)
    for i in ids:
        group.addParam(i)
    return group


class Transport:
    """The SDK port of ``config.port`` and every transfer over it.

    A transfer that fails (no reply, corrupt reply, transmit failure) is retried up to
    ``config.retries`` more times within the call; if it still fails, or the port disappears, a
    ``HardwareFault`` is raised. Data is returned only from a fully successful transfer.
    """

    def __init__(self, config: HardwareConfig):
        """No I/O: the port is opened by the bus."""
        self.config = config
        self.port = dxl.PortHandler(config.port)
        self.packet = dxl.PacketHandler(2.0)

    def call(self, fn, *args):
        """Runs one SDK transfer.

        The SDK's ``is_using`` flag is left True if an exception escapes a transfer (every later
        call would then return PORT_BUSY); one thread owns the port, so it is cleared afterwards.

        Raises:
            HardwareFault: the port is gone (an OS, serial or termios error).
        """
        try:
            return fn(*args)
        except (OSError, termios.error) as e:  # serial.SerialException is an OSError
            raise HardwareFault(f"port {self.config.port}: gone ({os_error_reason(e)})") from None
        finally:
            self.port.is_using = False

    def drain(self, quiet_s=QUIET_S, limit_s=0.5) -> None:
        """Discards every byte that arrives until the line has been silent for ``quiet_s`` (at most
        ``limit_s`` in all): what is left of a failed transfer's replies, or a late one."""
        self.call(self.port.clearPort)
        start = last = time.monotonic()
        while (now := time.monotonic()) - last < quiet_s and now - start < limit_s:
            time.sleep(0.001)
            waiting = self.call(self.port.getBytesAvailable)
            if waiting:
                self.call(self.port.readPort, waiting)
                last = time.monotonic()

    def result_text(self, result) -> str:
        """A short name of an SDK result code, e.g. "no reply"."""
        return _RESULTS.get(result) or self.packet.getTxRxResult(result) or f"result {result}"

    def ping(self, motor_id: int, attempts: int):
        """Model number of ``motor_id``, or None if it does not answer within ``attempts`` tries."""
        for _ in range(attempts):
            model, result, _ = self.call(self.packet.ping, self.port, motor_id)
            if result == dxl.COMM_SUCCESS:
                return model
        return None

    def sync_read(self, group, ids, length) -> dict:
        """One sync read with retries: {id: data bytes}, all from the same successful transfer.

        ``length``: the bytes each motor's reply carries, or {id: bytes} (a bulk read's group).

        Raises:
            HardwareFault: naming the motor whose reply was missing, corrupt or without data.
        """
        problem = ""
        lengths = length if isinstance(length, dict) else dict.fromkeys(ids, length)
        for _ in range(1 + self.config.retries):
            result = self.call(group.txRxPacket)
            # On a failed reply the SDK stores [] for that motor and stops there; the motors before
            # it hold fresh data, so the first ID without its bytes is the one that failed.
            short = [i for i in ids if len(self._data_of(group, i)) != lengths[i]]
            if result == dxl.COMM_SUCCESS and not short:
                return {i: bytes(self._data_of(group, i)) for i in ids}
            if result in _TX_RESULTS:
                problem = f"port {self.config.port}: {self.result_text(result)}"
            else:
                text = self.result_text(result) if result != dxl.COMM_SUCCESS else "reply without data"
                problem = f"motor {short[0] if short else ids[0]}: {text}"
            self.drain()
        raise HardwareFault(f"{problem} (persistent)")

    @staticmethod
    def _data_of(group, motor_id):
        """A read group's data of one motor (a bulk read's rows are [data, address, length])."""
        data = group.data_dict[motor_id]
        return data[0] if isinstance(group, dxl.GroupBulkRead) else data

    def sync_read_once(self, address, length, ids) -> dict:
        """A sync read of any item (start-up only), with retries."""
        return self.sync_read(sync_read_group(self, address, length, ids), list(ids), length)

    def sync_write(self, group, what: str) -> None:
        """Sends a sync write (no reply), with retries.

        Raises:
            HardwareFault: "port P: WHAT: ... (persistent)".
        """
        result = dxl.COMM_TX_FAIL
        for _ in range(1 + self.config.retries):
            result = self.call(group.txPacket)
            if result == dxl.COMM_SUCCESS:
                return
        raise HardwareFault(f"port {self.config.port}: {what}: {self.result_text(result)} (persistent)")

    def check_health(self, error_read, ids, hint="") -> None:
        """Raises HardwareFault if any motor has a Hardware Error Status bit (or does not answer).

        Args:
            error_read: a ``sync_read_group`` of Hardware Error Status (70, 1 byte) of ``ids``.
            hint: appended to each motor's fault text.
        """
        errors = self.sync_read(error_read, ids, 1)
        if any(e[0] for e in errors.values()):
            # A hardware error latches until reboot, so a real one reads again; a byte of a stray late
            # reply does not, and no motor is blamed for it.
            self.drain()
            errors = self.sync_read(error_read, ids, 1)
        faults = [f"motor {i}: hardware error: {hardware_error_text(e[0])}{hint}"
                  for i, e in errors.items() if e[0]]
        if faults:
            raise HardwareFault("; ".join(faults))

    def write(self, motor_id, address, size, value) -> None:
        """A confirmed write (start-up), with retries; refuses a reply carrying an error."""
        fn = {1: self.packet.write1ByteTxRx, 2: self.packet.write2ByteTxRx, 4: self.packet.write4ByteTxRx}[size]
        raw = value & ((1 << 8 * size) - 1)
        name = f"{ADDRESS_NAMES.get(address, 'address')} ({address})"
        result = dxl.COMM_TX_FAIL
        for _ in range(1 + self.config.retries):
            result, error = self.call(fn, self.port, motor_id, address, raw)
            if result == dxl.COMM_SUCCESS:
                _check_write_reply(motor_id, value, name, error)
                return
            self.drain()
        raise HardwareFault(f"motor {motor_id}: writing {name}: {self.result_text(result)} (persistent)")

    def slow_write(self, motor_id, address, size, value, limit_s) -> None:
        """A confirmed write whose reply may take up to ``limit_s`` (the emulator rebuilding its
        physics for a new rate): sent once and its reply waited for, since a retry would leave a
        second, late reply on the line to answer a later read.

        Raises:
            HardwareFault: no reply within ``limit_s``, the reply carries an error, or the port is gone.
        """
        fn = {1: self.packet.write1ByteTxOnly, 2: self.packet.write2ByteTxOnly, 4: self.packet.write4ByteTxOnly}[size]
        name = f"{ADDRESS_NAMES.get(address, 'address')} ({address})"
        result = self.call(fn, self.port, motor_id, address, value & ((1 << 8 * size) - 1))
        if result == dxl.COMM_SUCCESS:
            self.call(self.port.setPacketTimeoutMillis, 1e3 * limit_s)
            _, result, error = self.call(self.packet.readRx, self.port, motor_id, 0)
        if result != dxl.COMM_SUCCESS:
            raise HardwareFault(f"motor {motor_id}: writing {name}: {self.result_text(result)} within {limit_s:g} s")
        _check_write_reply(motor_id, value, name, error)

    def best_effort_write(self, ids, address, value) -> list:
        """A confirmed 1-byte write to each of ``ids`` (with retries) that never raises (shutdown).

        Returns:
            The IDs that acknowledged it (none after the port is found gone).
        """
        done = []
        for i in ids:
            for _ in range(1 + self.config.retries):
                try:
                    result, _ = self.call(self.packet.write1ByteTxRx, self.port, i, address, value)
                except HardwareFault:
                    return done  # the port is gone: nothing else will answer
                except Exception:  # noqa: BLE001 - best effort
                    break
                if result == dxl.COMM_SUCCESS:
                    done.append(i)
                    break
        return done
