"""What is measured is what ships: a live virtual trial replays ``simulate trials`` exactly.

For the same subject, scenario, strategy, stored model and seeds, a trial driven through the real
live path — the API, the trial engine, the virtual device streaming at 200×, and a scripted rater
that posts the virtual therapist's ratings and answers through the API — gives the identical
sequence of recommendations as :func:`gaitloop.sim.trials.run_trial`, the loop behind
``gaitloop simulate trials``. The rater plays the same :class:`TrialTherapist` with the same seeds
as the simulation, so both draw the same ratings in the same order; for a strategy that reads the
ratings (``forward``) the rater saves them sometimes during the walk and sometimes only after the
measurement was reported, and both orders must give the simulator's result.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from tests.conftest import LiveServer, signed_in

API = "/api/v1"
CAP = 6  # adaptations per compared trial (both sides stop at the strategy's stop or here)
SCENARIO = 1  # Table VI "limited foot clearance": several knee-ROM steps away from the IPG


def _rng(*key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(list(key)))


def _therapist(seed: int):  # type: ignore[no-untyped-def]
    from gaitloop.sim.therapist import VirtualTherapist, sample_raters

    profile = sample_raters(1, _rng(seed, 1))[0]
    return VirtualTherapist(profile, _rng(seed, 2))


def _wait_step(client: Any, tid: int, index: int, *, until: str, timeout_s: float = 90.0) -> dict:
    """Poll the trial until step ``index`` is measured (``until="measured"``) or has its
    recommendation (``until="recommendation"``)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        trial = client.get(f"{API}/trials/{tid}").json()
        step = next((s for s in trial["steps"] if s["index"] == index), None)
        if step is not None and (step["recommendation"] is not None
                                 or until == "measured" and step["measured"]):
            return step
        time.sleep(0.05)
    raise AssertionError(f"trial {tid} step {index}: no {until} within {timeout_s} s")


# what must be equal: the decision, and the numbers behind it (which differ at once if the
# strategy saw other features, ratings or history)
COMPARED = ("setting", "direction", "stop", "reason", "from", "to", "delta", "predicted_rewards",
            "confidence", "unsure")


def _flat(rec: dict) -> dict[str, Any]:
    """The compared fields of a recommendation, nested mappings flattened ("delta.knee_rom")."""
    out: dict[str, Any] = {}
    for k in COMPARED:
        v = rec[k]
        if isinstance(v, dict):
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


class _Captured:
    """A strategy that keeps every recommendation it gives (as the live path stores it)."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.name, self.given = inner, inner.name, []

    def recommend(self, ctx: Any) -> Any:
        from gaitloop.trials.recommenders import json_safe

        rec = self.inner.recommend(ctx)
        self.given.append(json_safe(rec.to_dict()))
        return rec


def _simulated(db_url: str, tid: int, strategy: str,
               seed: int) -> tuple[list[tuple[Any, ...]], list[dict]]:
    """``run_trial`` on the live trial's subject, stored model, scenario and device seed."""
    from gaitloop.db.models import ModelVersion, StudySession, Subject, Trial
    from gaitloop.runtime.virtual_device import body_seed, virtual_body
    from gaitloop.sim.protocols import SCENARIOS
    from gaitloop.sim.trials import run_trial
    from gaitloop.trials.recommenders import recommender_for

    engine = sa.create_engine(db_url)
    try:
        with Session(engine) as s:
            trial = s.get(Trial, tid)
            subject = s.get(Subject, s.get(StudySession, trial.session_id).subject_id)
            body = virtual_body(subject.code, subject.height_cm, subject.weight_kg,
                                subject.age_years, subject.sex)
            recommender = _Captured(recommender_for(s.get(ModelVersion, trial.model_id), strategy))
            result = run_trial(body, SCENARIOS[SCENARIO - 1], recommender, _therapist(seed),
                               seed=body_seed(f"trial-{tid}"), cap=CAP, walk_rng=_rng(seed, 3))
    finally:
        engine.dispose()
    return ([(s.setting, s.direction, s.stop, s.reason, int(np.sum(s.ratings)), s.response)
             for s in result.steps if s.setting is not None or s.stop], recommender.given)


def _live(server: LiveServer, strategy: str,
          seed: int) -> tuple[int, list[tuple[Any, ...]], list[dict]]:
    """The same trial through the API, with a scripted rater playing the virtual therapist."""
    from gaitloop.core.phases import PHASES
    from gaitloop.core.settings import as_array
    from gaitloop.runtime.virtual_device import virtual_body
    from gaitloop.sim.trial_therapist import TrialTherapist

    clin, ther = signed_in(server, "clinician"), signed_in(server, "therapist")
    res = clin.post(f"{API}/trials", json={"subject_id": 1, "device": "virtual",
                                          "scenario": SCENARIO, "speedup": 200,
                                          "strategy": strategy})
    assert res.status_code == 201, res.text
    trial = res.json()
    tid, subject = trial["id"], trial["subject"]
    sub = clin.get(f"{API}/subjects/{subject['id']}").json()
    body = virtual_body(sub["code"], sub["height_cm"], sub["weight_kg"], sub.get("age_years"),
                        sub.get("sex"))
    rater = TrialTherapist(body, _therapist(seed), _rng(seed, 3))
    seq: list[tuple[Any, ...]] = []
    given: list[dict] = []
    try:
        for index in range(CAP + 1):
            settings = as_array(clin.get(f"{API}/trials/{tid}").json()["current_settings"])
            ratings = rater.rate(settings)
            if index == CAP:
                break
            rater.observations()  # the simulator's therapist notes what it sees, here too
            if index % 2 == 1:  # rate only once the measurement was reported …
                _wait_step(clin, tid, index, until="measured")
            rated = ther.post(f"{API}/trials/{tid}/steps/{index}/ratings",
                              json={p.value: int(r) for p, r in zip(PHASES, ratings, strict=True)})
            assert rated.status_code == 200, rated.text  # … or during the walk (even steps)
            step = _wait_step(clin, tid, index, until="recommendation")
            rec = step["recommendation"]
            given.append(rec)
            answer = None if rec["stop"] else rater.respond(rec["setting"], rec["direction"])
            seq.append((rec["setting"], rec["direction"], rec["stop"], rec["reason"],
                        int(np.sum(ratings)), answer))
            if strategy == "forward":
                assert rec["with_ratings"] is True
            if rec["stop"]:
                break
            res = clin.post(f"{API}/trials/{tid}/steps/{index}/response",
                            json={"answer": answer, "client_id": f"p-{tid}-{index}"})
            assert res.status_code == 201, res.text
            res = clin.post(f"{API}/trials/{tid}/steps/{index}/apply", json={})
            assert res.status_code == 200, res.text
    finally:
        clin.post(f"{API}/trials/{tid}/finish")
    return tid, seq, given


@pytest.mark.parametrize(("strategy", "seed"), [("forward", 7), ("paper", 8)])
def test_live_virtual_trial_replays_simulate_trials(seeded_server: LiveServer, strategy: str,
                                                    seed: int) -> None:
    tid, live, live_recs = _live(seeded_server, strategy, seed)
    simulated, sim_recs = _simulated(seeded_server.database_url, tid, strategy, seed)
    assert len(live) >= 2, live  # a trial with adaptations, not an immediate stop
    assert live == simulated
    assert len(live_recs) == len(sim_recs)
    for got, want in zip(live_recs, sim_recs, strict=True):
        g, w = _flat(got), _flat(want)
        assert g.keys() == w.keys()
        nums = [k for k, v in w.items() if isinstance(v, float)]
        assert {k: g[k] for k in g if k not in nums} == {k: w[k] for k in w if k not in nums}
        assert [g[k] for k in nums] == pytest.approx([w[k] for k in nums], rel=1e-12, abs=1e-12)
