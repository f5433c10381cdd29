"""``signing``: set up the MAVLink 2 signing key shared by the vehicle and the ground tools.

    python -m gcs_tools signing setup                      random key, default file
    python -m gcs_tools signing setup --passphrase-stdin   key = SHA-256(passphrase), as
                                                           MAVProxy's `signing key PASSPHRASE`
    python -m gcs_tools signing show                       where the key is, its fingerprint

The key file (default ``$XDG_CONFIG_HOME/quadfc/signing.key``, i.e.
``~/.config/quadfc/signing.key``) holds the 32-byte secret as 64 hexadecimal digits on one
line; lines starting with ``#`` are comments. It is created with mode 0600 in a directory
created with mode 0700, and both the vehicle and the ground tools refuse a key file that
other users may read. Then:

    python -m fc --signing-key-file ~/.config/quadfc/signing.key
    python -m gcs_tools status --signing-key-file ~/.config/quadfc/signing.key

(``$QUADFC_SIGNING_KEY_FILE`` works as the ground tools' default.) docs/SECURITY.md tells
what signing protects, what it does not, and how MAVProxy and QGroundControl fit in.

The format is implemented here and in fc/mavlink/signing.py (the ground tools never
import the vehicle's code); tests check both read the same files.
"""

from __future__ import annotations

import argparse
import getpass
import hashlib
import os
import secrets
import stat
import sys
import tempfile
from pathlib import Path

from gcs_tools.errors import Exit, GcsError

KEY_LEN = 32
ENV_KEY_FILE = "QUADFC_SIGNING_KEY_FILE"


class KeyFileError(GcsError):
    """A signing key file that is missing, malformed or readable by others."""

    exit = Exit.USAGE


def default_key_file() -> Path:
    base = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    return Path(base) / "quadfc" / "signing.key"


def key_from_passphrase(passphrase: str) -> bytes:
    """SHA-256 of the passphrase: MAVProxy's ``signing setup/key PASSPHRASE`` key."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def fingerprint(key: bytes) -> str:
    """8 hex digits naming a key without revealing it (the vehicle logs the same)."""
    return hashlib.sha256(b"quadfc-signing-fingerprint" + key).hexdigest()[:8]


def parse_key_text(text: str) -> bytes:
    """The key of a key file's text (first non-comment line, 64 hex digits)."""
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            key = bytes.fromhex(line)
        except ValueError:
            raise KeyFileError("a signing key file holds the key as 64 hexadecimal digits "
                               "(python -m gcs_tools signing setup writes one)") from None
        if len(key) != KEY_LEN:
            raise KeyFileError(f"signing key has {len(key)} bytes, {KEY_LEN} expected")
        if key == bytes(KEY_LEN):
            raise KeyFileError("an all-zero key means 'signing off' in MAVLink")
        return key
    raise KeyFileError("signing key file is empty")


def load_key_file(path: str | os.PathLike) -> bytes:
    """Read a key file, refusing one that group or others may access (chmod 600)."""
    path = Path(path).expanduser()
    try:
        st = path.stat()
        if os.name == "posix" and st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise KeyFileError(f"signing key file {path} is accessible by other users (mode "
                               f"{stat.S_IMODE(st.st_mode):04o}); run: chmod 600 {path}")
        text = path.read_text(encoding="ascii", errors="replace")
    except OSError as exc:
        raise KeyFileError(f"cannot read signing key file {path}: {exc.strerror}") from None
    try:
        return parse_key_text(text)
    except KeyFileError as exc:
        raise KeyFileError(f"{path}: {exc}") from None


def write_key_file(path: str | os.PathLike, key: bytes, *, force: bool = False,
                   comment: str = "") -> Path:
    """Write ``key`` to ``path`` (mode 0600; missing directories created 0700), atomically.

    Refuses to replace an existing file unless ``force``: a new key locks out every
    vehicle and ground station still using the old one.
    """
    if len(key) != KEY_LEN or key == bytes(KEY_LEN):
        raise KeyFileError("a signing key is 32 bytes, not all zero")
    path = Path(path).expanduser()
    if path.exists() and not force:
        raise KeyFileError(f"{path} exists; --force replaces it (vehicles and ground stations "
                           "still using the old key will stop accepting each other)")
    missing = []
    parent = path.parent
    while not parent.exists():
        missing.append(parent)
        parent = parent.parent
    for d in reversed(missing):
        d.mkdir(mode=0o700)
        os.chmod(d, 0o700)  # mkdir's mode is reduced by the umask only; make it exact
    lines = ["# quadfc MAVLink 2 signing key: keep secret (mode 0600)"]
    if comment:
        lines.append(f"# {comment}")
    lines.append(key.hex())
    fd, tmp = tempfile.mkstemp(prefix=".signing-", dir=path.parent)  # created 0600
    try:
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write("\n".join(lines) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o600)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _dir_warning(path: Path) -> str | None:
    mode = stat.S_IMODE(path.parent.stat().st_mode)
    if os.name == "posix" and mode & (stat.S_IWGRP | stat.S_IWOTH):
        return (f"warning: {path.parent} is writable by other users (mode {mode:04o}): they "
                "could replace the key file")
    return None


# -- command line ------------------------------------------------------------------------
def add_parser(sub, common) -> None:
    p = sub.add_parser("signing", help="MAVLink 2 signing key: setup | show",
                       description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    ss = p.add_subparsers(dest="action", metavar="ACTION")
    setup = ss.add_parser("setup", help="generate a key file (random, or from a passphrase)")
    setup.add_argument("--key-file", type=Path, default=None,
                       help=f"where to write it (default {default_key_file()})")
    src = setup.add_mutually_exclusive_group()
    src.add_argument("--passphrase", default=None,
                     help="derive the key as SHA-256(passphrase), as MAVProxy does (visible "
                          "in the process list and shell history: prefer --passphrase-stdin)")
    src.add_argument("--passphrase-stdin", action="store_true",
                     help="read the passphrase from standard input (prompted on a terminal)")
    setup.add_argument("--force", action="store_true", help="replace an existing key file")
    setup.set_defaults(func=cmd_setup)
    show = ss.add_parser("show", help="where the key file is, its mode and fingerprint")
    show.add_argument("--key-file", type=Path, default=None,
                      help=f"key file (default ${ENV_KEY_FILE} or {default_key_file()})")
    show.set_defaults(func=cmd_show)
    p.set_defaults(func=lambda args: (p.print_help(sys.stderr), int(Exit.USAGE))[1])


def _read_passphrase() -> str:
    if sys.stdin.isatty():
        first = getpass.getpass("passphrase: ")
        if getpass.getpass("again: ") != first:
            raise KeyFileError("the passphrases differ")
        return first
    return sys.stdin.readline().rstrip("\r\n")


def cmd_setup(args) -> int:
    path = args.key_file or default_key_file()
    if args.passphrase is not None or args.passphrase_stdin:
        passphrase = args.passphrase if args.passphrase is not None else _read_passphrase()
        if len(passphrase) < 8:
            raise KeyFileError("passphrase shorter than 8 characters")
        key, how = key_from_passphrase(passphrase), "SHA-256 of a passphrase (MAVProxy's form)"
    else:
        key, how = secrets.token_bytes(KEY_LEN), "random"
    path = write_key_file(path, key, force=args.force, comment=f"key: {how}")
    print(f"signing key written: {path} (mode 0600, {how}, fingerprint {fingerprint(key)})")
    warning = _dir_warning(path)
    if warning:
        print(warning, file=sys.stderr)
    print(f"vehicle:      python -m fc --signing-key-file {path}")
    print(f"ground tools: python -m gcs_tools status --signing-key-file {path}")
    if how.startswith("SHA"):
        print("MAVProxy:     signing key <the same passphrase>")
    return int(Exit.OK)


def cmd_show(args) -> int:
    path = args.key_file or Path(os.environ.get(ENV_KEY_FILE) or default_key_file())
    key = load_key_file(path)
    mode = stat.S_IMODE(Path(path).expanduser().stat().st_mode)
    print(f"{Path(path).expanduser()}: mode {mode:04o}, fingerprint {fingerprint(key)}")
    return int(Exit.OK)
