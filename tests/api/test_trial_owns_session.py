"""A live trial owns its session (issue 22, item 2): no condition can be added to it by hand, it
cannot be finished or aborted under the running trial, and no recording can be uploaded onto a
live step's condition — each of which used to be accepted and break the trial."""

from __future__ import annotations

from sqlalchemy import func, select

from gaitloop.db.models import Condition, Trial, TrialStep
from tests.api.conftest import API, IPG, new_subject
from tests.api.test_trial_model_format import SETTINGS, _model

EXAMPLE_CSV = "time,gait_index\n0,1\n0.01,2\n"


def test_a_running_trial_owns_its_session(client_as, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    clin = client_as("clinician")
    therapist = client_as("therapist")
    subject = new_subject(clin)
    model_id = _model(db_session_factory, None, 903)
    res = clin.post(f"{API}/trials", json={"subject_id": subject["id"], "device": "external",
                                           "initial_settings": SETTINGS, "model_id": model_id,
                                           "strategy": "paper"})
    assert res.status_code == 201, res.text
    trial_id = res.json()["id"]
    with db_session_factory() as db:
        trial = db.get(Trial, trial_id)
        session_id = trial.session_id
        step0 = db.scalar(select(TrialStep.condition_id).where(TrialStep.trial_id == trial_id))
        before = db.scalar(select(func.count()).select_from(Condition)
                           .where(Condition.session_id == session_id))
    added = therapist.post(f"{API}/sessions/{session_id}/conditions", json={"settings": IPG})
    assert added.status_code == 409, added.text
    assert f"belongs to trial {trial_id}" in added.json()["error"]["message"]
    aborted = therapist.patch(f"{API}/sessions/{session_id}", json={"status": "aborted"})
    assert aborted.status_code == 409 and "finish or abort the trial" in aborted.text
    assert therapist.patch(f"{API}/sessions/{session_id}",
                           json={"hardware_notes": "strap re-tightened"}).status_code == 200
    upload = therapist.post(f"{API}/conditions/{step0}/recording", content=EXAMPLE_CSV,
                            headers={"Content-Type": "text/csv"})
    assert upload.status_code == 409 and f"live trial {trial_id}" in upload.text
    with db_session_factory() as db:
        assert db.scalar(select(func.count()).select_from(Condition)
                         .where(Condition.session_id == session_id)) == before
        assert db.get(Trial, trial_id).state == "running"


def test_a_trial_step_has_one_rater(client_as, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    """A second person's ratings of a rated step are refused, so the step's sum (visible to all
    who watch the trial) never shows one rater's marks to another (issue 22, item 5)."""
    first, second = client_as("clinician"), client_as("clinician")
    subject = new_subject(first)
    model_id = _model(db_session_factory, None, 904)
    trial_id = first.post(f"{API}/trials", json={
        "subject_id": subject["id"], "device": "external", "initial_settings": SETTINGS,
        "model_id": model_id, "strategy": "paper"}).json()["id"]
    url = f"{API}/trials/{trial_id}/steps/0/ratings"
    marks = {"HS": 3, "MS": 2, "TO": 2, "MSW": 3}
    assert first.post(url, json=marks).status_code in (200, 201)
    refused = second.post(url, json=marks)
    assert refused.status_code == 409, refused.text
    assert "one rater" in refused.json()["error"]["message"]
    assert first.post(url, json={**marks, "HS": 2}).status_code in (200, 201)
