"""codec: our packers are byte-identical to pymavlink; datagrams are decoded on their own."""

from __future__ import annotations

import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink.codec import Decoder, Packer, bytewise_decode, frame
from fc.mavlink.streams import P_PARAM_VALUE_INT32, P

SYSID, COMPID = 1, 1


def sample_fields(cls) -> list:
    """Distinct non-zero values for every field of a message class (arrays, strings)."""
    out = []
    for k, (name, ftype) in enumerate(zip(cls.fieldnames, cls.fieldtypes, strict=True)):
        wire = cls.orders[k]
        n = cls.array_lengths[wire]
        if ftype == "char":
            out.append(f"{name[:8]}{k}".encode())
            continue
        if ftype == "float":
            value = 1.5 + k
        elif ftype.startswith("int"):
            value = -(k + 1)
        else:
            value = k + 1
        out.append([value] * n if n else value)
    return out


@pytest.mark.parametrize("name", sorted(P))
def test_packer_bytes_equal_pymavlink(name):
    """Every message we send encodes exactly as pymavlink would (header, payload, CRC)."""
    packer = P[name]
    fields = sample_fields(packer.cls)
    mav = mavlink.MAVLink(None, SYSID, COMPID)
    mav.seq = 77
    expected = packer.cls(*fields).pack(mav)
    ours = frame(packer.msg_id, packer.crc_extra, packer.payload(*fields), 77, SYSID, COMPID)
    assert ours == expected


def test_trailing_zero_truncation_and_missing_extensions():
    packer = P["COMMAND_ACK"]  # extensions progress, result_param2, target ids
    payload = packer.payload(400, 0)
    assert payload == struct.pack("<HB", 400, 0).rstrip(b"\x00")
    mav = mavlink.MAVLink(None, SYSID, COMPID)
    assert frame(packer.msg_id, packer.crc_extra, payload, 0, SYSID, COMPID) == \
        mavlink.MAVLink_command_ack_message(400, 0).pack(mav)


def test_int32_param_value_is_bytewise():
    """INT32 parameters: the int's bytes in the float field, not a float conversion."""
    for value in (0, 1, 250, -1, 2**31 - 1, -(2**31)):
        payload = P_PARAM_VALUE_INT32.payload(b"MAV_SYS_ID", value, 6, 40, 0)
        assert struct.unpack("<i", payload[:4].ljust(4, b"\0"))[0] == value
    assert bytewise_decode(struct.pack("<i", -5), mavlink.MAV_PARAM_TYPE_INT32) == -5
    assert bytewise_decode(struct.pack("<f", 2.5), mavlink.MAV_PARAM_TYPE_REAL32) == 2.5
    assert bytewise_decode(bytes([200, 1, 2, 3]), mavlink.MAV_PARAM_TYPE_UINT8) == 200
    assert bytewise_decode(bytes([200, 0, 0, 0]), mavlink.MAV_PARAM_TYPE_INT8) == -56
    assert bytewise_decode(b"\0\0\0\0", mavlink.MAV_PARAM_TYPE_INT64) is None


def _frames(*msgs, v1: bool = False) -> list[bytes]:
    mav = mavlink.MAVLink(None, 255, 190)
    return [m.pack(mav, force_mavlink1=v1) for m in msgs]


def _ping(seq: int):
    return mavlink.MAVLink_ping_message(123, seq, 0, 0)


def test_two_frames_and_garbage_in_one_datagram():
    a, b = _frames(_ping(1), _ping(2))
    dec = Decoder()
    msgs = [m for m, _ in dec.split_datagram(b"\x00\x13junk" + a + b"\xfd\x02" + b)]
    assert [m.seq for m in msgs] == [1, 2]
    assert dec.bad_frames >= 1


def test_truncated_frame_does_not_swallow_the_next_datagram():
    a, b = _frames(_ping(1), _ping(2))
    dec = Decoder()
    assert list(dec.split_datagram(a[:-3])) == []  # truncated: dropped
    assert [m.seq for m, _ in dec.split_datagram(b)] == [2]  # next datagram intact


def test_bad_crc_skipped_next_frame_found():
    a, b = _frames(_ping(1), _ping(2))
    broken = bytearray(a)
    broken[-1] ^= 0xFF
    dec = Decoder()
    assert [m.seq for m, _ in dec.split_datagram(bytes(broken) + b)] == [2]
    assert dec.bad_frames == 1


def test_mavlink1_frames_decoded_and_unknown_ids_dropped():
    (v1,) = _frames(_ping(5), v1=True)
    dec = Decoder()
    assert [m.seq for m, _ in dec.split_datagram(v1)] == [5]
    # message id 0xABCDE is not in the dialect: dropped, counted
    unknown = bytearray(frame(0xABCDE, 0, b"\x01\x02", 0, 9, 9))
    assert list(dec.split_datagram(bytes(unknown))) == []
    assert dec.unknown == 1


def test_signed_frame_accepted_unsigned_flags_rejected():
    signer = mavlink.MAVLink(None, 255, 190)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signed = _ping(3).pack(signer)
    assert signed[2] & 0x01  # incompat flag SIGNED: 13 signature bytes after the CRC
    dec = Decoder()
    assert [m.seq for m, _ in dec.split_datagram(signed)] == [3]  # not verified (yet)
    (a,) = _frames(_ping(3))
    weird = bytearray(a)
    weird[2] = 0x02  # unknown incompatibility flag: must be dropped
    assert list(dec.split_datagram(bytes(weird))) == []


def test_raw_payload_is_zero_extended():
    (a,) = _frames(mavlink.MAVLink_param_set_message(1, 1, b"X", 0.0, 9))
    ((msg, raw),) = list(Decoder().split_datagram(a))
    assert len(raw) == mavlink.MAVLink_param_set_message.unpacker.size
    assert raw[:4] == b"\0\0\0\0"


def test_datagram_of_magic_bytes_is_cheap():
    """A flood datagram full of 0xFD costs a bounded number of decode attempts (not one
    per byte): the decoder gives up on a datagram after MAX_FAILURES_PER_DATAGRAM."""
    dec = Decoder()
    assert list(dec.split_datagram(b"\xfd" * 4000)) == []
    assert 0 < dec.bad_frames + dec.unknown <= Decoder.MAX_FAILURES_PER_DATAGRAM + 1


def test_encode_matches_pymavlink_byte_for_byte():
    """A stream message framed by the packer is pymavlink's encode + pack, byte for byte
    (what it costs against pymavlink is a benchmark figure: bench_micro.py tx_*)."""
    att = P["ATTITUDE"]
    mav = mavlink.MAVLink(None, 1, 1)
    for i in range(300):
        ours = frame(att.msg_id, att.crc_extra, att.payload(i, 0.1, -0.2, 0.3, 0.4, 0.5, -0.6),
                     i & 255, 1, 1)
        mav.seq = i & 255
        theirs = mav.attitude_encode(i, 0.1, -0.2, 0.3, 0.4, 0.5, -0.6).pack(mav)
        assert bytes(ours) == bytes(theirs), i


def test_packer_rejects_a_format_of_another_size():
    with pytest.raises(ValueError):
        Packer(mavlink.MAVLink_param_value_message, fmt="<qHH16sB")
