"""Exit codes and the typed exceptions behind them.

Every subcommand ends with one of :class:`Exit`; scripts and CI jobs can rely on them:

====  ==========  ==========================================================================
code  name        meaning
====  ==========  ==========================================================================
0     OK          done; every check passed
1     FAILED      the vehicle answered but refused or did not do it: command rejected,
                  mission rejected, a mission/flight step not completed within its timeout,
                  a timing threshold not met, a parameter file differs (``param diff``)
2     USAGE       bad command line or bad input file (nothing was sent to the vehicle)
3     NO_VEHICLE  no heartbeat within the timeout, or the vehicle stopped answering
                  (no ACK / reply after all retries)
4     LINK        the connection could not be opened (port already in use, bad address)
130   INTERRUPTED Ctrl-C
====  ==========  ==========================================================================

The exceptions carry what a script needs (the MAV_RESULT, the MAV_MISSION_RESULT, the
line of a file) and map to exit codes with :func:`exit_code`.
"""

from __future__ import annotations

import enum


class Exit(enum.IntEnum):
    """Process exit codes of ``python -m gcs_tools``."""

    OK = 0
    FAILED = 1
    USAGE = 2
    NO_VEHICLE = 3
    LINK = 4
    INTERRUPTED = 130


class GcsError(Exception):
    """Base of every error the ground tools raise on purpose."""

    exit = Exit.FAILED


class LinkError(GcsError):
    """The MAVLink connection could not be opened (bad URL, port busy)."""

    exit = Exit.LINK


class NoVehicle(GcsError):
    """No vehicle heartbeat within the timeout."""

    exit = Exit.NO_VEHICLE


class Timeout(GcsError):
    """The vehicle did not answer (no ACK, no reply) within the timeout and retries."""

    exit = Exit.NO_VEHICLE


class NotReached(GcsError):
    """The vehicle answers but did not get where it should within the timeout (altitude,
    position, mode, landed): a failed step, not a dead link."""


class CommandRejected(GcsError):
    """A COMMAND_LONG was answered with a MAV_RESULT other than ACCEPTED.

    Attributes
    ----------
    command : int
        MAV_CMD id.
    result : int
        MAV_RESULT (1 TEMPORARILY_REJECTED, 2 DENIED, 3 UNSUPPORTED, 4 FAILED ...).
    reason : str
        The vehicle's STATUSTEXT explaining the refusal, when it sent one.
    """

    def __init__(self, command: int, result: int, name: str = "", reason: str = ""):
        self.command, self.result, self.reason = int(command), int(result), reason
        what = name or f"command {command}"
        text = f"{what} rejected: {result_name(result)}"
        super().__init__(text + (f" ({reason})" if reason else ""))


class MissionRejected(GcsError):
    """A mission transfer ended with a MISSION_ACK other than ACCEPTED.

    Attributes
    ----------
    code : int
        MAV_MISSION_RESULT (e.g. 1 ERROR, 3 UNSUPPORTED, 4 NO_SPACE, 10 INVALID_PARAM5_X).
    seq : int or None
        The item being transferred when the vehicle refused, when known.
    """

    def __init__(self, code: int, seq: int | None = None, reason: str = ""):
        self.code, self.seq, self.reason = int(code), seq, reason
        text = f"mission rejected: {mission_result_name(code)}"
        if seq is not None:
            text += f" at item {seq}"
        super().__init__(text + (f" ({reason})" if reason else ""))


class ParamError(GcsError):
    """A parameter is unknown to the vehicle, or a set was refused (old value echoed)."""


class FileFormatError(GcsError):
    """An input file (mission, parameters, flight script) is malformed.

    ``str()`` reads ``path:line: message`` so editors and CI logs link to the line.
    """

    exit = Exit.USAGE

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        self.message, self.path, self.line = message, path, line
        where = path or "<input>"
        if line is not None:
            where += f":{line}"
        super().__init__(f"{where}: {message}")


class CheckFailed(GcsError):
    """A check the user asked for did not hold (mission not completed, threshold unmet)."""


def exit_code(exc: BaseException) -> Exit:
    """The exit code for an exception reaching the command line."""
    if isinstance(exc, GcsError):
        return exc.exit
    if isinstance(exc, KeyboardInterrupt):
        return Exit.INTERRUPTED
    raise exc


def _names(enum: str, prefix: str) -> dict[int, str]:
    from pymavlink.dialects.v20 import common as mavlink  # noqa: PLC0415

    return {k: v.name.removeprefix(prefix) for k, v in mavlink.enums[enum].items()
            if not v.name.endswith("_ENUM_END")}


_MAV_RESULT = _names("MAV_RESULT", "MAV_RESULT_")
_MAV_MISSION_RESULT = _names("MAV_MISSION_RESULT", "MAV_MISSION_")


def result_name(result: int) -> str:
    """MAV_RESULT as text: ``2`` -> ``"DENIED (2)"``."""
    return f"{_MAV_RESULT.get(int(result), 'MAV_RESULT')} ({int(result)})"


def mission_result_name(code: int) -> str:
    """MAV_MISSION_RESULT as text: ``3`` -> ``"UNSUPPORTED (3)"``."""
    return f"{_MAV_MISSION_RESULT.get(int(code), 'MAV_MISSION_RESULT')} ({int(code)})"
