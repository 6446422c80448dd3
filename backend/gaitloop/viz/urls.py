"""The viewer's URL contract: which page URL opens which trial.

A page connects its websocket to ``/trial/<id>``:
``http://host:port/?websocket=ws://host:port/trial/<id>`` — viser's page keeps the path but not
the query of its own URL when it connects, so the trial travels in the websocket URL.
"""

from __future__ import annotations

import re
from urllib.parse import quote

__all__ = ["trial_from_path", "viewer_url", "ws_path"]

_PATH = re.compile(r"^/trial/(\d+)/?$")


def ws_path(trial_id: int) -> str:
    """The websocket path that selects trial ``trial_id``."""
    return f"/trial/{int(trial_id)}"


def viewer_url(host: str, port: int, trial_id: int, scheme: str = "http") -> str:
    """The page URL that opens trial ``trial_id`` (see the module docstring)."""
    ws = "wss" if scheme == "https" else "ws"
    return f"{scheme}://{host}:{port}/?websocket={quote(f'{ws}://{host}:{port}{ws_path(trial_id)}', safe='')}"


def trial_from_path(path: str) -> int | None:
    """The trial id in a websocket request path (query ignored), or None without one."""
    m = _PATH.match(path.split("?")[0])
    return int(m.group(1)) if m else None
