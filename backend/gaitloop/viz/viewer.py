"""The viser 3D viewer: one server per deployment, one scene per browser client and trial.

Threads (none of them the API's event loop):

* viser's server thread serves the page and the websocket (its own asyncio loop);
* bus callbacks (on the publishing thread) only append samples to per-client queues and set a
  refresh flag — they never touch the scene;
* one worker thread (``gaitloop-viewer``) does everything else at ``frame_hz``: it reads trials
  through the :class:`~gaitloop.viz.feed.ViewerFeed`, builds ghosts and landscapes, and updates
  each client's scene.

A client chooses its trial by the websocket path ``/trial/<id>`` (the URL contract of
:mod:`gaitloop.viz.urls`) or by the GUI dropdown; without either it shows the newest running
trial. It sees nothing unless the app's session cookie came with its handshake and the feed
admits that session (:mod:`.access`; re-checked every ``auth_recheck_s``).

This module is the server's lifecycle, its callbacks and the worker loop; what it keeps per
client and trial is :mod:`.state`, and the scene is built by :mod:`.legs` (treadmill, live and
ghost legs, gait-index wheel), :mod:`.landscape_panel` (Fig. 3), :mod:`.controls` (the GUI
panel) and :mod:`.trial_ghost` (which cycle the ghost walks). Scene nodes are client-scoped
(``client.scene``) and named under ``/gaitloop``: ``live/{left,right}/{thigh,shank,foot}``,
``live/pelvis``, ``ghost/...``, ``treadmill``, ``wheel/...``,
``landscape/{surface,point,gradient,...}``.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

from gaitloop.runtime import events
from gaitloop.viz import kinematics as kin
from gaitloop.viz.access import lock_out, session_token
from gaitloop.viz.controls import PLACEMENTS, SPEEDS, build_controls, info_text, update_options
from gaitloop.viz.feed import ViewerFeed
from gaitloop.viz.landscape_panel import build_landscape
from gaitloop.viz.legs import build_body, build_wheel, render
from gaitloop.viz.state import NODE_ROOT, ClientState, TrialState
from gaitloop.viz.trial_ghost import update_ghost, wants_ghost
from gaitloop.viz.urls import trial_from_path, viewer_url, ws_path

log = logging.getLogger("gaitloop.viewer")

# NODE_ROOT, PLACEMENTS, SPEEDS, viewer_url and ws_path are re-exported from the modules above
__all__ = ["NODE_ROOT", "PLACEMENTS", "SPEEDS", "TrialViewer", "viewer_url", "ws_path"]

_LIST_EVERY_S = 3.0
_GHOST_RETRY_S = 1.0  # an external trial's ghost waits for a measured cycle
_REFRESH_EVERY_S = 5.0  # fallback re-read of each trial (a lost wake-up delays, never loses)


class TrialViewer:
    """The viewer service. ``start()`` binds ``port`` (False if another process has it).

    Args:
        feed: where trials come from (domain objects; no database access in here).
        host, port: where viser listens (port 0: any free port, for tests).
        frame_hz: scene update rate (the measurement stream is decimated to ~25 Hz).
        bus: the event bus to subscribe to (default: the process-wide bus at ``start``).
        session_cookie: name of the app's session cookie read from the websocket handshake.
        auth_recheck_s: how often an admitted client's session is checked again (s).
    """

    def __init__(self, feed: ViewerFeed, *, host: str = "0.0.0.0", port: int = 8081,
                 frame_hz: float = 25.0, bus: Any = None,
                 session_cookie: str = "gaitloop_session", auth_recheck_s: float = 30.0) -> None:
        self.feed = feed
        self.session_cookie = session_cookie
        self.auth_recheck_s = float(auth_recheck_s)
        self.host, self.requested_port = host, int(port)
        self.frame_hz = float(frame_hz)
        self._bus = bus
        self.server: Any = None
        self._clients: dict[int, ClientState] = {}
        self._trials: dict[int, TrialState] = {}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._live: list = []
        self._listed_at = 0.0
        self._starter: threading.Thread | None = None
        self.error: BaseException | None = None

    # --- lifecycle ------------------------------------------------------------------------
    @property
    def port(self) -> int:
        return int(self.server.get_port()) if self.server is not None else self.requested_port

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> bool:
        """Bind the port and start serving (blocks ≈ 2 s for viser's import on first use).

        Returns False when the port is taken: viser would move on to the next free port, but a
        deployment has one viewer, so another worker already serves it.
        """
        import viser


        if self._bus is None:
            self._bus = events.get_bus()
        server = viser.ViserServer(host=self.host, port=self.requested_port, label="gaitloop 3D",
                                   verbose=False)
        if self.requested_port and server.get_port() != self.requested_port:
            server.stop()
            log.warning("viewer port %s is taken (another worker serves the viewer); "
                        "not starting a second one", self.requested_port)
            return False
        try:
            server.gui.configure_theme(control_width="medium", show_logo=False,
                                       show_share_button=False)
            server.gui.main_panel.dock_right()
            cam = server.initial_camera
            cam.position = (0.3, -2.15, 1.25)
            cam.look_at = (0.3, 0.0, 0.55)
            cam.up = (0.0, 0.0, 1.0)
            server.on_client_connect(self._on_connect)
            server.on_client_disconnect(self._on_disconnect)
        except BaseException:
            server.stop()
            raise
        with self._lock:
            if self._stop.is_set():  # closed while starting
                server.stop()
                return False
            self.server = server
            self._thread = threading.Thread(target=self._run, name="gaitloop-viewer",
                                            daemon=True)
            self._thread.start()
        log.info("3D viewer on port %s", self.port)
        return True

    def start_background(self) -> None:
        """:meth:`start` on a thread, so that the app's start-up never waits for the viewer."""

        def run() -> None:
            try:
                self.start()
            except Exception as exc:  # the API keeps running without a viewer
                self.error = exc
                log.exception("the 3D viewer did not start")

        self._starter = threading.Thread(target=run, name="gaitloop-viewer-start", daemon=True)
        self._starter.start()

    def wait_started(self, timeout: float = 30.0) -> bool:
        """True once serving (for tests and health checks)."""
        if self._starter is not None:
            self._starter.join(timeout)
        return self.server is not None

    def close(self) -> None:
        self._stop.set()
        if self._starter is not None:
            self._starter.join(timeout=10.0)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        with self._lock:
            trials = list(self._trials.values())
            self._trials.clear()
            self._clients.clear()
        for t in trials:
            self._unsubscribe(t)
        if self.server is not None:
            try:
                self.server.stop()
            except Exception:  # already stopped
                log.debug("viser stop failed", exc_info=True)
            self.server = None

    # --- viser callbacks (viser's threads): record, never render ----------------------------
    def _on_connect(self, client: Any) -> None:
        requested, token = None, None
        try:  # the handshake the page connected with: path (gaitloop.viz.urls) and cookie
            conn = self.server._websock_server._live_connections.get(client.client_id)
            if conn is not None:
                requested = trial_from_path(conn.request.path)
                token = session_token(conn.request.headers, self.session_cookie)
        except Exception:  # no token: the client is locked out, never let in by accident
            log.debug("could not read the websocket handshake", exc_info=True)
        with self._lock:
            self._clients[client.client_id] = ClientState(client, requested=requested,
                                                          token=token)

    def _on_disconnect(self, client: Any) -> None:
        with self._lock:
            cv = self._clients.pop(client.client_id, None)
            if cv is not None and cv.trial_id is not None:
                self._detach(cv)

    # --- bus (publisher threads) -------------------------------------------------------------
    def _subscribe(self, t: TrialState) -> None:

        def on_event(item: Any) -> None:
            if isinstance(item, events.Wake):
                t.dirty = True
                return
            if item.kind != "measurement":
                return
            p = item.payload
            try:
                rows = list(zip(p["gait_index"], p["hip_angle_left"], p["knee_angle_left"],
                                p["hip_angle_right"], p["knee_angle_right"], strict=True))
                rate = float(p.get("rate_hz") or 25.0)
            except (KeyError, TypeError, ValueError):
                return
            with t.lock:
                t.recent.extend(rows)
                for cv in t.clients:
                    cv.rate = rate
                    cv.queue.extend(rows)

        t.sub = events.CallbackSubscription([events.trial_stream(t.trial_id)], on_event)
        self._bus.registry.add(t.sub)

    def _unsubscribe(self, t: TrialState) -> None:
        if t.sub is not None:
            self._bus.registry.remove(t.sub)
            t.sub = None

    def _attach(self, cv: ClientState, trial_id: int) -> None:
        with self._lock:
            t = self._trials.get(trial_id)
            if t is None:
                t = self._trials[trial_id] = TrialState(trial_id)
                self._subscribe(t)
            with t.lock:
                t.clients.add(cv)
            cv.trial_id = trial_id
            cv.queue.clear()

    def _detach(self, cv: ClientState) -> None:
        t = self._trials.get(cv.trial_id) if cv.trial_id is not None else None
        cv.trial_id = None
        if t is None:
            return
        with t.lock:
            t.clients.discard(cv)
            empty = not t.clients
        if empty:
            self._trials.pop(t.trial_id, None)
            self._unsubscribe(t)

    # --- worker ------------------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.frame_hz
        last = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            dt, last = now - last, now
            try:
                self._tick(dt, now)
            except Exception as exc:  # keep serving; the log says what broke
                self.error = exc
                log.exception("viewer frame failed")
            self._stop.wait(max(0.0, period - (time.monotonic() - now)))

    def _admitted(self, clients: list[ClientState], now: float) -> list[ClientState]:
        """The clients whose sign-in admits them; newly refused ones are locked out."""
        out = []
        for cv in clients:
            if cv.allowed is None or (cv.allowed and now - cv.checked_at > self.auth_recheck_s):
                try:
                    ok = bool(self.feed.may_watch(cv.token))
                except Exception:  # cannot check now: keep the last verdict, refuse a new one
                    log.exception("viewer sign-in check failed")
                    ok = bool(cv.allowed)
                cv.checked_at = now
                if not ok and cv.allowed is not False:
                    with self._lock:
                        if cv.trial_id is not None:
                            self._detach(cv)
                        cv.requested = None
                    lock_out(cv)
                cv.allowed = ok
            if cv.allowed:
                out.append(cv)
        return out

    def _tick(self, dt: float, now: float) -> None:
        with self._lock:
            clients = list(self._clients.values())
        clients = self._admitted(clients, now)
        if not clients:
            return
        if now - self._listed_at > _LIST_EVERY_S or any(not c.ready for c in clients):
            self._live = self.feed.live_trials()
            self._listed_at = now
        for cv in clients:
            if not cv.ready:
                self._setup_client(cv)
            if cv.requested is not None and cv.requested != cv.trial_id:
                with self._lock:
                    if cv.trial_id is not None:
                        self._detach(cv)
                    self._attach(cv, cv.requested)
            elif cv.trial_id is None and cv.requested is None and self._live:
                with self._lock:
                    self._attach(cv, self._live[0].trial_id)
        with self._lock:
            trials = list(self._trials.values())
        for t in trials:
            if t.dirty or now - t.refreshed_at > _REFRESH_EVERY_S:
                self._refresh(t, now)
            elif wants_ghost(t) and now - t.ghost_tried > _GHOST_RETRY_S:
                update_ghost(t, now)
        for cv in clients:
            update_options(cv, self._live, self._trials)
            t = self._trials.get(cv.trial_id) if cv.trial_id is not None else None
            self._update_trial_scene(cv, t)
            cv.advance(dt)
            render(cv, t)

    # --- data ---------------------------------------------------------------------------------
    def _refresh(self, t: TrialState, now: float) -> None:
        t.dirty = False
        t.refreshed_at = now
        t.view = self.feed.trial(t.trial_id)
        update_ghost(t, now)

    # --- scene --------------------------------------------------------------------------------
    @staticmethod
    def _setup_client(cv: ClientState) -> None:
        cv.ready = True
        build_wheel(cv)
        build_controls(cv)

    @staticmethod
    def _update_trial_scene(cv: ClientState, t: TrialState | None) -> None:
        """Rebuild what changed for the client: the body (height), the info text, the landscape
        (trial view or phase)."""
        view = t.view if t is not None else None
        height = view.height_m if view is not None else 1.72
        if cv.body_key != height:
            build_body(cv, kin.Segments.from_height(height))
            cv.body_key = height
            cv.ghost_key = None
        info_key = (id(view), id(t.ghost) if t else None, cv.show_ghost)
        if info_key != cv.info_key:
            cv.info_key = info_key
            cv.gui["info"].content = info_text(view, t.ghost if t else None, cv)
        lkey = (id(view), cv.phase)
        if lkey != cv.landscape_key:
            cv.landscape_key = lkey
            build_landscape(cv, view)

    # --- introspection (tests, health) --------------------------------------------------------
    def client_trials(self) -> dict[int, int | None]:
        """client id → trial shown."""
        with self._lock:
            return {cid: cv.trial_id for cid, cv in self._clients.items()}

    def client_access(self) -> dict[int, bool | None]:
        """client id → admitted (None: not checked yet)."""
        with self._lock:
            return {cid: cv.allowed for cid, cv in self._clients.items()}

    def node_names(self, client_id: int) -> list[str]:
        with self._lock:
            cv = self._clients.get(client_id)
        if cv is None:
            return []
        return sorted(getattr(h, "name", "") for h in cv.handles.values() if hasattr(h, "name"))
