"""The robot's side of authenticated commands: its team key from a file, its replay state
kept across restarts, and the verifier its radio checks commands with.

The key file must be readable by its owner only (as ssh insists for its keys): a key others
can read is no secret. The replay state is a small JSON file (sender -> last accepted
counter), written atomically at most once per ``SAVE_PERIOD_S`` and at shutdown; after a
crash, commands accepted since the last save could be replayed once (``docs/security.md``).
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

from agc.firmware.errors import FirmwareError
from agc.link.auth import SIMULATION_KEY_ID, KeyFileError, TeamKey, Verifier, parse_keys

SAVE_PERIOD_S = 1.0


class SecurityError(FirmwareError, ValueError):
    """A key or replay-state file that cannot be used; one clear line."""


def load_keys(path: str | Path) -> list[TeamKey]:
    try:
        info = os.stat(path)
        text = Path(path).read_text()
    except OSError as exc:
        raise SecurityError(f"team key {path}: {exc.strerror}") from None
    if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SecurityError(f"team key {path} is readable by others: chmod 600 {path}")
    try:
        return parse_keys(text, str(path))
    except KeyFileError as exc:
        raise SecurityError(str(exc)) from None


def refuse_simulation_keys(keys: list[TeamKey], source: str, clock_spec: str) -> None:
    """A simulation-only key (id ``SIMULATION_KEY_ID``, derived from a scenario's seed, so
    anyone can make it) is good only on the harness's lockstep clock."""
    if clock_spec.startswith("lockstep") or not any(k.key_id == SIMULATION_KEY_ID
                                                    for k in keys):
        return
    raise SecurityError(f"{source}: key id {SIMULATION_KEY_ID} is a simulation-only key "
                        f"(derived from a scenario's seed: anyone can make it); refused "
                        f"outside the lockstep harness; make a real one with agc-gs keygen")


class ReplayState:
    def __init__(self, path: str | Path | None) -> None:
        self.path = Path(path) if path else None
        self._saved: dict[int, int] = {}
        self._next_save_s = 0.0

    def load(self) -> dict[int, int]:
        if self.path is None or not self.path.exists():
            return {}
        try:
            data = json.loads(self.path.read_text())
            self._saved = {int(k, 0): int(v) for k, v in data["last_counter"].items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise SecurityError(f"replay state {self.path}: unreadable ({exc}); move it "
                                f"away only if no old commands can be replayed") from None
        return dict(self._saved)

    def maybe_save(self, now_s: float, last_counter: dict[int, int], force: bool = False) -> None:
        if self.path is None or last_counter == self._saved:
            return
        if not force and now_s < self._next_save_s:
            return
        self._next_save_s = now_s + SAVE_PERIOD_S
        tmp = self.path.with_name(self.path.name + ".tmp")
        body = json.dumps({"last_counter": {f"0x{k:04X}": v for k, v in
                                            sorted(last_counter.items())}})
        with open(tmp, "w") as f:
            f.write(body)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        self._saved = dict(last_counter)


def make_verifier(keys: list[TeamKey], senders: tuple[int, ...],
                  replay: ReplayState) -> Verifier:
    return Verifier(keys, set(senders), replay.load())
