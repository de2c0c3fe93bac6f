"""Protocol 2.0 packets: the pure arithmetic (CRC, stuffing, framing) against the SDK's own, and
framing end to end over the emulator's pty."""

import random

import dynamixel_sdk as dxl
import pytest

from drake_leap.emulator.control_table import (
    ADDR_GOAL_POSITION, ADDR_OPERATING_MODE, ADDR_PRESENT_CURRENT, ADDR_PRESENT_POSITION,
)
from drake_leap.emulator.protocol import (
    INST_PING, build_fast_sync_status, build_packet, build_status, crc16, split_packet, stuff, unstuff,
)
from emulator_bus import OK, assert_quiet, bus, wait_for_bytes  # noqa: F401 (bus: a fixture)

pytestmark = pytest.mark.usefixtures("patient_sdk")


# --- Pure packet arithmetic ---------------------------------------------------------------------


def test_crc_of_the_e_manual_ping_packet():
    packet = bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E")
    assert crc16(packet[:-2]) == 0x4E19
    assert build_packet(1, INST_PING) == packet
    assert crc16(packet[4:-2], crc16(packet[:4])) == 0x4E19  # running CRC


def test_crc_agrees_with_the_sdk():
    rng = random.Random(1)
    ph = dxl.PacketHandler(2.0)
    for _ in range(50):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
        assert crc16(data) == ph.updateCRC(0, list(data), len(data))


def test_stuffing_round_trips_and_agrees_with_the_sdk():
    rng = random.Random(2)
    ph = dxl.PacketHandler(2.0)
    assert stuff(b"\x03\xff\xff\xfd\x01") == b"\x03\xff\xff\xfd\xfd\x01"
    assert stuff(b"\xff\xff\xfd\xfd") == b"\xff\xff\xfd\xfd\xfd"
    for _ in range(300):
        # Bodies rich in FF and FD so that header patterns, repeats and overlaps all occur.
        body = bytes([0x03, *(rng.choice([0xFF, 0xFD, 0x00]) for _ in range(rng.randrange(12)))])
        assert unstuff(stuff(body)) == body
        length = len(body) + 2
        sdk_packet = [0xFF, 0xFF, 0xFD, 0x00, 1, length & 0xFF, length >> 8, *body, 0, 0]
        assert bytes(ph.addStuffing(sdk_packet)[7:-2]) == stuff(body)


def test_split_packet_resyncs_and_drops_bad_crc():
    good = build_packet(1, INST_PING)
    bad = bytearray(build_packet(2, INST_PING))
    bad[-1] ^= 0x01
    buf = bytearray(b"\x00\xff\x12" + bytes(bad) + b"\xff\xff" + good + good[:5])
    packets = []
    while True:
        packet, n = split_packet(buf)
        del buf[:n]
        if packet:
            packets.append(packet)
        elif n == 0:
            break
    assert [(p.id, p.instruction, p.params) for p in packets] == [(1, INST_PING, b"")]
    assert bytes(buf) == good[:5]  # an incomplete packet waits for the rest


def test_status_packet_stuffing_and_fast_sync_running_crc():
    status = build_status(1, 0, b"\xff\xff\xfd\xff")
    assert b"\xff\xff\xfd\xfd\xff" in status and status[5] == 4 + 5  # LEN counts the stuffed body
    parts = [(0, 1, b"\x01\x02"), (0x80, 2, b"\x03\x04"), (0, 3, b"\x05\x06")]
    packet = build_fast_sync_status(parts, 2)
    assert packet[4] == 0xFE and packet[7] == 0x55
    assert packet[5] | packet[6] << 8 == len(packet) - 7
    for k in range(3):
        end = 8 + (k + 1) * 6  # after ERR ID d d CRC CRC of motor k
        assert packet[end - 2] | packet[end - 1] << 8 == crc16(packet[: end - 2])
    truncated = build_fast_sync_status(parts[:1], 2, n_expected=3)
    assert truncated == packet[:14]


# --- Over the pty, with the real SDK -------------------------------------------------------------


def test_byte_stuffing_in_request_and_reply(bus):
    # 0xFFFDFFFF = -131073 counts: little-endian bytes FF FF FD FF, a header pattern. It is a valid
    # goal in extended position mode (+-1,048,575), so the write must succeed end to end.
    value = 0xFFFDFFFF
    request_body = bytes([0x03, ADDR_GOAL_POSITION, 0]) + value.to_bytes(4, "little")
    assert stuff(request_body).count(b"\xfd\xfd") == 1
    assert bus.write(2, ADDR_OPERATING_MODE, 1, 4) == (OK, 0)
    assert bus.write(2, ADDR_GOAL_POSITION, 4, value) == (OK, 0)  # the SDK stuffs the request
    assert bus.emu.motors[2].goal_position == -131073
    assert bus.read(2, ADDR_GOAL_POSITION, 4) == (value, OK, 0)  # and unstuffs our reply
    bus.emu.motors[3].set(ADDR_PRESENT_POSITION, 4, value)
    group = dxl.GroupSyncRead(bus.port, bus.ph, ADDR_PRESENT_CURRENT, 10)
    group.addParam(3)
    group.addParam(2)
    assert group.txRxPacket() == OK
    assert group.getData(3, ADDR_PRESENT_POSITION, 4) == value
    assert group.fastSyncRead() == OK  # not stuffed (the SDK does not unstuff this one)
    assert group.getData(3, ADDR_PRESENT_POSITION, 4) == value


def test_corrupted_request_gets_no_reply(bus):
    good = build_packet(1, INST_PING)
    bad = bytearray(good)
    bad[-2] ^= 0x55
    bus.port.clearPort()
    bus.port.writePort(bytes(bad))
    assert_quiet(bus.port)
    # The same packet with its CRC intact, after garbage, is answered.
    bus.port.writePort(b"\x00\xff\xfd" + good)
    firmware = bus.emu.motors[1].table[6]
    assert wait_for_bytes(bus.port, 14) == build_status(1, 0, bytes([0xB0, 0x04, firmware]))
