"""The vehicle's MAVLink endpoint (MAVLink 2 over UDP, PX4 or ArduCopter identity).

Layout:

- ``endpoint.py``  :class:`MavlinkEndpoint`: the three scheduler tasks and the dispatch table
- ``dialect.py``   the identity, PX4 or ArduCopter: every difference the ground sees
- ``transport.py`` UDP sockets, outputs and learned clients, per-destination sequence numbers
- ``codec.py``     cheap encoding (:class:`~fc.mavlink.codec.Packer`), per-datagram decoding
- ``signing.py``   MAVLink 2 message signing: signatures, replay protection, key files
- ``streams.py``   the telemetry table (messages, default rates, MAVLink scaling)
- ``commands.py``  COMMAND_LONG / COMMAND_INT -> COMMAND_ACK, SET_MODE
- ``mission.py``   mission upload / download / clear / set current
- ``params.py``    parameter protocol (bytewise INT32)
- ``fence.py``     geofence and rally items: validation (the transfer is mission.py's)
- ``files.py``     the read-only directories the ground may read (logs, saved parameters)
- ``logs.py``      log download: LOG_REQUEST_LIST / LOG_ENTRY / LOG_REQUEST_DATA / LOG_DATA
- ``ftp.py``       MAVLink FTP server, read-only (list, read, burst read, CRC32)
- ``offboard.py``  SET_POSITION_TARGET_LOCAL_NED / SET_ATTITUDE_TARGET -> Setpoint
"""

from fc.mavlink.endpoint import DEFAULT_OUTPUTS, MavlinkEndpoint
from fc.mavlink.transport import LinkStats

__all__ = ["MavlinkEndpoint", "LinkStats", "DEFAULT_OUTPUTS"]
