"""A Gymnasium environment over culdesac sessions (``/v1/sessions``).

``CuldesacEnv`` opens a session on a culdesac server for every ``reset()``
and drives it over the session's WebSocket, one command per ``step()``.
See ``clients/python/README.md`` and ``docs/SESSIONS.md``.
"""

from .env import CuldesacEnv, OUTCOMES, default_reward
from .session import Session, SessionError

__all__ = ["CuldesacEnv", "OUTCOMES", "default_reward", "Session", "SessionError"]
