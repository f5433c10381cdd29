"""``python -m gcs_tools`` / ``quadfc-gcs``: ground-side tools for a MAVLink vehicle.

    connect   wait for a heartbeat, show the vehicle; --monitor for a live view
    status    one-shot status (connect without --monitor)
    mission   upload | download | clear | run | check a mission file
    param     list | get | set | save | load | diff
    fly       run a scripted flight (YAML or Python steps)
    timing    the loop-timing test: stream jitter, vehicle task timing, command RTT
    log       record a telemetry log (.tlog); info about a .tlog/.ulg
    signing   MAVLink 2 signing key: setup (key file 0600) | show
    plot      PNG figures from a vehicle ULog (or a .tlog)
    compare   fly a trajectory with both controllers (python -m fc compare), report

Every subcommand takes --url (pymavlink connection string, default udpin:127.0.0.1:14550,
or $QUADFC_URL) and --timeout for the first heartbeat. Exit codes: 0 ok, 1 failed check or
rejected, 2 usage or bad input file, 3 no vehicle or timeout, 4 connection could not be
opened, 130 interrupted (docs/GCS_TOOLS.md).
"""

from __future__ import annotations

import argparse
import os
import sys

from gcs_tools.errors import Exit, GcsError

SUBCOMMANDS = ("connect", "mission", "param", "fly", "timing", "log", "plot", "compare",
               "signing")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def connection_options() -> argparse.ArgumentParser:
    """Options every vehicle-facing subcommand shares (a parent parser)."""
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("connection")
    g.add_argument("--url", default=os.environ.get("QUADFC_URL", "udpin:127.0.0.1:14550"),
                   help="pymavlink connection string (default %(default)s; $QUADFC_URL)")
    g.add_argument("--timeout", type=_positive, default=10.0, metavar="S",
                   help="wait this long for the vehicle's heartbeat [s] (default %(default)g)")
    g.add_argument("--sysid", type=int, default=None,
                   help="talk to this system id (default: the first autopilot heard)")
    g.add_argument("--signing-key-file", default=None, metavar="PATH",
                   help="sign with this MAVLink 2 key and accept only signed frames "
                        "(default $QUADFC_SIGNING_KEY_FILE; `signing setup` writes one)")
    return p


def build_parser() -> argparse.ArgumentParser:
    from gcs_tools import compare, connect, fly, log, mission, param, plot, signing, timing

    parser = argparse.ArgumentParser(prog="python -m gcs_tools", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    common = connection_options()
    for module in (connect, mission, param, fly, timing, log, plot, compare, signing):
        module.add_parser(sub, common)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return Exit.USAGE
    key_file = getattr(args, "signing_key_file", None)
    try:
        if key_file:
            from gcs_tools.link import set_default_signing_key_file  # noqa: PLC0415

            set_default_signing_key_file(key_file)
        return int(args.func(args))
    except GcsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return int(exc.exit)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return int(Exit.INTERRUPTED)
    except BrokenPipeError:  # `... | head`
        return int(Exit.OK)
    finally:
        if key_file:  # main() may run again in this process (tests): no leftover key
            from gcs_tools.link import set_default_signing_key_file  # noqa: PLC0415

            set_default_signing_key_file(None)


if __name__ == "__main__":
    sys.exit(main())
