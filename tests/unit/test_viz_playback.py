"""The viewer's per-client playback, URL contract and ghost bookkeeping (gaitloop.viz.state,
.urls, .trial_ghost) — the parts of the viewer that need no viser server."""

from __future__ import annotations

import dataclasses
from urllib.parse import parse_qs, urlsplit

import numpy as np
import pytest

from gaitloop.viz.ghost import CHANNELS, SOURCE_MODEL
from gaitloop.viz.state import LAG_KEEP_S, LAG_MAX_S, ClientState, TrialState
from gaitloop.viz.trial_ghost import update_ghost, wants_ghost
from gaitloop.viz.urls import trial_from_path, viewer_url, ws_path


def _samples(n: int) -> list[tuple[float, ...]]:
    return [(float(i), float(i), 0.0, 0.0, 0.0) for i in range(1, n + 1)]


def test_playback_plays_rate_times_speed_samples_per_second_and_carries_the_fraction() -> None:
    cv = ClientState(client=None, rate=50.0)
    cv.queue.extend(_samples(40))
    cv.advance(0.1)  # 50 Hz × 0.1 s = 5 samples
    assert cv.sample[0] == 5.0 and len(cv.queue) == 35
    cv.speed = 0.25
    cv.advance(0.1)  # 1.25 samples: one now, the quarter owed
    assert cv.sample[0] == 6.0 and cv.acc == pytest.approx(0.25)
    cv.advance(0.06)  # 0.25 + 0.75 = one more
    assert cv.sample[0] == 7.0 and cv.acc == pytest.approx(0.0, abs=1e-12)


def test_playback_far_behind_the_stream_skips_ahead_to_the_newest_samples() -> None:
    rate = 50.0
    n = int(LAG_MAX_S * rate) + 30
    cv = ClientState(client=None, rate=rate)
    cv.queue.extend(_samples(n))
    cv.advance(0.02)  # one sample after the skip
    kept = int(LAG_KEEP_S * rate)
    assert cv.sample[0] == n - kept + 1 and len(cv.queue) == kept - 1
    # an empty queue keeps the last sample (the legs stand still, they do not jump)
    cv.queue.clear()
    cv.advance(1.0)
    assert cv.sample[0] == n - kept + 1


def test_the_page_url_carries_the_trial_in_the_websocket_path() -> None:
    url = viewer_url("gait.example", 8443, 17, scheme="https")
    ws = parse_qs(urlsplit(url).query)["websocket"][0]
    assert ws == "wss://gait.example:8443" + ws_path(17)
    assert trial_from_path(urlsplit(ws).path) == 17
    assert trial_from_path("/trial/17/?x=1") == 17
    assert trial_from_path("/") is None and trial_from_path("/trial/abc") is None


@pytest.fixture(scope="module")
def external_view():  # type: ignore[no-untyped-def]
    from gaitloop.viz.demo import DemoFeed

    feed = DemoFeed(trial_id=3, device="external")
    view = feed.views[3]
    assert view.recommendation and view.recommendation.get("setting"), \
        "the demo measurement is deviated, so the model proposes a change"
    return view


def test_an_external_trial_waits_for_a_measured_cycle_then_gets_the_model_ghost(
        external_view) -> None:  # type: ignore[no-untyped-def]
    t = TrialState(3, view=external_view)
    update_ghost(t, now=1.0)
    assert t.ghost is None and t.ghost_for is None and wants_ghost(t) and t.ghost_tried == 1.0
    gi = np.linspace(0.0, 200.0, 400, endpoint=False) % 100.0  # two gait cycles
    angles = [20.0 * np.sin(2 * np.pi * (gi + k * 10) / 100.0) for k in range(len(CHANNELS))]
    t.recent.extend(zip(gi, *angles, strict=True))
    update_ghost(t, now=2.0)
    rec = external_view.recommendation
    assert t.ghost is not None and t.ghost.source == SOURCE_MODEL and not wants_ghost(t)
    assert t.ghost_for == (external_view.step_index, rec["setting"], rec["to"])
    first = t.ghost
    update_ghost(t, now=3.0)  # same recommendation: the ghost is kept, not rebuilt
    assert t.ghost is first
    # a stop (or no recommendation) removes the ghost and wants none
    t.view = dataclasses.replace(external_view, recommendation={"stop": True})
    update_ghost(t, now=4.0)
    assert t.ghost is None and t.ghost_for is None and not wants_ghost(t)
