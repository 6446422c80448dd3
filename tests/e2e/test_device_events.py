"""The documented robot-adapter protocol can be followed with a device token (issue 22, item 9):
``GET /devices/{trial_id}/events`` tells the adapter the trial's settings, then each
``settings_applied`` and the end, and nothing of ratings or answers; browser users' streams stay
closed to devices. A real server on SQLite."""

from __future__ import annotations

import time

import httpx
import pytest

from tests.conftest import LiveServer, signed_in
from tests.sse_client import iter_sse

pytestmark = pytest.mark.slow

API = "/api/v1"
SETTINGS = {"hip_rom": 41, "hip_offset": 3, "knee_rom": 56, "knee_offset": 3, "speed": 2.0,
            "orthosis_speed": 0.55, "bws": 25}


@pytest.fixture(scope="module")
def server(seeded_server: LiveServer) -> LiveServer:
    return seeded_server


def _read(client: httpx.Client, url: str, until: str, last_event_id: str | None = None,
          timeout_s: float = 20.0) -> list:
    got = []
    deadline = time.monotonic() + timeout_s
    headers = {"Accept": "text/event-stream"}
    if last_event_id is not None:
        headers["Last-Event-ID"] = last_event_id
    with client.stream("GET", url, headers=headers, timeout=timeout_s) as res:
        assert res.status_code == 200, res.read()
        for ev in iter_sse(res):
            if ev.event != "comment":
                got.append(ev)
            if ev.event == until or time.monotonic() > deadline:
                break
    return got


def test_a_robot_adapter_watches_its_trial_with_a_device_token(server: LiveServer) -> None:
    admin = signed_in(server, "admin")
    token = admin.post(f"{API}/service-tokens", json={"name": f"robot-{time.monotonic_ns()}"}
                       ).json()["token"]
    robot = httpx.Client(base_url=server.url, timeout=30,
                         headers={"Authorization": f"Bearer {token}"})
    clin = signed_in(server, "clinician")
    res = clin.post(f"{API}/trials", json={"subject_id": 1, "device": "external",
                                          "initial_settings": SETTINGS})
    assert res.status_code == 201, res.text
    tid = res.json()["id"]
    url = f"{API}/devices/{tid}/events"

    first = _read(robot, url, until="state")
    assert first[-1].event == "state"
    assert first[-1].data == {"trial": tid, "state": "running", "step": 0,
                              "settings": SETTINGS | first[-1].data["settings"]}
    assert robot.get(f"{API}/trials/{tid}/events").status_code == 403  # the users' stream

    res = clin.post(f"{API}/trials/{tid}/physiological")  # an event that is no command
    assert res.status_code == 200, res.text
    res = clin.post(f"{API}/trials/{tid}/finish")
    assert res.status_code == 200, res.text
    seen = _read(robot, url, until="trial_finished", last_event_id=first[-1].id)  # reconnect
    kinds = [e.event for e in seen]
    assert kinds[-1] == "trial_finished"
    assert set(kinds) <= {"settings_applied", "trial_finished", "measurement_failed"}
    assert "physiological" not in kinds  # in the table, not a command for the robot

    # a browser user is not a device: 403
    assert clin.get(url).status_code == 403
