"""Who may watch: the viewer admits a browser client only with a valid gaitloop sign-in.

viser has no sign-in of its own. The app's session cookie (``gaitloop_session``, HttpOnly,
``Path=/``) is scoped to the host, not the port, so the browser sends it with the viewer's
websocket handshake too (the iframe in the clinician view is same-site with the app). The viewer
reads it from the handshake and asks its feed whether that session may watch live trials; the
feed (:meth:`gaitloop.viz.feed.ViewerFeed.may_watch`) checks it against the database, so a
sign-out or an expired session locks the client out at the next re-check.

A client that is not admitted gets a message and nothing else: no trial list, no scene, no
measurement stream.
"""

from __future__ import annotations

from http.cookies import CookieError, SimpleCookie
from typing import Any

from gaitloop.viz.state import ClientState, remove_nodes

__all__ = ["LOCKED_TEXT", "lock_out", "session_token"]

LOCKED_TEXT = (
    "**gaitloop 3D** — sign in to gaitloop in this browser to see live trials, then reload. "
    "The viewer shows trials to signed-in clinicians, therapists and researchers only."
)


def session_token(headers: Any, cookie_name: str) -> str | None:
    """The value of cookie ``cookie_name`` in a handshake's headers (``Cookie``), or None."""
    values = headers.get_all("Cookie") if hasattr(headers, "get_all") else [headers.get("Cookie")]
    for raw in values:
        if not raw:
            continue
        jar: SimpleCookie = SimpleCookie()
        try:
            jar.load(raw)
        except CookieError:
            continue
        if cookie_name in jar and jar[cookie_name].value:
            return jar[cookie_name].value
    return None


def lock_out(cv: ClientState) -> None:
    """Remove everything the client was shown and leave only :data:`LOCKED_TEXT`.

    Runs on the viewer's worker thread, after the client is detached from its trial.
    """
    remove_nodes(cv, ("",))
    for handle in cv.gui.values():
        if hasattr(handle, "remove"):
            handle.remove()
    cv.gui.clear()
    cv.gui["locked"] = cv.client.gui.add_markdown(LOCKED_TEXT)
    cv.ready = True
