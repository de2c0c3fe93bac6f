"""Dynamixel Protocol 2.0 on the wire: constants, CRC, byte stuffing, and packet framing and splitting.

Pure byte arithmetic with no motor state, so the SDK-compatibility tests can check it in isolation.
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 252
MAX_PACKET_LENGTH = 1024  # the SDK's own buffer size; longer LEN fields are garbage

# Instruction bytes (0x55 marks a status packet).
INST_PING = 0x01
INST_READ = 0x02
INST_WRITE = 0x03
INST_REG_WRITE = 0x04
INST_ACTION = 0x05
INST_REBOOT = 0x08
INST_STATUS = 0x55
INST_SYNC_READ = 0x82
INST_SYNC_WRITE = 0x83
INST_FAST_SYNC_READ = 0x8A
INST_BULK_READ = 0x92
INST_BULK_WRITE = 0x93

# Error numbers in the low 7 bits of a status packet's ERR byte.
ERR_RESULT_FAIL = 1
ERR_INSTRUCTION = 2
ERR_CRC = 3
ERR_DATA_RANGE = 4
ERR_DATA_LENGTH = 5
ERR_DATA_LIMIT = 6
ERR_ACCESS = 7
ERRBIT_ALERT = 0x80  # set in ERR while the motor has a hardware error


def _make_crc_table() -> tuple[int, ...]:
    """CRC-16/BUYPASS (poly 0x8005, MSB first) of every byte value, by the bitwise definition."""
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = (crc << 1) ^ 0x8005 if crc & 0x8000 else crc << 1
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """Protocol 2.0 CRC: polynomial 0x8005, init 0, not reflected, no final xor.

    Args:
        data: bytes from the first header byte to the last parameter (as sent, i.e. stuffed).
        crc: running CRC to continue from (0 to start).

    Returns:
        The 16-bit CRC (sent low byte first).
    """
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]
    return crc


def stuff(body: bytes | bytearray) -> bytes:
    """Byte-stuff an instruction/status body: every ``FF FF FD`` becomes ``FF FF FD FD``.

    Args:
        body: instruction (or 0x55) byte followed by the parameters.

    Returns:
        The stuffed body, so no header can appear inside a packet.
    """
    out = bytearray()
    for i, byte in enumerate(body):
        out.append(byte)
        if byte == 0xFD and i >= 2 and body[i - 1] == 0xFF and body[i - 2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes | bytearray) -> bytes:
    """Undo ``stuff``: drop the extra ``FD`` of every ``FF FF FD FD``.

    Args:
        body: stuffed instruction/status body (between LEN and CRC).

    Returns:
        The original body.
    """
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        # Look back in the stuffed input, as the stuffing rule was applied to the input bytes.
        if i >= 2 and body[i - 2 : i + 2] == b"\xff\xff\xfd\xfd":
            i += 2
        else:
            i += 1
    return bytes(out)


def build_packet(packet_id: int, instruction: int, params: bytes | bytearray = b"") -> bytes:
    """Frame a Protocol 2.0 packet: header, ID, LEN, stuffed body, CRC.

    Args:
        packet_id: destination (instruction) or source (status) ID.
        instruction: instruction byte, or 0x55 for a status packet.
        params: unstuffed parameters (for a status packet: ERR followed by the data).

    Returns:
        The packet as sent on the wire.
    """
    body = stuff(bytes([instruction]) + bytes(params))
    length = len(body) + 2  # LEN counts the CRC as well
    frame = HEADER + bytes([packet_id, length & 0xFF, length >> 8]) + body
    crc = crc16(frame)
    return frame + bytes([crc & 0xFF, crc >> 8])


def build_status(motor_id: int, error: int, data: bytes | bytearray = b"") -> bytes:
    """Frame a status packet: ``FF FF FD 00 ID LEN 55 ERR data CRC``.

    Args:
        motor_id: replying motor.
        error: ERR byte (alert bit 0x80 included by the caller).
        data: returned data (unstuffed).

    Returns:
        The packet as sent on the wire.
    """
    return build_packet(motor_id, INST_STATUS, bytes([error]) + bytes(data))


def build_fast_sync_status(
    parts: list[tuple[int, int, bytes]], data_length: int, n_expected: int | None = None
) -> bytes:
    """Frame a FAST_SYNC_READ reply: one packet from ID 0xFE carrying every motor's data.

    Layout: ``FF FF FD 00 FE LEN 55`` then per motor ``ERR ID data[data_length] CRC_L CRC_H``, each
    CRC being the running CRC of the packet up to it (so the last one is the packet CRC). The body
    is not stuffed (each motor appends its part on the wire; the SDK does not unstuff it).

    Args:
        parts: (ERR, ID, data) per motor in request order; data is ``data_length`` bytes.
        data_length: bytes of data per motor.
        n_expected: motors the request named; LEN is written for all of them, so a chain missing a
            motor sends a truncated packet (as a real chain does when a motor stays silent).

    Returns:
        The bytes sent on the wire.
    """
    n = len(parts) if n_expected is None else n_expected
    length = 1 + n * (data_length + 4)
    out = bytearray(HEADER + bytes([BROADCAST_ID, length & 0xFF, length >> 8, INST_STATUS]))
    for error, motor_id, data in parts:
        out += bytes([error, motor_id]) + bytes(data)
        crc = crc16(out)
        out += bytes([crc & 0xFF, crc >> 8])
    return bytes(out)


@dataclass(frozen=True)
class Packet:
    """A received instruction packet.

    Attributes:
        id: destination ID (0xFE broadcast).
        instruction: instruction byte.
        params: unstuffed parameters.
    """

    id: int
    instruction: int
    params: bytes


def split_packet(buf: bytes | bytearray) -> tuple[Packet | None, int]:
    """Take the first valid packet off the front of a byte stream.

    Args:
        buf: bytes received so far.

    Returns:
        (packet, n): drop ``n`` bytes from the front of ``buf``. ``packet`` is None if those bytes
        were garbage or a packet with a bad CRC (dropped silently, as a real motor does); ``(None,
        0)`` means more bytes are needed.
    """
    start = buf.find(HEADER)
    if start < 0:
        # Keep a trailing partial header (FF, FF FF, FF FF FD): the rest may still come.
        keep = next((k for k in (3, 2, 1) if bytes(buf[-k:]) == HEADER[:k]), 0)
        return None, len(buf) - keep
    if start > 0:
        return None, start
    if len(buf) < 7:
        return None, 0
    length = buf[5] | buf[6] << 8
    if length < 3 or length > MAX_PACKET_LENGTH:
        return None, 1  # impossible LEN: not a real header, resync after its first byte
    total = 7 + length
    if len(buf) < total:
        return None, 0
    if crc16(buf[: total - 2]) != buf[total - 2] | buf[total - 1] << 8:
        # Drop only the header's first byte: stuffing guarantees no header inside a body, so the
        # next header found is the next packet even if LEN itself was corrupted.
        return None, 1
    body = unstuff(buf[7 : total - 2])
    return Packet(buf[4], body[0], body[1:]), total


def u16(data: bytes, offset: int) -> int:
    """Little-endian unsigned 16-bit value at ``offset`` (addresses and lengths in parameters)."""
    return data[offset] | data[offset + 1] << 8
