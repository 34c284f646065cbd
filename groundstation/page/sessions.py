"""Logged-in operators: a random session id (the cookie) and a CSRF token for each.

Sessions live in memory (a restarted station logs everyone out) and end after
``SESSION_IDLE_TIMEOUT_S`` without a request. An open page's WebSocket counts as use
(``web.py`` looks its session up with every push), so a watched page stays logged in and its
emergency stop stays one click away; closing it starts the idle count. Time is the clock
given (``now_s``, seconds), so tests step it. Runs on the web thread only; no I/O.
"""

from __future__ import annotations

import hmac
import secrets
from collections.abc import Callable
from dataclasses import dataclass

SESSION_IDLE_TIMEOUT_S = 30 * 60.0
MAX_SESSIONS = 256
"""More logins than this end the least recently used session (a flood cannot grow memory)."""
TOKEN_BYTES = 32


@dataclass
class Session:
    session_id: str
    operator: str
    csrf_token: str
    last_used_s: float


class Sessions:
    def __init__(self, now_s: Callable[[], float],
                 idle_timeout_s: float = SESSION_IDLE_TIMEOUT_S) -> None:
        self.now_s, self.idle_timeout_s = now_s, idle_timeout_s
        self._by_id: dict[str, Session] = {}

    def start(self, operator: str) -> Session:
        self._expire()
        while len(self._by_id) >= MAX_SESSIONS:
            oldest = min(self._by_id.values(), key=lambda s: s.last_used_s)
            del self._by_id[oldest.session_id]
        session = Session(secrets.token_urlsafe(TOKEN_BYTES), operator,
                          secrets.token_urlsafe(TOKEN_BYTES), self.now_s())
        self._by_id[session.session_id] = session
        return session

    def use(self, session_id: str | None) -> Session | None:
        """The live session with that id, its idle time restarted; None if none."""
        session = self._by_id.get(session_id or "")
        if session is None:
            return None
        now_s = self.now_s()
        if now_s - session.last_used_s > self.idle_timeout_s:
            del self._by_id[session.session_id]
            return None
        session.last_used_s = now_s
        return session

    def end(self, session_id: str) -> None:
        self._by_id.pop(session_id, None)

    def _expire(self) -> None:
        now_s = self.now_s()
        for session in [s for s in self._by_id.values()
                        if now_s - s.last_used_s > self.idle_timeout_s]:
            del self._by_id[session.session_id]


def csrf_ok(session: Session, given: str | None) -> bool:
    return given is not None and hmac.compare_digest(session.csrf_token.encode(),
                                                     given.encode("utf-8", "replace"))
