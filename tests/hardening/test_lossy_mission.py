"""Mission upload and download through a lossy UDP relay (tests/hardening/relay.py).

The vehicle is the real MAVLink endpoint on a FakeFC, ticked at real-time pace (1 kHz) by
tests/mavlink's SimLoop; the relay sits between it and the client and loses 20 % of the
datagrams in each direction (seeded), or duplicates and reorders them. 200 items go up and
come back verbatim (NaN params survive), with the ground tools' client
(gcs_tools.link.Vehicle) and with a plain pymavlink client written here; an upload that is
cancelled or times out leaves the previous mission in force.
"""

from __future__ import annotations

import math
import struct
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink import MavlinkEndpoint
from gcs_tools.errors import Timeout
from gcs_tools.link import Vehicle
from gcs_tools.missionfile import MissionItem
from tests.emulator_process import free_udp_port
from tests.mavlink.conftest import SimLoop
from tests.mavlink.fake_fc import FakeFC

from .relay import Faults, LossyRelay

M = mavlink
N_ITEMS = 200


def f32(x: float) -> bytes:
    return struct.pack("<f", x)


def make_items(n: int = N_ITEMS, alt0: float = 10.0) -> list[MissionItem]:
    items = []
    for i in range(n):
        if i % 20 == 19:
            items.append(MissionItem(seq=i, frame=2, command=M.MAV_CMD_DO_CHANGE_SPEED,
                                     param1=1, param2=3.0 + i / 100, param3=-1,
                                     param4=math.nan))
        else:
            items.append(MissionItem(seq=i, frame=6, command=M.MAV_CMD_NAV_WAYPOINT,
                                     param1=0, param2=2.0, param3=0, param4=math.nan,
                                     x=473977420 + 100 * i, y=85455940 - 37 * i,
                                     z=alt0 + i * 0.5))
    return items


def same(a, b) -> bool:
    """Items equal field by field, floats compared as float32 bit patterns (NaN == NaN)."""
    return (a.seq, a.frame, a.command, a.autocontinue, a.x, a.y) == \
        (b.seq, b.frame, b.command, b.autocontinue, b.x, b.y) and \
        all(f32(p) == f32(q) for p, q in zip((a.param1, a.param2, a.param3, a.param4, a.z),
                                              (b.param1, b.param2, b.param3, b.param4, b.z),
                                              strict=True))


def assert_mission(got, want) -> None:
    assert len(got) == len(want)
    bad = [w.seq for g, w in zip(got, want, strict=True) if not same(g, w)]
    assert not bad, f"items differ: {bad[:10]}"


class LossyBench:
    def __init__(self, up: Faults, down: Faults):
        self.client_port = free_udp_port()
        self.relay = LossyRelay(self.client_port, up, down)
        self.fc = FakeFC()
        self.ep = MavlinkEndpoint(self.fc, outputs=[("127.0.0.1", self.relay.vehicle_port)],
                                  bind_ports=[0], wall_clock=time.monotonic)
        self.texts: list[str] = []  # what the endpoint said (STATUSTEXT), even if lost
        self.ep.text_listeners.append(lambda _sev, text: self.texts.append(text))
        self.loop = SimLoop(self.fc, self.ep, speed=1.0).start()

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.client_port}"

    def stored(self) -> list:
        return list(self.fc.mission.items)

    def close(self) -> None:
        self.loop.stop()
        self.relay.close()
        self.ep.close()
        assert not self.loop.errors and self.ep.stats.handler_errors == 0


@pytest.fixture
def lossy():
    b = LossyBench(Faults(drop=0.2, seed=11), Faults(drop=0.2, seed=12))
    yield b
    b.close()


def test_gcs_tools_round_trip_200_items_at_20_percent_loss(lossy):
    items = make_items()
    with Vehicle.connect(lossy.url, timeout_s=10) as v:
        t0 = time.monotonic()
        v.mission_upload(items)
        t_up = time.monotonic() - t0
        assert_mission(lossy.stored(), items)
        t0 = time.monotonic()
        got = v.mission_download()
        t_down = time.monotonic() - t0
    assert_mission(got, items)
    assert math.isnan(got[0].param4)
    up, down = lossy.relay.up, lossy.relay.down
    print(f"\n200 items at 20 % loss each way: upload {t_up:.1f} s, download {t_down:.1f} s; "
          f"relay dropped {up.dropped} up / {down.dropped} down")
    assert up.dropped > 20 and down.dropped > 20  # the loss was real


def test_duplicated_and_reordered_datagrams():
    b = LossyBench(Faults(drop=0.05, dup=0.2, reorder=0.2, seed=21),
                   Faults(drop=0.05, dup=0.2, reorder=0.2, seed=22))
    try:
        first, second = make_items(60), make_items(80, alt0=30.0)
        with Vehicle.connect(b.url, timeout_s=10) as v:
            v.mission_upload(first)
            v.mission_upload(second)  # stale ACKs/requests of the first in flight
            assert_mission(b.stored(), second)
            assert_mission(v.mission_download(), second)
    finally:
        b.close()


# -- a plain pymavlink client (what a script or MAVProxy-like tool does) -----------------
def pymavlink_upload(conn, items: list[MissionItem], give_up_s: float = 20.0) -> int:
    """COUNT, answer requests; on 0.2 s of silence resend COUNT or the last item."""
    mav = conn.mav
    mav.mission_count_send(1, 1, len(items), 0)
    last = None
    quiet_since = time.monotonic()
    while time.monotonic() - quiet_since < give_up_s:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                              blocking=True, timeout=0.2)
        if msg is None:
            if last is None:
                mav.mission_count_send(1, 1, len(items), 0)
            else:
                send_item(mav, items[last])
            continue
        quiet_since = time.monotonic()
        if msg.get_type() == "MISSION_ACK":
            if msg.type != 0 or last == len(items) - 1:
                return int(msg.type)
            continue
        last = int(msg.seq)
        send_item(mav, items[last])
    raise TimeoutError("upload: vehicle silent")


def send_item(mav, it: MissionItem) -> None:
    mav.mission_item_int_send(1, 1, it.seq, it.frame, it.command, 0, it.autocontinue,
                              it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)


def pymavlink_download(conn, window: int = 10, give_up_s: float = 20.0) -> list[MissionItem]:
    """REQUEST_LIST, then up to ``window`` requests ahead, missing ones asked again."""
    mav = conn.mav
    count = None
    while count is None:
        mav.mission_request_list_send(1, 1, 0)
        m = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=0.3)
        count = None if m is None else int(m.count)
    got: dict[int, MissionItem] = {}
    asked: dict[int, float] = {}
    t_progress = time.monotonic()
    while len(got) < count and time.monotonic() - t_progress < give_up_s:
        now = time.monotonic()
        missing = [s for s in range(count) if s not in got]
        for s in missing[:window]:
            if now - asked.get(s, -1.0) > 0.2:
                mav.mission_request_int_send(1, 1, s, 0)
                asked[s] = now
        m = conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=0.1)
        if m is not None and m.seq not in got:
            got[m.seq] = MissionItem(seq=m.seq, frame=m.frame, command=m.command,
                                     current=m.current, autocontinue=m.autocontinue,
                                     param1=m.param1, param2=m.param2, param3=m.param3,
                                     param4=m.param4, x=m.x, y=m.y, z=m.z)
            t_progress = time.monotonic()
    mav.mission_ack_send(1, 1, 0, 0)
    return [got[i] for i in range(count)]


def test_pymavlink_client_round_trip_at_20_percent_loss(lossy):
    conn = mavutil.mavlink_connection(lossy.url, source_system=255, source_component=230)
    try:
        assert conn.wait_heartbeat(timeout=10) is not None
        items = make_items(100)
        assert pymavlink_upload(conn, items) == M.MAV_MISSION_ACCEPTED
        assert_mission(lossy.stored(), items)
        assert_mission(pymavlink_download(conn), items)
    finally:
        conn.close()


def test_cancelled_and_timed_out_uploads_keep_the_mission(lossy):
    old = make_items(30)
    with Vehicle.connect(lossy.url, timeout_s=10) as v:
        v.mission_upload(old)
        # cancelled: a few items of a new one, then MISSION_ACK(OPERATION_CANCELLED)
        new = make_items(50, alt0=40.0)
        v.mav.mission_count_send(1, 1, len(new), 0)
        sent = 0
        t_end = time.monotonic() + 10
        while sent < 5 and time.monotonic() < t_end:
            req = v.recv("MISSION_REQUEST_INT", 0.3)
            if req is None:
                v.mav.mission_count_send(1, 1, len(new), 0) if sent == 0 else None
                continue
            send_item(v.mav, new[req.seq])
            sent = max(sent, req.seq + 1)
        for _ in range(5):  # the cancel may be lost too
            v.mav.mission_ack_send(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, 0)
        v.pump(0.3)
        assert lossy.ep.mission.upload is None
        assert_mission(lossy.stored(), old)
        assert_mission(v.mission_download(), old)
        # timed out: the link goes away in the middle of an upload
        seen = []

        def cut_after_10(n_done, _total):
            seen.append(n_done)
            if n_done >= 10:
                lossy.relay.cut = True

        with pytest.raises(Timeout):
            v.mission_upload(new, timeout_s=0.3, retries=3, progress=cut_after_10)
        assert lossy.ep.mission.upload is not None  # the vehicle still waits ...
        t0 = time.monotonic()
        while lossy.ep.mission.upload is not None and time.monotonic() - t0 < 10:
            time.sleep(0.1)
        assert lossy.ep.mission.upload is None  # ... then gives up by itself
        lossy.relay.cut = False
        assert_mission(lossy.stored(), old)
        assert_mission(v.mission_download(), old)
        assert any("upload abandoned at item" in text for text in lossy.texts), lossy.texts
        assert any("cancelled" in text for text in lossy.texts)
