"""MAVLink 2 message signing (authentication), as the MAVLink spec defines it.

A signed frame has incompatibility flag 0x01 and 13 more bytes after the CRC::

    link_id (1) | timestamp (6, little endian) | signature (6)

    signature = SHA-256(secret_key + header + payload + CRC + link_id + timestamp)[:6]

The timestamp counts 10 µs units since 2015-01-01 00:00 UTC. Each *stream* — a (link id,
sysid, compid) triple — must send strictly increasing timestamps; a frame whose timestamp
is not above the last one accepted on its stream is a replay and is refused. A stream not
seen before is accepted if its timestamp is no more than one minute behind our own clock
(the spec's rule), so a frame recorded earlier cannot be replayed after a restart either.

Differences from pymavlink's implementation (``MAVLink.check_signature``), on purpose:

* the signature is verified *before* the stream's timestamp is updated (pymavlink updates
  it first, so one forged frame with a huge timestamp locks a genuine stream out);
* the comparison is constant-time (``hmac.compare_digest``);
* our own timestamp follows the wall clock (``max(now, last + 1)``), not +1 per frame;
* the stream table is bounded (only a key holder can add streams).

What an unsigned frame may still do while a key is set: nothing. Only the message ids in
``UNSIGNED_ALLOWED`` pass unsigned — RADIO_STATUS and ArduPilot's RADIO, which a telemetry
radio injects on its own and which this vehicle does not act on (as PX4 and ArduPilot).
Every other unsigned frame — commands, PARAM_*, MISSION_*, SET_*, HEARTBEAT (a forged
ground-station heartbeat would hold off the link-loss failsafe), even read-only requests —
is dropped silently, as the spec says, and counted. docs/SECURITY.md has the full policy.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
from collections import OrderedDict
from collections.abc import Callable

#: 2015-01-01 00:00:00 UTC as a Unix time [s]
EPOCH_2015_S = 1420070400
#: signature block length (link id, timestamp, signature)
SIGNATURE_LEN = 13
#: a new stream may lag our clock by this much [10 µs units]: one minute, as the spec
NEW_STREAM_WINDOW = 60 * 100_000
#: message ids accepted unsigned while a key is set: RADIO_STATUS (109), RADIO (166,
#: ArduPilot dialect); both come from a radio modem, not a person, and carry no command
UNSIGNED_ALLOWED = frozenset({109, 166})
KEY_LEN = 32

OK = 0
UNSIGNED = 1
BAD_SIGNATURE = 2
REPLAY = 3

_TS = struct.Struct("<Q")


def timestamp_of(unix_s: float) -> int:
    """A Unix time [s] as a signing timestamp (10 µs units since 2015-01-01)."""
    return max(0, int((unix_s - EPOCH_2015_S) * 100_000))


class Signing:
    """The secret key and the timestamp state of one endpoint.

    Parameters
    ----------
    key : bytes
        The 32-byte secret.
    clock : callable() -> float
        Unix time [s] (``time.time``); the signing timestamps follow it.
    max_streams : int
        Streams remembered for replay protection (least recently used forgotten first).

    Attributes
    ----------
    timestamp : int
        Our clock in signing units: the largest of the wall clock, the last timestamp we
        sent and the largest valid timestamp received.
    """

    def __init__(self, key: bytes, clock: Callable[[], float] = time.time,
                 max_streams: int = 256):
        key = bytes(key)
        if len(key) != KEY_LEN:
            raise ValueError(f"a MAVLink signing key has {KEY_LEN} bytes, got {len(key)}")
        if key == bytes(KEY_LEN):
            raise ValueError("an all-zero signing key means 'signing off' in MAVLink")
        self.key = key
        self.clock = clock
        self.max_streams = max_streams
        self.timestamp = timestamp_of(clock())
        self.streams: OrderedDict[tuple[int, int, int], int] = OrderedDict()

    # -- sending -----------------------------------------------------------------------
    def next_timestamp(self) -> int:
        """A timestamp above every one used or seen so far, following the wall clock."""
        ts = max(timestamp_of(self.clock()), self.timestamp + 1)
        self.timestamp = ts
        return ts

    def signature_block(self, frame: bytes, link_id: int) -> bytes:
        """The 13 bytes to append to ``frame`` (header with the signed flag .. CRC)."""
        tail = bytes((link_id & 0xFF,)) + _TS.pack(self.next_timestamp())[:6]
        return tail + hashlib.sha256(self.key + frame + tail).digest()[:6]

    # -- receiving ---------------------------------------------------------------------
    def check(self, frame: bytes | memoryview, sysid: int, compid: int) -> int:
        """Verdict on a complete signed frame (CRC already checked): OK, BAD_SIGNATURE or
        REPLAY. Only a frame found OK advances its stream's timestamp."""
        frame = bytes(frame)
        signed_part, sig = frame[:-6], frame[-6:]
        if not hmac.compare_digest(hashlib.sha256(self.key + signed_part).digest()[:6], sig):
            return BAD_SIGNATURE
        link_id = frame[-13]
        ts = _TS.unpack(frame[-12:-6] + b"\x00\x00")[0]
        key = (link_id, sysid, compid)
        last = self.streams.get(key)
        if last is not None:
            if ts <= last:
                return REPLAY
        elif ts + NEW_STREAM_WINDOW < self.timestamp:
            return REPLAY  # a new stream with a timestamp over a minute old
        self.streams[key] = ts
        self.streams.move_to_end(key)
        while len(self.streams) > self.max_streams:
            self.streams.popitem(last=False)
        if ts > self.timestamp:
            self.timestamp = ts
        return OK


# -- key files ---------------------------------------------------------------------------
def key_from_passphrase(passphrase: str) -> bytes:
    """The key MAVProxy's ``signing setup/key PASSPHRASE`` uses: SHA-256 of the text."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def parse_key_text(text: str) -> bytes:
    """The key in a key file's text: the first line that is not empty or a ``#`` comment,
    64 hexadecimal digits (the 32-byte key). Raises ValueError otherwise."""
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            key = bytes.fromhex(line)
        except ValueError:
            raise ValueError("a signing key file holds the key as 64 hexadecimal digits "
                             "(python -m gcs_tools signing setup writes one)") from None
        if len(key) != KEY_LEN:
            raise ValueError(f"signing key has {len(key)} bytes, {KEY_LEN} expected "
                             "(64 hexadecimal digits)")
        return key
    raise ValueError("signing key file is empty")


def load_key_file(path, require_private: bool = True) -> bytes:
    """Read a key file; with ``require_private`` refuse one that group or others may read
    or write (as ssh does for private keys)."""
    import os  # noqa: PLC0415
    import stat  # noqa: PLC0415

    path = os.fspath(path)
    st = os.stat(path)
    if require_private and os.name == "posix" and st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise PermissionError(f"signing key file {path} is accessible by other users "
                              f"(mode {stat.S_IMODE(st.st_mode):04o}); chmod 600 {path}")
    with open(path, encoding="ascii", errors="replace") as f:
        return parse_key_text(f.read())


def fingerprint(key: bytes) -> str:
    """A short public name of a key (first 8 hex digits of SHA-256 of it) to compare two
    keys without showing them."""
    return hashlib.sha256(b"quadfc-signing-fingerprint" + key).hexdigest()[:8]
