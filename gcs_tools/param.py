"""``param list | get | set | save | load | diff``: the vehicle's parameters and files of them.

File formats (read by content, written by extension):

* QGroundControl ``.params``: ``# comment`` lines, then tab-separated
  ``sysid compid NAME VALUE TYPE`` (TYPE = MAV_PARAM_TYPE, 6 INT32, 9 REAL32).
* MAVProxy / Mission Planner ``.parm`` (anything else): ``NAME VALUE`` per line
  (space, tab or comma separated), ``#`` comments.

``diff`` exits 1 when the vehicle differs from the file (as ``diff(1)``), 0 when it matches.
Floats compare as float32 (what MAVLink carries): ``0.15`` in a file equals the vehicle's
0.15000000596.
"""

from __future__ import annotations

import fnmatch
import json
import math
import sys
from pathlib import Path

from gcs_tools.errors import CheckFailed, Exit, FileFormatError, ParamError
from gcs_tools.link import INT32, REAL32, Param, Vehicle, float32


def add_parser(sub, common) -> None:
    p = sub.add_parser("param", help="list, get, set, save, load or diff parameters",
                       description=__doc__, formatter_class=_raw())
    ps = p.add_subparsers(dest="param_command", metavar="ACTION", required=True)

    q = ps.add_parser("list", parents=[common], help="list parameters (optionally matching)")
    q.add_argument("pattern", nargs="?", default="*", help="glob, e.g. 'MPC_*' (default all)")
    q.add_argument("--json", action="store_true", help="print JSON {name: value}")
    q.set_defaults(func=cmd_list)

    q = ps.add_parser("get", parents=[common], help="read parameters by name")
    q.add_argument("names", nargs="+", metavar="NAME")
    q.set_defaults(func=cmd_get)

    q = ps.add_parser("set", parents=[common], help="set a parameter; prints the value in force")
    q.add_argument("name")
    q.add_argument("value")
    q.set_defaults(func=cmd_set)

    q = ps.add_parser("save", parents=[common],
                      help="save all parameters to a file (.params QGC, else NAME VALUE)")
    q.add_argument("file", type=Path)
    q.set_defaults(func=cmd_save)

    q = ps.add_parser("load", parents=[common], help="set the parameters a file lists")
    q.add_argument("file", type=Path)
    q.add_argument("--dry-run", action="store_true", help="show what would change")
    q.set_defaults(func=cmd_load)

    q = ps.add_parser("diff", parents=[common],
                      help="compare the vehicle with a file (exit 1 if they differ)")
    q.add_argument("file", type=Path)
    q.set_defaults(func=cmd_diff)


def _raw():
    import argparse

    return argparse.RawDescriptionHelpFormatter


# -- files ---------------------------------------------------------------------------------
def read_param_file(path: Path) -> dict[str, tuple[float | int, int | None, int]]:
    """``{name: (value, mav_param_type or None, line)}`` from a .params or .parm file."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise FileFormatError(f"cannot read: {exc.strerror}", str(path)) from None
    out: dict[str, tuple[float | int, int | None, int]] = {}
    for n, raw in enumerate(text.splitlines(), start=1):
        body = raw.split("#", 1)[0].strip()
        if not body:
            continue
        fields = body.split("\t") if "\t" in body else body.replace(",", " ").split()
        fields = [f.strip() for f in fields if f.strip()]
        if len(fields) == 5:  # QGC: sysid compid name value type
            name, value_text, type_text = fields[2], fields[3], fields[4]
            try:
                ptype = int(type_text)
            except ValueError:
                raise FileFormatError(f"{name}: type {type_text!r} is not a MAV_PARAM_TYPE",
                                      str(path), n) from None
        elif len(fields) == 2:
            name, value_text, ptype = fields[0], fields[1], None
        else:
            raise FileFormatError("expected 'NAME VALUE' or QGC 'sysid compid NAME VALUE "
                                  f"TYPE', got {len(fields)} fields", str(path), n)
        if not 0 < len(name) <= 16:
            raise FileFormatError(f"parameter name {name!r} must be 1..16 characters",
                                  str(path), n)
        try:
            value = float(value_text)
        except ValueError:
            raise FileFormatError(f"{name}: {value_text!r} is not a number", str(path), n
                                  ) from None
        if not math.isfinite(value):
            raise FileFormatError(f"{name}: value {value_text} is not finite", str(path), n)
        if ptype not in (None, REAL32) or (ptype is None and "." not in value_text
                                           and "e" not in value_text.lower()):
            if value == int(value):
                value = int(value)
            elif ptype is not None:
                raise FileFormatError(f"{name}: {value_text} is not an integer (type {ptype})",
                                      str(path), n)
        if name in out:
            raise FileFormatError(f"{name} listed twice (first on line {out[name][2]})",
                                  str(path), n)
        out[name] = (value, ptype, n)
    return out


def _fmt(p: Param | float | int) -> str:
    value = p.value if isinstance(p, Param) else p
    if isinstance(value, int):
        return str(value)
    return f"{value:.9g}"


def write_param_file(path: Path, params: dict[str, Param], sysid: int, compid: int) -> None:
    if path.suffix.lower() == ".params":
        lines = [f"# Onboard parameters for Vehicle {sysid}", "#",
                 "# Vehicle-Id Component-Id Name Value Type"]
        lines += [f"{sysid}\t{compid}\t{p.name}\t{_fmt(p)}\t{p.type}" for p in params.values()]
    else:
        lines = [f"# parameters of vehicle {sysid} (quadfc-gcs)"]
        lines += [f"{p.name:<16} {_fmt(p)}" for p in params.values()]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def same_value(vehicle: Param, value: float | int) -> bool:
    if vehicle.type == REAL32:
        return float32(float(vehicle.value)) == float32(float(value))
    return float(vehicle.value) == float(value)


# -- subcommands ---------------------------------------------------------------------------
def _connect(args) -> Vehicle:
    return Vehicle.connect(args.url, timeout_s=args.timeout, sysid=args.sysid)


def _progress():
    if not sys.stderr.isatty():
        return None

    def show(done, total):
        sys.stderr.write(f"\rparameters {done}/{total}")
        if done == total:
            sys.stderr.write("\n")

    return show


def cmd_list(args) -> int:
    with _connect(args) as v:
        params = v.param_list(progress=_progress())
    chosen = {n: p for n, p in params.items() if fnmatch.fnmatchcase(n, args.pattern.upper())}
    if args.json:
        print(json.dumps({n: p.value for n, p in chosen.items()}, indent=1))
    else:
        for p in chosen.values():
            print(f"{p.name:<16} {_fmt(p):>14}  {p.type_name}")
        print(f"{len(chosen)} of {len(params)} parameters", file=sys.stderr)
    return Exit.OK


def cmd_get(args) -> int:
    with _connect(args) as v:
        for name in args.names:
            p = v.param_get(name.upper())
            print(f"{p.name:<16} {_fmt(p):>14}  {p.type_name}")
    return Exit.OK


def cmd_set(args) -> int:
    try:
        value = float(args.value)
    except ValueError:
        raise FileFormatError(f"value {args.value!r} is not a number", "<command line>"
                              ) from None
    with _connect(args) as v:
        name = args.name.upper()
        current = v.param_get(name)
        if current.type != REAL32:
            if value != int(value):
                raise ParamError(f"{name} is {current.type_name}: {args.value} is not an integer")
            value = int(value)
        p = v.param_set(name, value, ptype=current.type)
        print(f"{p.name:<16} {_fmt(current)} -> {_fmt(p)}  {p.type_name}")
    return Exit.OK


def cmd_save(args) -> int:
    with _connect(args) as v:
        params = v.param_list(progress=_progress())
        write_param_file(args.file, params, v.target_system, v.target_component)
    print(f"saved {len(params)} parameters to {args.file}")
    return Exit.OK


def cmd_load(args) -> int:
    wanted = read_param_file(args.file)  # a bad file fails before connecting
    with _connect(args) as v:
        params = v.param_list(progress=_progress())
        unknown = [n for n in wanted if n not in params]
        changed, failed = 0, []
        for name, (value, _ptype, line) in wanted.items():
            if name not in params:
                continue
            cur = params[name]
            if same_value(cur, value):
                continue
            if cur.type != REAL32 and float(value) != int(value):
                failed.append(f"{name} (line {line}): {value} is not an integer")
                continue
            if args.dry_run:
                print(f"{name:<16} {_fmt(cur)} -> {_fmt(value)}")
                changed += 1
                continue
            try:
                p = v.param_set(name, int(value) if cur.type != REAL32 else float(value),
                                ptype=cur.type)
                print(f"{name:<16} {_fmt(cur)} -> {_fmt(p)}")
                changed += 1
            except ParamError as exc:
                failed.append(f"{exc} (line {line})")
    verb = "would change" if args.dry_run else "changed"
    print(f"{verb} {changed}, unchanged {len(wanted) - changed - len(unknown) - len(failed)}, "
          f"unknown {len(unknown)}, failed {len(failed)}")
    for name in unknown:
        print(f"  unknown to the vehicle: {name} (line {wanted[name][2]})", file=sys.stderr)
    for text in failed:
        print(f"  refused: {text}", file=sys.stderr)
    if unknown or failed:
        raise CheckFailed(f"{len(unknown)} unknown, {len(failed)} refused")
    return Exit.OK


def cmd_diff(args) -> int:
    wanted = read_param_file(args.file)
    with _connect(args) as v:
        params = v.param_list(progress=_progress())
    differ = 0
    for name, (value, _ptype, line) in wanted.items():
        if name not in params:
            print(f"{name:<16} file {_fmt(value):>14}  vehicle: unknown   (line {line})")
            differ += 1
        elif not same_value(params[name], value):
            print(f"{name:<16} file {_fmt(value):>14}  vehicle {_fmt(params[name]):>14}"
                  f"   (line {line})")
            differ += 1
    only_vehicle = [n for n in params if n not in wanted]
    print(f"{differ} differ, {len(wanted) - differ} equal, {len(only_vehicle)} only on the "
          "vehicle", file=sys.stderr)
    return Exit.FAILED if differ else Exit.OK


__all__ = ["read_param_file", "write_param_file", "INT32"]
