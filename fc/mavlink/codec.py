"""MAVLink encoding and decoding, cheap and stateless per datagram.

Encoding: pymavlink builds a message object, a header object and a bytearray per message
(~4 µs here, ~20 µs on slower boards). A :class:`Packer` instead keeps, per message type,
the precompiled ``struct.Struct`` of pymavlink's generated class and its field order, so
encoding is one ``struct.pack`` of the payload (:meth:`Packer.payload`) plus one header
pack and one CRC per destination (:func:`frame`) — about 1 µs in all. The payload is the
same for every destination; only the header's sequence number differs, so a stream sent to
three ground stations is packed once and framed three times.

Decoding: :func:`split_datagram` walks ONE datagram, finds each frame by its magic byte and
length, and hands each candidate frame to pymavlink's ``MAVLink.decode`` (CRC check, field
unpacking). No parser state survives the datagram, so a truncated or corrupt frame can
never swallow the first bytes of the next datagram's frame (pymavlink's streaming parser,
fed datagram after datagram, can). Frames that fail (bad CRC, bad length, unknown
incompatibility flags) are skipped and the scan resumes one byte after their magic, so a
good frame behind garbage in the same datagram is still found.

Candidate frames are checked cheaply first (length, incompatibility flags, the CRC with
the message's CRC_EXTRA, by the C CRC of ``fastcrc``) and only a frame that passes is
handed to pymavlink: a datagram of junk costs a few microseconds, not a pymavlink
exception per magic byte.

Signing (fc/mavlink/signing.py): with a :class:`~fc.mavlink.signing.Signing` the decoder
verifies each signed frame (signature, then replay) and drops unsigned ones except the few
ids in ``UNSIGNED_ALLOWED``; :func:`frame` signs what we send. Without one, signed frames
that arrive are accepted without checking their signature (MAVLink's rule for a system
without a key) and nothing we send is signed.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Iterator

from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink import signing as sig

try:  # pymavlink's own fast CRC (a C extension); pure-Python fallback below
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover - fastcrc ships with pymavlink here
    _mcrf4xx = None

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
HEADER_LEN_V1 = 6
HEADER_LEN_V2 = 10
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01

#: largest frame on the wire: MAVLink 2 header + 255 payload + CRC + signature
MAX_FRAME_LEN = HEADER_LEN_V2 + 255 + 2 + SIGNATURE_LEN

_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_BYTE = tuple(bytes((i,)) for i in range(256))


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX (X.25) as MAVLink uses it."""
    if _mcrf4xx is not None:
        return _mcrf4xx(data, crc)
    for byte in data:  # pragma: no cover
        tmp = byte ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


#: the CRC function frame() calls: the C one itself when there is one (a call less per frame)
_crc16 = _mcrf4xx or crc16


class Packer:
    """Payload encoder for one message type (a pymavlink ``MAVLink_*_message`` class).

    :meth:`payload` takes the fields positionally in pymavlink's constructor order (the
    order of ``<msg>_encode``), arrays as sequences, ``char[]`` fields as ``bytes``, and
    returns the MAVLink 2 payload with trailing zero bytes stripped. Missing trailing
    fields (MAVLink 2 extensions) are zero.

    Parameters
    ----------
    cls : type
        The pymavlink message class, e.g. ``mavlink.MAVLink_attitude_message``.
    fmt : str, optional
        A replacement wire format of the same size, e.g. ``"<iHH16sB"`` to put an int32
        bit pattern in PARAM_VALUE's float field (bytewise parameter encoding) without a
        float round trip that could alter NaN-pattern integers.
    """

    __slots__ = ("cls", "msg_id", "crc_extra", "name", "_struct", "_n_fields", "_getter",
                 "_arrays", "_defaults", "in_order")

    def __init__(self, cls: type, fmt: str | None = None):
        self.cls = cls
        self.msg_id: int = cls.id
        self.crc_extra: int = cls.crc_extra
        self.name: str = cls.msgname
        self._struct = struct.Struct(fmt) if fmt else cls.unpacker
        if self._struct.size != cls.unpacker.size:
            raise ValueError(f"{self.name}: format {fmt!r} changes the payload size")
        n = len(cls.fieldnames)
        self._n_fields = n
        # cls.orders[i] is the wire position of constructor field i; invert it.
        wire_to_field = [0] * n
        for field_index, wire_index in enumerate(cls.orders):
            wire_to_field[wire_index] = field_index
        lengths = list(cls.lengths)  # per wire position; >1 for numeric arrays
        self._arrays = [(wire_to_field[w], lengths[w]) for w in range(n)] \
            if any(n_elem > 1 for n_elem in lengths) else None
        if self._arrays is None and wire_to_field != list(range(n)):
            self._getter = operator.itemgetter(*wire_to_field) if n > 1 else None
        else:
            self._getter = None
        defaults = []
        for field_index, fieldtype in enumerate(cls.fieldtypes):
            wire = cls.orders[field_index]
            if cls.array_lengths[wire] and fieldtype == "char":
                defaults.append(b"")
            elif lengths[wire] > 1:
                defaults.append((0,) * lengths[wire])
            else:
                defaults.append(0)
        self._defaults = tuple(defaults)
        #: the wire order is the constructor's (MAVLink sorts fields by size: a message of
        #: 4-byte fields keeps its order), so :meth:`wire` packs the fields as given
        self.in_order = wire_to_field == list(range(n))

    def wire(self):
        """The payload Struct's ``pack``: every value in wire order, each array's elements
        one by one, untrimmed (:meth:`payload` strips its trailing zeros). For a hot
        builder of a message whose :attr:`in_order` holds: the pack :meth:`payload`
        makes, without its argument handling."""
        return self._struct.pack

    def payload(self, *fields) -> bytes:
        """The payload bytes (trailing zeros stripped, at least one byte)."""
        if len(fields) < self._n_fields:
            fields = fields + self._defaults[len(fields):]
        if self._arrays is not None:
            flat = []
            for field_index, n_elem in self._arrays:
                if n_elem > 1:
                    flat.extend(fields[field_index])
                else:
                    flat.append(fields[field_index])
            data = self._struct.pack(*flat)
        elif self._getter is not None:
            data = self._struct.pack(*self._getter(fields))
        else:
            data = self._struct.pack(*fields)
        # MAVLink 2 truncates trailing zero bytes (the receiver zero-fills them back)
        return data.rstrip(b"\x00") or data[:1]


def frame(msg_id: int, crc_extra: int, payload: bytes, seq: int, sysid: int,
          compid: int, signing: sig.Signing | None = None, link_id: int = 0) -> bytes:
    """A complete MAVLink 2 frame around ``payload``; signed when ``signing`` is given."""
    flags = IFLAG_SIGNED if signing is not None else 0
    body = _HEADER_V2.pack(MAGIC_V2, len(payload), flags, 0, seq, sysid, compid,
                           msg_id & 0xFFFF, msg_id >> 16) + payload
    # the CRC covers the frame after the magic byte, then the message's CRC_EXTRA byte
    crc = _crc16(body[1:] + _BYTE[crc_extra])
    data = body + crc.to_bytes(2, "little")
    if signing is not None:
        data += signing.signature_block(data, link_id)
    return data


class Decoder:
    """Decodes datagrams into pymavlink messages (v1 and v2), one datagram at a time.

    Attributes
    ----------
    bad_frames : int
        Candidate frames dropped: bad CRC, bad length, unknown incompatibility flags,
        truncated at the end of the datagram.
    unknown : int
        Frames with a message id the common dialect does not have (CRC unverifiable).
    unsigned, bad_signature, replay : int
        With signing: valid frames dropped because they were unsigned (and not allowed
        unsigned), wrongly signed, or replayed (an old timestamp).
    """

    #: give up on a datagram after this many failed candidate frames (a datagram full of
    #: magic bytes would otherwise cost one decode attempt per byte)
    MAX_FAILURES_PER_DATAGRAM = 32

    def __init__(self, signing: sig.Signing | None = None) -> None:
        self._mav = mavlink.MAVLink(None)
        self._known = mavlink.mavlink_map
        self.signing = signing
        self.bad_frames = 0
        self.unknown = 0
        self.unsigned = 0
        self.bad_signature = 0
        self.replay = 0

    def split_datagram(self, data: bytes) -> Iterator[tuple[mavlink.MAVLink_message, bytes]]:
        """Yield ``(message, raw_payload)`` for each valid frame in ``data``.

        ``raw_payload`` is the payload as received, zero-extended to the message's full
        length, for the rare handler that needs exact bytes (bytewise parameter values).
        """
        i = 0
        n = len(data)
        failures = 0
        while i < n and failures < self.MAX_FAILURES_PER_DATAGRAM:
            j2 = data.find(b"\xfd", i)
            j1 = data.find(b"\xfe", i)
            if j2 < 0 and j1 < 0:
                return
            i = j1 if j2 < 0 or (0 <= j1 < j2) else j2
            if data[i] == MAGIC_V2:
                if n - i < HEADER_LEN_V2 + 2:
                    self.bad_frames += 1
                    return
                plen, incompat = data[i + 1], data[i + 2]
                if incompat & ~IFLAG_SIGNED:
                    self.bad_frames += 1
                    failures += 1
                    i += 1
                    continue
                hlen = HEADER_LEN_V2
                flen = hlen + plen + 2 + (SIGNATURE_LEN if incompat & IFLAG_SIGNED else 0)
                msg_id = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
            else:
                if n - i < HEADER_LEN_V1 + 2:
                    self.bad_frames += 1
                    return
                plen = data[i + 1]
                hlen = HEADER_LEN_V1
                flen = hlen + plen + 2
                msg_id = data[i + 5]
            if i + flen > n:  # truncated, or a stray magic byte: look further
                self.bad_frames += 1
                failures += 1
                i += 1
                continue
            cls = self._known.get(msg_id)
            if cls is None:
                # CRC_EXTRA unknown: cannot tell a real frame from garbage, so do not skip
                # its length (it could be hiding a good frame); resume after the magic.
                self.unknown += 1
                failures += 1
                i += 1
                continue
            if plen > cls.unpacker.size:
                # longer than the message can be (MAVLink 2 only ever trims): not a frame
                self.bad_frames += 1
                failures += 1
                i += 1
                continue
            signed = hlen == HEADER_LEN_V2 and incompat & IFLAG_SIGNED
            crc_end = i + hlen + plen
            crc = crc16(_BYTE[cls.crc_extra], crc16(data[i + 1:crc_end]))
            if crc != data[crc_end] | (data[crc_end + 1] << 8):
                self.bad_frames += 1  # corrupt, or a magic byte inside other data
                failures += 1
                i += 1
                continue
            # a well-formed frame from here on: whatever its fate, the scan goes past it
            signing = self.signing
            if signing is not None:
                if signed:
                    verdict = signing.check(data[i:i + flen], data[i + 5], data[i + 6])
                    if verdict != sig.OK:
                        if verdict == sig.REPLAY:
                            self.replay += 1
                        else:
                            self.bad_signature += 1
                        i += flen
                        continue
                elif msg_id not in sig.UNSIGNED_ALLOWED:
                    self.unsigned += 1
                    i += flen
                    continue
            buf = bytearray(data[i:i + flen])
            try:
                msg = self._mav.decode(buf)
            except Exception:  # noqa: BLE001 - MAVError (length) or a struct error
                self.bad_frames += 1
                failures += 1
                i += 1
                continue
            raw = bytes(buf[hlen:hlen + plen])
            size = cls.unpacker.size
            if len(raw) < size:
                raw += bytes(size - len(raw))
            i += flen
            yield msg, raw


def unpack_float_as_int32(raw4: bytes) -> int:
    """The int32 whose bytes fill a float field (PX4 bytewise parameter encoding)."""
    return struct.unpack("<i", raw4[:4])[0]


def bytewise_decode(raw4: bytes, param_type: int) -> int | float | None:
    """Decode a PARAM_SET / PARAM_VALUE value field by its declared MAV_PARAM_TYPE.

    Integer types are bytewise (the integer's little-endian bytes in the float's 4
    bytes); REAL32 is the float itself. Returns None for 64-bit types, which do not fit.
    """
    raw4 = bytes(raw4[:4]).ljust(4, b"\x00")
    fmt = {mavlink.MAV_PARAM_TYPE_UINT8: "<B3x", mavlink.MAV_PARAM_TYPE_INT8: "<b3x",
           mavlink.MAV_PARAM_TYPE_UINT16: "<H2x", mavlink.MAV_PARAM_TYPE_INT16: "<h2x",
           mavlink.MAV_PARAM_TYPE_UINT32: "<I", mavlink.MAV_PARAM_TYPE_INT32: "<i",
           mavlink.MAV_PARAM_TYPE_REAL32: "<f"}.get(param_type)
    if fmt is None:
        return None
    return struct.unpack(fmt, raw4)[0]
