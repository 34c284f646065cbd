"""How the ground station signs its commands: the team key from ``--key`` (required unless
``--no-auth``), the counter from ``--counter-file`` (default: the key file's name plus
``.counter``), and the sender address its radio reports (``MY``)."""

from __future__ import annotations

import argparse
import os

from agc.firmware.drivers.xbee_radio import XBeeRadio
from agc.firmware.durable_file import BackgroundWriter
from agc.firmware.security import SecurityError, SendCounter, load_keys, refuse_simulation_keys
from agc.link import auth


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--key", metavar="FILE",
                   help="the team key file (agc-gs keygen): every command is authenticated")
    p.add_argument("--counter-file", metavar="FILE",
                   help="where the command counter is kept across restarts "
                        "(default: the key file + .counter)")
    p.add_argument("--no-auth", action="store_true",
                   help="send unauthenticated commands (only robots with [security] "
                        "authenticate = false obey them)")


def team_keys(args, clock_spec: str = "wall") -> list[auth.TeamKey]:
    """Every key of ``--key`` (none with ``--no-auth``): the first signs the commands, any
    checks the robots' telemetry. Read before any port is opened. Raises SecurityError (one
    line) when it is missing or bad, or a simulation-only key off the lockstep clock."""
    if args.no_auth:
        return []
    if not args.key:
        raise SecurityError("no team key: give --key FILE (agc-gs keygen makes one), or "
                            "--no-auth for robots that accept unauthenticated commands")
    keys = load_keys(args.key)
    refuse_simulation_keys(keys, args.key, clock_spec)
    return keys


def team_key(args, clock_spec: str = "wall") -> auth.TeamKey | None:
    """The key to sign with (None with ``--no-auth``): ``team_keys``' first."""
    keys = team_keys(args, clock_spec)
    return keys[0] if keys else None


def counters(key: auth.TeamKey | None, args) -> SendCounter | None:
    """The command counter file of ``args`` (None without a key), read before any port is
    opened. Raises SecurityError (one line) for a bad counter file (the robots' own counter,
    ``agc.firmware.security.SendCounter``: a block reserved on disk before any is used)."""
    if key is None:
        return None
    return SendCounter(args.counter_file or f"{args.key}.counter",
                       writer=BackgroundWriter("send-counter"))


def sealer(key: auth.TeamKey | None, counters: SendCounter | None, radio: XBeeRadio):
    """The radio's sealer (None without a key), counting with ``counters``."""
    if key is None or counters is None:
        return None
    sender = radio.addr16 if radio.addr16 is not None else 0

    def seal(message) -> bytes:
        return auth.seal(key, sender, counters.next(), message)

    return seal


def write_new_key(path: str, key_id: int) -> auth.TeamKey:
    """A fresh random key, in a file only its owner can read; never overwrites."""
    key = auth.TeamKey(key_id, os.urandom(auth.KEY_BYTES))
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise SecurityError(f"{path} exists: a key is never overwritten (rotate with a new "
                            f"file and key id)") from None
    except OSError as exc:
        raise SecurityError(f"{path}: {exc.strerror}") from None
    with os.fdopen(fd, "w") as f:
        f.write(auth.format_key(key))
    return key
