"""End to end on a real server: a clinician runs an accelerated virtual trial.

login → start a trial (virtual device, scenario 1, 200× real time, the default strategy) → the
walk's ratings → a pushed ``recommendation`` event → ✓ agree (retried: logged once) → apply → the
next measurement → … → stop or a cap → physiological, finish; everything persisted, the trial's Table VII line computable from
the database; reconnecting with Last-Event-ID replays exactly what was missed.
"""

from __future__ import annotations

import time
from itertools import pairwise

import httpx
import sqlalchemy as sa

from tests.conftest import LiveServer, signed_in
from tests.sse_client import FROM_START, collect_until

API = "/api/v1"


_login = signed_in


def test_clinician_runs_a_virtual_trial(seeded_server: LiveServer) -> None:
    clin = _login(seeded_server, "clinician")
    res = clin.post(f"{API}/trials", json={"subject_id": 1, "device": "virtual", "scenario": 1,
                                          "speedup": 200})
    assert res.status_code == 201, res.text
    trial = res.json()
    tid = trial["id"]
    assert trial["scenario"] == 1 and trial["steps"][0]["recommendation"] is None
    events_url = f"{API}/trials/{tid}/events"

    applied = 0
    last_id = FROM_START
    seen_ids: list[int] = []
    stopped = False
    for step in range(4):
        # the default strategy (forward) reads the walk's ratings: rate while it walks
        rated = clin.post(f"{API}/trials/{tid}/steps/{step}/ratings",
                          json={"HS": 2, "MS": 2, "TO": 3, "MSW": 2})
        assert rated.status_code == 200 and rated.json()["ratings_sum"] == 9
        evs = collect_until(clin, events_url, {"recommendation", "stop"}, timeout_s=60,
                            last_event_id=last_id)
        seen_ids += [int(e.id) for e in evs if e.id is not None and e.event != "state"]
        rec_ev = evs[-1]
        last_id = rec_ev.id
        rec = rec_ev.data["recommendation"]
        assert rec_ev.data["step"] == step
        assert rec["strategy"] == "forward" and rec["model_version"] == 1
        assert rec["with_ratings"] is True
        # ✓, sent twice with the same client id (a retry after a lost answer): logged once
        body = {"answer": "agree", "client_id": f"c-{tid}-{step}", "reason": "as expected"}
        first = clin.post(f"{API}/trials/{tid}/steps/{step}/response", json=body)
        again = clin.post(f"{API}/trials/{tid}/steps/{step}/response", json=body)
        assert (first.status_code, again.status_code) == (201, 200)
        assert again.json()["duplicate"] is True
        if rec["stop"]:
            stopped = True
            break
        res = clin.post(f"{API}/trials/{tid}/steps/{step}/apply", json={})
        assert res.status_code == 200, res.text
        state = res.json()
        assert state["current_settings"][rec["setting"]] == rec["proposed"][rec["setting"]]
        applied += 1
    if not stopped:
        # The device walks on, so the last applied change is measured too (unrated: the
        # strategy waits for its ratings); wait for it, so that what follows does not depend on
        # how the finish races that measurement.
        evs = collect_until(clin, events_url, {"measured"}, timeout_s=60, last_event_id=last_id)
        assert evs[-1].data["step"] == applied
        seen_ids += [int(e.id) for e in evs if e.id is not None]
    # no event id twice, in increasing order
    assert seen_ids == sorted(set(seen_ids))

    assert clin.post(f"{API}/trials/{tid}/physiological").status_code == 200
    fin = clin.post(f"{API}/trials/{tid}/finish")
    assert fin.status_code == 200
    assert fin.json()["state"] == "finished"
    assert fin.json()["outcome"]["adaptations"] == applied

    engine = sa.create_engine(seeded_server.database_url)
    deadline = time.monotonic() + 30
    while True:  # a recording is stored after its recommendation went out (its own thread)
        with engine.connect() as conn:
            steps = conn.execute(sa.text(
                "SELECT idx, response, ratings_sum, applied_settings IS NOT NULL, measured_features "
                "IS NOT NULL, condition_id, model_id FROM (SELECT \"index\" AS idx, * FROM "
                "trial_steps WHERE trial_id = :t) ORDER BY idx"), {"t": tid}).all()
            recs = conn.execute(sa.text(
                "SELECT count(*) FROM recordings r JOIN trial_steps s ON s.condition_id = "
                "r.condition_id WHERE s.trial_id = :t"), {"t": tid}).scalar()
            audits = conn.execute(sa.text(
                "SELECT action FROM audit WHERE action LIKE 'trial.%' ORDER BY id")
            ).scalars().all()
        measured = [s for s in steps if s[4]]
        if recs >= len(measured) or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    engine.dispose()
    # every step measured: the answered ones, and the one measured after the last change
    assert len(measured) == recs == applied + 1
    answered, unanswered = measured[:applied + stopped], measured[applied + stopped:]
    assert all(s[1] == "agree" and s[2] == 9 and s[6] == 1 for s in answered)
    assert all(s[1] is None and s[2] is None and s[6] == 1 for s in unanswered)
    # Table VII for this trial from the database: improved / not degraded over adaptations
    sums = [s[2] for s in answered]
    improved = sum(b > a for a, b in pairwise(sums))
    not_degraded = sum(b >= a for a, b in pairwise(sums))
    assert (improved, not_degraded) == (0, len(sums) - 1)
    assert audits.count("trial.response") == len(answered)  # the retry wrote nothing
    assert audits[0] == "trial.start" and audits[-1] == "trial.finish"


def test_reconnect_replays_exactly_what_was_missed(seeded_server: LiveServer) -> None:
    clin = _login(seeded_server, "clinician")
    tid = clin.post(f"{API}/trials", json={"subject_id": 2, "device": "virtual", "scenario": 7,
                                          "speedup": 200, "strategy": "paper"}).json()["id"]
    url = f"{API}/trials/{tid}/events"
    first = collect_until(clin, url, {"recommendation", "stop"}, timeout_s=60,
                          last_event_id=FROM_START)
    assert first[0].event == "trial_started" and first[-1].data["step"] == 0
    replay = collect_until(clin, url, {"recommendation", "stop"}, timeout_s=60,
                           last_event_id=first[0].id)
    assert [(e.id, e.event) for e in replay] == [(e.id, e.event) for e in first[1:]]
    # without Last-Event-ID: the state, naming the last persisted event, and holding its step
    state = collect_until(clin, url, {"state"}, timeout_s=30)[-1]
    assert state.id == first[-1].id
    assert state.data["steps"][0]["recommendation"] == first[-1].data["recommendation"]
    clin.post(f"{API}/trials/{tid}/finish")


def test_roles_and_bad_input(seeded_server: LiveServer) -> None:
    ther = _login(seeded_server, "therapist")
    res = ther.post(f"{API}/trials", json={"subject_id": 1, "scenario": 1})
    assert res.status_code == 403 and res.json()["error"]["code"] == "forbidden"
    anon = httpx.Client(base_url=seeded_server.url)
    assert anon.get(f"{API}/trials").status_code == 401
    clin = _login(seeded_server, "clinician")
    bad = clin.post(f"{API}/trials", json={"subject_id": 1, "device": "virtual",
                                          "initial_settings": {"hip_rom": 41}})
    assert bad.status_code == 422 and bad.json()["error"]["field"]
    off_grid = {"hip_rom": 40.5, "hip_offset": 3, "knee_rom": 59, "knee_offset": 3, "speed": 2.0,
                "orthosis_speed": 0.55, "bws": 25}
    bad = clin.post(f"{API}/trials", json={"subject_id": 1, "initial_settings": off_grid})
    assert bad.status_code == 422 and bad.json()["error"]["field"] == "hip_rom"
    missing = clin.post(f"{API}/trials", json={"subject_id": 999, "scenario": 1})
    assert missing.status_code == 404
    no_csrf = httpx.Client(base_url=seeded_server.url, cookies=clin.cookies)
    assert no_csrf.post(f"{API}/trials", json={"subject_id": 1, "scenario": 1}).status_code == 403


def test_measurement_events_carry_plot_data_and_progress(seeded_server: LiveServer) -> None:
    clin = _login(seeded_server, "clinician")
    tid = clin.post(f"{API}/trials", json={"subject_id": 1, "device": "virtual", "scenario": 3,
                                          "speedup": 20, "strategy": "paper"}).json()["id"]
    evs = collect_until(clin, f"{API}/trials/{tid}/events", {"recommendation", "stop"},
                        timeout_s=60, skip=set(), last_event_id=FROM_START)
    plots = [e for e in evs if e.event == "measurement"]
    assert plots and all(e.id is None for e in plots)  # ephemeral: never replayed
    progress = [e.data["progress"] for e in plots if e.data["measuring"]]
    assert progress == sorted(progress) and 0 < progress[0] < progress[-1] <= 1
    sample = plots[-1].data
    assert sample["rate_hz"] == 25.0 and sample["step"] == 0
    n = len(sample["gait_index"])
    assert n > 0 and all(len(sample[k]) == n for k in ("hip_angle_left", "knee_angle_right"))
    assert 0 <= min(sample["gait_index"]) and max(sample["gait_index"]) <= 100
    assert 0 < max(sample["knee_angle_left"]) < 90  # degrees, not radians
    clin.post(f"{API}/trials/{tid}/finish")


def test_random_strategy_recommendation_is_stored(seeded_server: LiveServer) -> None:
    """Strategies without a reward model (random) report no predicted rewards (null, not NaN)."""
    clin = _login(seeded_server, "clinician")
    tid = clin.post(f"{API}/trials", json={"subject_id": 1, "device": "virtual", "scenario": 4,
                                          "speedup": 200, "strategy": "random"}).json()["id"]
    evs = collect_until(clin, f"{API}/trials/{tid}/events", {"recommendation", "stop"},
                        timeout_s=60, last_event_id=FROM_START)
    rec = evs[-1].data["recommendation"]
    assert rec["strategy"] == "random"
    assert all(v is None for v in rec["predicted_rewards"].values())
    state = clin.get(f"{API}/trials/{tid}").json()
    assert state["steps"][0]["recommendation"]["strategy"] == "random"
    clin.post(f"{API}/trials/{tid}/finish")


def test_forward_strategy_trained_through_the_api_drives_a_trial(seeded_server: LiveServer) -> None:
    """A researcher trains a version with the forward strategy as a job; a clinician
    runs a trial with it and gets recommendations carrying the ensemble's confidence."""
    import time

    res = _login(seeded_server, "researcher")
    job = res.post(f"{API}/models", json={"strategy": "forward"})
    assert job.status_code == 202, job.text
    jid = job.json()["id"]
    deadline = time.monotonic() + 120
    while (state := res.get(f"{API}/jobs/{jid}").json())["status"] not in ("succeeded", "failed"):
        assert time.monotonic() < deadline
        time.sleep(0.5)
    assert state["status"] == "succeeded", state
    model_id = state["result"]["model_id"]
    clin = _login(seeded_server, "clinician")
    tid = clin.post(f"{API}/trials", json={"subject_id": 1, "device": "virtual", "scenario": 1,
                                          "speedup": 200, "strategy": "forward",
                                          "model_id": model_id}).json()["id"]
    url = f"{API}/trials/{tid}/events"
    # nobody rates: the strategy waits, and says so ...
    evs = collect_until(clin, url, {"measured", "recommendation", "stop"}, timeout_s=60,
                        last_event_id=FROM_START)
    assert evs[-1].event == "measured" and evs[-1].data == {"step": 0, "awaiting": "ratings"}
    assert clin.get(f"{API}/trials/{tid}").json()["phase"] == "awaiting_ratings"
    # ... until the clinician asks without the ratings (refused before the walk was measured,
    # and for a strategy that does not wait)
    asked = clin.post(f"{API}/trials/{tid}/steps/0/recommend")
    assert asked.status_code == 202, asked.text
    evs = collect_until(clin, url, {"recommendation", "stop"}, timeout_s=60,
                        last_event_id=evs[-1].id)
    rec = evs[-1].data["recommendation"]
    assert rec["strategy"] == "forward" and rec["with_ratings"] is False
    assert 0.0 <= rec["confidence"] <= 1.0 and isinstance(rec["unsure"], bool)
    again = clin.post(f"{API}/trials/{tid}/steps/0/recommend")
    assert again.status_code == 409 and again.json()["error"]["code"] == "already_recommended"
    clin.post(f"{API}/trials/{tid}/finish")
    # a version trained without it refuses the forward strategy clearly
    plain = res.post(f"{API}/models", json={"strategy": "paper"}).json()["id"]
    while (state := res.get(f"{API}/jobs/{plain}").json())["status"] not in ("succeeded",
                                                                             "failed"):
        assert time.monotonic() < deadline + 120
        time.sleep(0.5)
    bad = clin.post(f"{API}/trials", json={"subject_id": 1, "device": "virtual", "scenario": 1,
                                          "strategy": "forward",
                                          "model_id": state["result"]["model_id"]})
    assert bad.status_code == 422 and "forward" in bad.json()["error"]["message"]
