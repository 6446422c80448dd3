"""The 3D viewer: its URL route, its database feed, and a live viser server seen by a client.

The viewer test connects a websocket client the way viser's page does (version subprotocol,
path ``/trial/<id>``, a first camera message), decodes the scene messages it receives and finds
the trial's nodes; measurement events on the bus animate the legs.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator

import msgspec
import numpy as np
import pytest
import zstandard
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.api.viewer_feed import DbViewerFeed
from gaitloop.db.models import ModelVersion, Recording, TrialStep
from gaitloop.runtime import events
from gaitloop.viz.demo import DemoFeed, demo_model, measurement_payload
from gaitloop.viz.viewer import TrialViewer, viewer_url
from tests.api.conftest import API, new_subject
from tests.conftest import free_port

# --- the event-bus helper --------------------------------------------------------------------


def test_callback_subscribers_get_wakes_and_ephemeral_events(
    db_session_factory: sessionmaker[Session],
) -> None:
    bus = events.InProcessBus()
    previous = events.configure_bus(bus)
    got: list[object] = []
    try:
        sub = events.subscribe_callback([events.trial_stream(5)], got.append)
        bad = events.subscribe_callback([events.trial_stream(5)], lambda item: 1 / 0)
        events.publish_ephemeral(events.trial_stream(5), "measurement", {"gait_index": [1.0]})
        events.publish_ephemeral(events.trial_stream(6), "measurement", {})  # other stream
        with db_session_factory() as db:
            events.publish(db, events.trial_stream(5), "recommendation", {"step": 0})
            assert len(got) == 1  # the wake-up waits for the commit
            db.commit()
        # the committed event arrives whole; to a subscriber that re-reads the table it is a Wake
        assert [type(i).__name__ for i in got] == ["Ephemeral", "Persisted"]
        assert isinstance(got[1], events.Wake)
        assert (got[1].kind, got[1].payload) == ("recommendation", {"step": 0})  # type: ignore[attr-defined]
        assert json.loads(got[1].data) == {"step": 0}  # type: ignore[attr-defined]
        assert got[0].payload == {"gait_index": [1.0]}  # type: ignore[attr-defined]
        bus.registry.remove(sub)
        bus.registry.remove(bad)
        events.publish_ephemeral(events.trial_stream(5), "measurement", {})
        assert len(got) == 2 and len(bus.registry) == 0
    finally:
        events.configure_bus(previous)


# --- route and feed ----------------------------------------------------------------------------


@pytest.fixture
def active_model(db_session_factory: sessionmaker[Session]) -> int:
    model, _ = demo_model()
    with db_session_factory() as db:
        row = ModelVersion(version=900, status="ready", active=True,
                           parameters=model.to_dict(), hyperparameters=model.hyper.to_dict())
        db.add(row)
        db.commit()
        return row.id


def _start_trial(client: TestClient, height_cm: float = 181) -> int:
    subject = new_subject(client, height_cm=height_cm)
    settings = {"hip_rom": 41.0, "hip_offset": 3.0, "knee_rom": 50.0, "knee_offset": 2.0,
                "speed": 2.0, "orthosis_speed": 0.6, "bws": 25.0}
    res = client.post(f"{API}/trials", json={"subject_id": subject["id"], "device": "external",
                                             "initial_settings": settings})
    assert res.status_code == 201, res.text
    return int(res.json()["id"])


def test_viewer_route_gives_the_iframe_url(
    client_as: Callable[[str], TestClient], anon: TestClient, active_model: int
) -> None:
    clin = client_as("clinician")
    tid = _start_trial(clin)
    res = clin.get(f"{API}/trials/{tid}/viewer")
    assert res.status_code == 200, res.text
    body = res.json()
    port = clin.app.state.settings.viewer_port  # type: ignore[attr-defined]
    assert body == {
        "enabled": True,
        "url": f"http://testserver:{port}/?websocket=ws%3A%2F%2Ftestserver%3A{port}%2Ftrial%2F{tid}",
        "trial_id": tid, "port": port, "websocket_path": f"/trial/{tid}",
    }
    assert viewer_url("testserver", port, tid) == body["url"]
    assert client_as("therapist").get(f"{API}/trials/{tid}/viewer").status_code == 200
    assert clin.get(f"{API}/trials/99999/viewer").json()["error"]["code"] == "not_found"
    assert anon.get(f"{API}/trials/{tid}/viewer").status_code == 401


def test_db_feed_hands_over_domain_objects(
    client_as: Callable[[str], TestClient], db_session_factory: sessionmaker[Session],
    active_model: int,
) -> None:
    clin = client_as("clinician")
    tid = _start_trial(clin, height_cm=181)
    feed = DbViewerFeed(db_session_factory)
    assert tid in [s.trial_id for s in feed.live_trials()]
    view = feed.trial(tid)
    assert view is not None and view.device == "external" and view.body is None
    assert view.height_m == pytest.approx(1.81) and view.state == "running"
    assert view.model is not None and view.model_version == 900
    assert view.features is None and view.recommendation is None
    assert feed.trial(99999) is None
    # a measurement and its recommendation arrive
    model, features = demo_model()
    from gaitloop.core.settings import as_array
    from gaitloop.formats.feature_json import _matrix_to_dict

    rec = model.recommend(features, as_array(view.settings)).to_dict()
    with db_session_factory() as db:
        step = db.query(TrialStep).filter_by(trial_id=tid, index=0).one()
        db.add(Recording(condition_id=step.condition_id, source="device", sample_rate=100.0,
                         n_samples=0, channels=[], data=b"", sha256="0" * 64,
                         features={"mean": _matrix_to_dict(features)}))
        step.recommendation = rec
        db.commit()
    view = feed.trial(tid)
    assert view is not None
    np.testing.assert_allclose(view.features, features)
    assert view.recommendation == rec


# --- the viewer itself -------------------------------------------------------------------------


def _decode(frame: bytes) -> list[dict]:
    """viser's server → client frame: sizes, zstd-compressed msgpack, raw buffers."""
    n_inner = int.from_bytes(frame[:8], "little")
    n_comp = int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + n_comp],
                                                    max_output_size=n_inner)
    return list(msgspec.msgpack.decode(inner)["messages"])


def _camera_message() -> bytes:
    from viser import _messages

    msg = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, -3.0, 1.0), fov=1.0, near=0.01, far=100.0,
        image_height=600, image_width=800, look_at=(0.0, 0.0, 0.6), up_direction=(0.0, 0.0, 1.0))
    return msgspec.msgpack.encode(msg.as_serializable_dict())


class _Socket:
    """A websocket client speaking viser's protocol; collects the messages it receives."""

    def __init__(self, port: int, path: str, cookie: str | None = None) -> None:
        import viser
        from websockets.sync.client import connect

        self.ws = connect(f"ws://127.0.0.1:{port}{path}",
                          subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                          additional_headers={"Cookie": cookie} if cookie else None)
        self.ws.send(_camera_message())
        self.messages: list[dict] = []

    def collect(self, until: Callable[[list[dict]], bool], timeout_s: float = 15.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not until(self.messages):
            try:
                frame = self.ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(frame, bytes):
                self.messages += _decode(frame)

    def names(self) -> set[str]:
        return {m["name"] for m in self.messages if isinstance(m.get("name"), str)}

    def close(self) -> None:
        self.ws.close()


@pytest.fixture
def viewer() -> Iterator[tuple[TrialViewer, events.InProcessBus, DemoFeed]]:
    bus = events.InProcessBus()
    feed = DemoFeed(trial_id=7, device="external", height_m=1.8)
    v = TrialViewer(feed, host="127.0.0.1", port=free_port(), bus=bus, frame_hz=50)
    assert v.start()
    try:
        yield v, bus, feed
    finally:
        v.close()
        assert not v.running and len(bus.registry) == 0


def _walk(bus: events.InProcessBus, trial_id: int, feed: DemoFeed, seconds: float) -> None:
    from gaitloop.sim.plant import VirtualLokomat

    plant = VirtualLokomat(feed.body, [feed.views[trial_id].settings[k] for k in (
        "hip_rom", "hip_offset", "knee_rom", "knee_offset", "speed", "orthosis_speed", "bws")],
        seed=1, start_steady=True)
    for _ in range(int(seconds / 0.5)):
        block = plant.advance(100)
        bus.send_ephemeral(events.trial_stream(trial_id), "measurement",
                           measurement_payload(block.channels, 200.0))


EXPECTED = {f"/gaitloop/{layer}/{side}/{part}" for layer in ("live", "ghost")
            for side in ("left", "right") for part in ("thigh", "shank", "foot", "hip", "knee",
                                                       "ankle")} | {
    "/gaitloop/live/pelvis", "/gaitloop/ghost/pelvis", "/gaitloop/treadmill",
    "/gaitloop/wheel/ring", "/gaitloop/landscape/surface", "/gaitloop/landscape/point",
    "/gaitloop/landscape/gradient", "/gaitloop/landscape/level0_base"}


def test_a_client_gets_the_trial_scene_and_the_legs_move(viewer) -> None:  # type: ignore[no-untyped-def]
    v, bus, feed = viewer
    sock = _Socket(v.port, "/trial/7")
    try:
        sock.collect(lambda m: EXPECTED <= {x.get("name") for x in m})
        assert EXPECTED - sock.names() == set()
        assert list(v.client_trials().values()) == [7]
        assert len(bus.registry) == 1  # one subscription for the trial's stream
        cid = next(iter(v.client_trials()))
        assert "/gaitloop/live/right/thigh" in v.node_names(cid)
        # live samples animate the legs; the ghost appears once a measured cycle exists
        _walk(bus, 7, feed, seconds=4.0)
        t = v._trials[7]
        deadline = time.monotonic() + 10
        while t.ghost is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert t.ghost is not None and t.ghost.source == "steady-state model"
        sock.messages.clear()

        def moved(msgs: list[dict]) -> bool:
            return any(m.get("name") == "/gaitloop/ghost/right/thigh" and m.get("type") ==
                       "SetSceneNodeVisibilityMessage" and m.get("visible") for m in msgs) and \
                any(m.get("name") == "/gaitloop/live/right/shank" for m in msgs)

        sock.collect(moved)
        assert moved(sock.messages), sorted({m["type"] for m in sock.messages})
        # a persisted event (wake-up) makes the viewer re-read the trial
        calls = feed.calls
        bus.registry.dispatch(events.Wake(events.trial_stream(7)))
        deadline = time.monotonic() + 5
        while feed.calls == calls and time.monotonic() < deadline:
            time.sleep(0.02)
        assert feed.calls > calls
    finally:
        sock.close()
    deadline = time.monotonic() + 5
    while v.client_trials() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert v.client_trials() == {} and len(bus.registry) == 0


def test_without_a_path_the_newest_running_trial_is_shown(viewer) -> None:  # type: ignore[no-untyped-def]
    v = viewer[0]
    sock = _Socket(v.port, "/")
    try:
        sock.collect(lambda m: "/gaitloop/landscape/surface" in {x.get("name") for x in m})
        assert list(v.client_trials().values()) == [7]
    finally:
        sock.close()


def test_one_viewer_per_port(viewer) -> None:  # type: ignore[no-untyped-def]
    v, _, feed = viewer
    second = TrialViewer(feed, host="127.0.0.1", port=v.port)
    assert second.start() is False and second.server is None
    second.close()


def test_the_app_starts_and_stops_the_viewer(api_app) -> None:  # type: ignore[no-untyped-def]
    import socket

    port = free_port()
    api_app.state.settings = api_app.state.settings.model_copy(update={"viewer_port": port})
    with TestClient(api_app):
        viewer = api_app.state.viewer  # started in the background: the app did not wait
        assert viewer is not None and viewer.wait_started(30)
        assert viewer.port == port and viewer.running
    assert api_app.state.viewer is None and not viewer.running
    with socket.socket() as s:  # the port is free again
        s.bind(("127.0.0.1", port))
    disabled = api_app.state.settings.model_copy(update={"viewer_enabled": False})
    api_app.state.settings = disabled
    with TestClient(api_app):
        assert api_app.state.viewer is None


# --- who may watch ---------------------------------------------------------------------------


def _texts(messages: list[dict]) -> str:
    """The markdown the client was sent (GUI markdown elements and their updates)."""
    parts = []
    for m in messages:
        for key in ("props", "updates"):
            if isinstance(m.get(key), dict) and "_markdown" in m[key]:
                parts.append(str(m[key]["_markdown"]))
    return " ".join(parts)


def _wait(pred: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not pred() and time.monotonic() < deadline:
        time.sleep(0.05)
    return pred()


def test_a_client_without_a_sign_in_sees_no_trial() -> None:
    from gaitloop.viz.access import LOCKED_TEXT

    bus = events.InProcessBus()
    feed = DemoFeed(trial_id=7, device="external", height_m=1.8)
    feed.required_token = "tok-ok"
    v = TrialViewer(feed, host="127.0.0.1", port=free_port(), bus=bus, frame_hz=50,
                    auth_recheck_s=0.3)
    assert v.start()
    socks: list[_Socket] = []
    try:
        anon_sock = _Socket(v.port, "/trial/7")
        wrong = _Socket(v.port, "/trial/7", cookie="gaitloop_session=tok-bad; other=1")
        admitted = _Socket(v.port, "/trial/7", cookie="theme=dark; gaitloop_session=tok-ok")
        socks = [anon_sock, wrong, admitted]
        admitted.collect(lambda m: EXPECTED <= {x.get("name") for x in m})
        assert EXPECTED <= admitted.names()
        for sock in (anon_sock, wrong):
            sock.collect(lambda m: "sign in to gaitloop" in _texts(m), timeout_s=10)
            assert LOCKED_TEXT in _texts(sock.messages)
            assert not {n for n in sock.names() if n.startswith("/gaitloop")}
        access = v.client_access()
        assert sorted(access.values(), key=str) == [False, False, True]
        assert sorted(v.client_trials().values(), key=str) == [7, None, None]
        _walk(bus, 7, feed, seconds=1.0)  # the stream reaches the admitted client only
        assert len(bus.registry) == 1
        # the session ends (sign-out, expiry): the next re-check locks the client out
        feed.required_token = "tok-new"
        assert _wait(lambda: not any(v.client_access().values()))
        assert _wait(lambda: set(v.client_trials().values()) == {None})
        assert _wait(lambda: len(bus.registry) == 0)
        admitted.collect(lambda m: "sign in to gaitloop" in _texts(m), timeout_s=10)
        assert LOCKED_TEXT in _texts(admitted.messages)
    finally:
        for sock in socks:
            sock.close()
        v.close()


def test_the_db_feed_admits_signed_in_readers_of_trials(
    client_as: Callable[[str], TestClient], anon: TestClient,
    db_session_factory: sessionmaker[Session],
) -> None:
    feed = DbViewerFeed(db_session_factory)
    tokens = {role: client_as(role).cookies.get("gaitloop_session")
              for role in ("clinician", "therapist", "researcher", "admin")}
    assert all(tokens.values())
    assert {role: feed.may_watch(tok) for role, tok in tokens.items()} == {
        "clinician": True, "therapist": True, "researcher": True, "admin": False}
    assert feed.may_watch(None) is False and feed.may_watch("") is False
    assert feed.may_watch("not-a-session") is False
    clin = client_as("clinician")
    token = clin.cookies.get("gaitloop_session")
    assert feed.may_watch(token) is True
    assert clin.post(f"{API}/auth/logout").status_code == 204
    assert feed.may_watch(token) is False  # a revoked session no longer watches
