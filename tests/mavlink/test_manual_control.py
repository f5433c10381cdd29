"""MANUAL_CONTROL over the endpoint: its fields reach the vehicle as fc.manual.Sticks; one
addressed to another system is ignored (PX4 mavlink_receiver checks the target)."""

from pymavlink.dialects.v20 import common as mavlink

from fc.manual import Sticks
from fc.mavlink import MavlinkEndpoint
from fc.mavlink.transport import Destination

from .fake_fc import FakeFC

M = mavlink


def test_manual_control_reaches_the_vehicle_as_sticks_and_other_targets_are_ignored():
    fake = FakeFC()
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    with MavlinkEndpoint(fake, outputs=[("127.0.0.1", 40018)]) as ep:
        gcs = Destination(("127.0.0.1", 40017), ep.sockets[0], False, 0.0)
        for target, x in ((1, 500), (0, 250), (7, 1000)):
            msg = mav.manual_control_encode(target, x, -1000, 1000, 32767, 3)
            assert ep.handle_datagram(bytes(msg.pack(mav)), gcs) == 1
    got = [c[1] for c in fake.calls if c[0] == "set_manual_control"]
    assert got == [Sticks(0.5, -1.0, 1.0, 0.0, 3), Sticks(0.25, -1.0, 1.0, 0.0, 3)]
