"""Failed logins slow down the next ones: per client address and per operator name.

The first ``FREE_FAILURES`` failures of a key (an address, or a name from any address) cost
nothing; after that the key must wait ``FIRST_DELAY_S`` after its last failure, doubling with
each further failure up to ``MAX_DELAY_S``. A login asked too early is answered at once (429,
``Retry-After``) without looking at its password, so a guesser gets no more tries than the
delays allow; a success clears its address and name. A key forgets its failures
``FORGET_AFTER_S`` after its last one. The cap on the delay is also the most a guesser can
hold back a rightful operator's login by failing under their name (a logged-in page is not
affected). Time is the clock given (``now_s``, seconds). Runs on the web thread; no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

FREE_FAILURES = 5
FIRST_DELAY_S = 1.0
MAX_DELAY_S = 60.0
FORGET_AFTER_S = 3600.0
MAX_KEYS = 10_000
"""Keys kept at most (the oldest forgotten first): many addresses cannot grow memory."""


@dataclass
class _Failures:
    count: int
    last_s: float


class LoginThrottle:
    def __init__(self, now_s: Callable[[], float]) -> None:
        self.now_s = now_s
        self._failures: dict[str, _Failures] = {}

    @staticmethod
    def _keys(address: str, name: str) -> tuple[str, str]:
        return f"address {address}", f"name {name}"

    def wait_s(self, address: str, name: str) -> float:
        """How long this login must wait before it may be tried (0: now)."""
        now_s = self.now_s()
        return max(self._wait_s(key, now_s) for key in self._keys(address, name))

    def failed(self, address: str, name: str) -> None:
        now_s = self.now_s()
        for key in self._keys(address, name):
            known = self._failures.pop(key, None)  # re-inserted: the dict stays oldest-first
            count = 0 if known is None or now_s - known.last_s > FORGET_AFTER_S else known.count
            self._failures[key] = _Failures(count + 1, now_s)
        while len(self._failures) > MAX_KEYS:
            del self._failures[next(iter(self._failures))]

    def succeeded(self, address: str, name: str) -> None:
        for key in self._keys(address, name):
            self._failures.pop(key, None)

    def _wait_s(self, key: str, now_s: float) -> float:
        known = self._failures.get(key)
        if known is None or known.count < FREE_FAILURES:
            return 0.0
        delay_s = min(MAX_DELAY_S, FIRST_DELAY_S * 2.0 ** (known.count - FREE_FAILURES))
        if now_s - known.last_s > FORGET_AFTER_S:
            return 0.0
        return max(0.0, known.last_s + delay_s - now_s)


def retry_after_header(wait_s: float) -> str:
    """``Retry-After`` is whole seconds: rounded up, so a client that obeys it is let in."""
    return str(max(1, math.ceil(wait_s)))
